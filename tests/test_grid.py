"""ErrorGrid: DESIGN.md's axes, periodicity, nearest cells, attributes and configs."""

import math
import warnings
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
    assert load("ik").shape == (7, 7, 7, 16, 9, 16) and load("ik").size == 790_272
    assert load("grasp").periodic == (False,) * 5 + (True,)
    assert load("ik").periodic == (False,) * 3 + (True, False, True)


def test_ik_grid_has_no_unreachable_ry_values():
    """Uniformly random rotations reach every ry value of the IK grid, and nothing lands outside."""
    g = load("ik")
    assert np.all(np.abs(g.axes[4]) <= math.pi / 2 + 1e-12)
    e = np.zeros((200_000, 6))
    e[:, 3:] = Rotation.random(len(e), random_state=0).as_euler("xyz")
    flat, inside = (np.asarray(x) for x in g.nearest(e))
    ry_index = np.unravel_index(flat, g.shape)[4]
    assert inside.all()
    assert np.array_equal(np.unique(ry_index), np.arange(g.shape[4]))
    # The same random rotations on the old periodic ry axis (16 values from -pi) miss 7 of them.
    k = np.mod(np.round((e[:, 4] + math.pi) / (math.pi / 8)), 16)
    assert len(np.unique(k)) == 9


def test_an_ry_limit_above_pi_over_2_is_clamped_with_a_warning():
    with pytest.warns(UserWarning, match="ry limit 3.14159.*clamped to pi/2"):
        g = ErrorGrid((0.0,) * 3, 0.01, (math.pi, math.pi, math.pi), math.pi / 8)
    assert g.r_limits[1] == math.pi / 2 and not g.periodic[4]
    np.testing.assert_allclose(g.axes[4], np.arange(-4, 5) * math.pi / 8)
    assert g == ErrorGrid((0.0,) * 3, 0.01, (math.pi, math.pi / 2, math.pi), math.pi / 8)
    with pytest.warns(UserWarning, match="ry limit 2"):
        assert ErrorGrid((0.0,) * 3, 0.01, (0.0, 2.0, 0.0), math.pi / 8).shape[4] == 9
    # Said once: the same construction again (e.g. every store reopened) does not repeat it.
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("default")
        for _ in range(3):
            ErrorGrid.from_attrs({**g.to_attrs(), "r_limits": [math.pi, math.pi, math.pi]})
    assert len(said) == 1 and "clamped to pi/2" in str(said[0].message)
    # pi/2 as written in a config (1.5708) is pi/2, without a warning.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert (
            ErrorGrid((0.0,) * 3, 0.01, (0.0, 1.5708, 0.0), math.pi / 8).r_limits[1] == math.pi / 2
        )
    # A step that does not divide pi/2 cannot end the ry axis at pi/2.
    with pytest.warns(UserWarning), pytest.raises(ValueError, match=r"ry.*at most pi/2"):
        ErrorGrid((0.0,) * 3, 0.01, (math.pi, math.pi, math.pi), math.pi / 3)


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
