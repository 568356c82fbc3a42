"""ErrorGrid: DESIGN.md's axes, periodicity, nearest cells, attributes and configs."""

import math
from importlib import resources

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from taskpose_mjx import ErrorGrid

DEG15 = math.radians(15)


def load(name):
    text = resources.files("taskpose_mjx.conf").joinpath(f"grid/{name}.yaml").read_text()
    return ErrorGrid(**yaml.safe_load(text))


def test_default_grids_have_the_design_shapes():
    assert load("grasp").shape == (7, 7, 7, 9, 9, 24) and load("grasp").size == 666_792
    assert load("ik").shape == (7, 7, 7, 16, 16, 16)
    assert load("grasp").periodic == (False,) * 5 + (True,)
    assert load("ik").periodic == (False,) * 3 + (True,) * 3


def test_axes_values():
    g = ErrorGrid((0.02, 0.0, 0.01), 0.01, (2 * DEG15, 0.0, math.pi), DEG15)
    np.testing.assert_allclose(g.axes[0], [-0.02, -0.01, 0.0, 0.01, 0.02])
    np.testing.assert_allclose(g.axes[1], [0.0])
    np.testing.assert_allclose(g.axes[3], np.arange(-2, 3) * DEG15)
    np.testing.assert_allclose(g.axes[5], -math.pi + np.arange(24) * DEG15)
    assert g.shape == (5, 1, 3, 5, 1, 24)


def test_hashable_and_equal():
    a = ErrorGrid((0.01, 0.01, 0.01), 0.01, (0.0, 0.0, math.pi), DEG15)
    b = ErrorGrid([0.01, 0.01, 0.01], 0.01, [0, 0, math.pi], DEG15)
    assert a == b and hash(a) == hash(b)


def test_attrs_round_trip():
    g = load("grasp")
    attrs = g.to_attrs()
    assert ErrorGrid.from_attrs(yaml.safe_load(yaml.safe_dump(attrs))) == g
    assert attrs["shape"] == list(g.shape)


def test_errors_and_poses_of_cells():
    g = load("grasp")
    flat = np.array([0, g.size - 1, 12345])
    e = g.errors(flat)
    idx = np.unravel_index(flat, g.shape)
    for a in range(6):
        np.testing.assert_allclose(e[:, a], g.axes[a][idx[a]])
    p = g.poses(flat)
    np.testing.assert_allclose(p[:, :3, 3], e[:, :3])
    np.testing.assert_allclose(p[:, :3, :3], Rotation.from_euler("xyz", e[:, 3:]).as_matrix())
    with pytest.raises(ValueError, match="flat_indices"):
        g.errors([g.size])


def test_nearest_is_the_inverse_of_errors():
    g = load("grasp")
    flat = np.random.default_rng(0).integers(0, g.size, 5000)
    got, inside = g.nearest(g.errors(flat) + 1e-4)
    assert np.all(inside)
    np.testing.assert_array_equal(got, flat)


def test_nearest_wraps_and_detects_outside():
    g = ErrorGrid((0.01, 0.0, 0.0), 0.01, (0.0, 0.0, math.pi), DEG15)
    e = np.zeros((4, 6))
    e[0, 5] = math.pi - 1e-3  # rounds to index 24, which is index 0 (-pi)
    e[1, 0] = 0.016  # beyond tx = 0.01 by more than half a step
    e[2, 1] = 0.004  # within half a step of the single ty value
    e[3, 5] = 3 * math.pi  # periodic: any angle has a cell
    flat, inside = (np.asarray(x) for x in g.nearest(e))
    assert inside.tolist() == [True, False, True, True]
    assert np.unravel_index(flat[0], g.shape)[5] == 0
    assert np.unravel_index(flat[3], g.shape)[5] == 0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"t_step": 0.0}, "t_step"),
        ({"t_step": -0.01}, "t_step"),
        ({"r_step": float("nan")}, "r_step"),
        ({"t_limits": (0.025, 0.0, 0.0)}, "multiple"),
        ({"r_limits": (0.3, 0.0, 0.0)}, r"r_limits \(rx\).*multiple"),
        ({"r_step": 0.3}, "multiple"),  # 2 pi is not a multiple of 0.3 on the periodic axis
        ({"t_limits": (-0.01, 0.0, 0.0)}, "t_limits"),
        ({"t_limits": (0.01, 0.0)}, "three"),
        ({"r_limits": (4.0, 0.0, 0.0)}, "pi"),
    ],
)
def test_bad_grids_raise(kwargs, match):
    args = {
        "t_limits": (0.01, 0.01, 0.0),
        "t_step": 0.01,
        "r_limits": (0, 0, math.pi),
        "r_step": DEG15,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        ErrorGrid(**args)
