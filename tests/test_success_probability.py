"""The JAX scorer against an independent numpy/scipy implementation of DESIGN.md's definition."""

import math
import warnings

import jax
import jax.numpy as jp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from taskpose_mjx import ErrorGrid, success_probability
from taskpose_mjx.core.error_space import cell_probabilities, sample_cells


def reference_probability(acceptance, limits, steps, estimate, samples, weights, p_thres):
    """Plain numpy: errors, Euler 'xyz' by scipy, per-axis rounding, histogram, cut, sum.

    An ry limit above pi/2 is clamped to pi/2; only rx and rz can be periodic (DESIGN.md).
    """
    err = np.linalg.inv(estimate.astype(np.float64)) @ samples.astype(np.float64)
    v = np.concatenate([err[:, :3, 3], Rotation.from_matrix(err[:, :3, :3]).as_euler("xyz")], 1)
    idx, inside = [], np.ones(len(v), bool)
    for a in range(6):
        n, d = limits[a], steps[a]
        if a == 4:
            n = min(n, math.pi / 2)
        if a in (3, 5) and n >= math.pi - 1e-4:
            k_max = round(2 * math.pi / d)
            k = np.mod(np.round((v[:, a] + math.pi) / (2 * math.pi / k_max)), k_max)
        else:
            k_max = round(2 * n / d) + 1
            k = np.round((v[:, a] + n) / d)
            inside &= (k >= 0) & (k < k_max)
        idx.append(np.clip(k, 0, k_max - 1).astype(int))
    w = weights / weights.sum()
    hist = np.zeros(acceptance.shape)
    np.add.at(hist, tuple(i[inside] for i in idx), w[inside])
    hist[hist <= p_thres] = 0.0
    return float((hist * acceptance).sum())


def random_pose(rng, scale_t=0.5):
    t = np.eye(4)
    t[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    t[:3, 3] = rng.normal(size=3) * scale_t
    return t


def mixture_samples(rng, estimate, n, t_spread, r_spread, modes):
    """Samples around the estimate composed with each mode's rotation (e.g. a 180 degree flip)."""
    which = rng.integers(len(modes), size=n)
    rot = Rotation.from_matrix(np.stack(modes)[which]) * Rotation.from_rotvec(
        rng.normal(size=(n, 3)) * r_spread
    )
    err = np.tile(np.eye(4), (n, 1, 1))
    err[:, :3, :3] = rot.as_matrix()
    err[:, :3, 3] = rng.normal(size=(n, 3)) * t_spread
    return (estimate @ err).astype(np.float32)


def random_case(seed):
    rng = np.random.default_rng(seed)
    t_step = float(rng.choice([0.005, 0.01, 0.02]))
    t_limits = [t_step * int(rng.integers(0, 4)) for _ in range(3)]  # 0 gives a single-value axis
    r_step = math.pi / int(rng.choice([4, 6, 8, 12]))
    r_limits = []
    for axis in range(3):
        # A full axis: periodic rx or rz; ry up to pi/2, given as pi/2 or as pi (clamped).
        full = (math.pi / 2, math.pi)[seed % 2] if axis == 1 else math.pi
        r_limits.append(full if rng.random() < 0.4 else r_step * int(rng.integers(0, 3)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the ry clamp's warning; test_grid checks it
        grid = ErrorGrid(t_limits, t_step, r_limits, r_step)
    acceptance = rng.random(grid.shape) < rng.uniform(0.2, 0.9)
    if seed % 3 == 0:
        acceptance = rng.random(grid.shape).astype(np.float32)  # a success rate, not a bool
    estimate = random_pose(rng)
    flip_z = Rotation.from_euler("z", math.pi).as_matrix()
    flip_x = Rotation.from_euler("x", math.pi).as_matrix()
    modes = [np.eye(3), flip_z, flip_x][: 1 + seed % 3]
    samples = mixture_samples(rng, estimate, 3000, t_step * 1.5, r_step * 0.8, modes)
    weights = rng.random(3000).astype(np.float32) ** 2
    p_thres = float(rng.choice([0.0, 1e-4, 1e-3, 5e-3]))
    limits, steps = t_limits + r_limits, [t_step] * 3 + [r_step] * 3
    return grid, acceptance, estimate.astype(np.float32), samples, weights, p_thres, limits, steps


@pytest.mark.parametrize("seed", range(24))
def test_matches_numpy_reference(seed):
    grid, acc, est, samples, w, p_thres, limits, steps = random_case(seed)
    got = float(success_probability(acc, grid, est, samples, w, p_thres))
    want = reference_probability(acc, limits, steps, est, samples, w, p_thres)
    assert got == pytest.approx(want, abs=1e-5)


def test_reference_cases_are_not_trivial():
    values = [reference_probability(*_reference_args(random_case(s))) for s in range(24)]
    assert 0.05 < np.mean(values) < 0.95 and np.std(values) > 0.05


def _reference_args(case):
    grid, acc, est, samples, w, p_thres, limits, steps = case
    return acc, limits, steps, est, samples, w, p_thres


GRID = ErrorGrid((0.02, 0.02, 0.0), 0.01, (0.5235987755982988, 0.0, math.pi), 0.2617993877991494)


def error_samples(errors, estimate=None):
    """Samples whose error with respect to `estimate` is exactly the given 6-vectors."""
    estimate = np.eye(4) if estimate is None else estimate
    e = np.atleast_2d(np.asarray(errors, dtype=np.float64))
    err = np.tile(np.eye(4), (len(e), 1, 1))
    err[:, :3, :3] = Rotation.from_euler("xyz", e[:, 3:]).as_matrix()
    err[:, :3, 3] = e[:, :3]
    return (estimate @ err).astype(np.float32)


def one_hot(*index):
    acc = np.zeros(GRID.shape, bool)
    acc[index] = True
    return acc


def test_single_sample_in_its_cell():
    s = error_samples([0.01, -0.02, 0.0, 0.2617993877991494, 0.0, 0.0])
    assert float(success_probability(one_hot(3, 0, 0, 3, 0, 12), GRID, np.eye(4), s)) == 1.0
    assert float(success_probability(one_hot(3, 1, 0, 3, 0, 12), GRID, np.eye(4), s)) == 0.0


def test_sample_on_a_cell_boundary_goes_to_one_neighbour():
    s = error_samples([0.005, 0.0, 0.0, 0.0, 0.0, 0.0])  # halfway between tx = 0 and tx = 0.01
    lower = float(success_probability(one_hot(2, 2, 0, 2, 0, 12), GRID, np.eye(4), s))
    upper = float(success_probability(one_hot(3, 2, 0, 2, 0, 12), GRID, np.eye(4), s))
    assert sorted([lower, upper]) == [0.0, 1.0]


@pytest.mark.parametrize("rz", [math.pi, -math.pi, math.pi - 1e-4, -math.pi + 1e-4])
def test_periodic_seam(rz):
    s = error_samples([0.0, 0.0, 0.0, 0.0, 0.0, rz])
    assert float(success_probability(one_hot(2, 2, 0, 2, 0, 0), GRID, np.eye(4), s)) == 1.0


IK_GRID = ErrorGrid((0.3,) * 3, 0.1, (math.pi, math.pi / 2, math.pi), math.pi / 8)
FINE_GRID = ErrorGrid((0.01,) * 3, 0.01, (math.pi, math.pi / 2, math.pi), math.pi / 36)  # 5 deg


@pytest.mark.parametrize("grid", [IK_GRID, FINE_GRID], ids=["ik", "5deg"])
@pytest.mark.parametrize("delta", [0.0, 1e-8, 1e-7, 1e-6, 2e-6, 1e-5])
def test_float32_samples_near_gimbal_lock_land_in_a_cell_that_holds_their_error(grid, delta):
    """Samples with |ry| = pi/2 - delta, generic estimates, float32: each lands in a cell holding its error.

    At ry = +-pi/2 a cell's rotations depend on rx - rz (ry > 0) or rx + rz (ry < 0) only, so the
    cell holds the sample's rotation when that in-plane angle (scipy, float64) lies within one
    step of the cell's; rx and rz alone are not determined by a float32 matrix there.
    """
    rng = np.random.default_rng(int(delta * 1e9) + 1)
    n = 3000
    idx = [rng.integers(0, k, n) for k in grid.shape]
    idx[4] = np.where(rng.random(n) < 0.5, 0, grid.shape[4] - 1)  # ry = -pi/2 or +pi/2
    e = grid.errors(np.ravel_multi_index(idx, grid.shape))
    e[:, :3] += rng.uniform(-0.4, 0.4, (n, 3)) * grid.t_step
    e[:, [3, 5]] += rng.uniform(-0.45, 0.45, (n, 2)) * grid.r_step  # anywhere in the cell
    e[:, 4] = np.sign(e[:, 4]) * (math.pi / 2 - delta)
    estimate = random_pose(rng)
    samples = error_samples(e, estimate)
    flat, inside = (np.asarray(x) for x in sample_cells(grid, estimate.astype(np.float32), samples))
    assert inside.all()
    got = np.unravel_index(flat, grid.shape)
    err = np.linalg.inv(estimate.astype(np.float32).astype(np.float64)) @ samples.astype(np.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy's gimbal-lock warning
        ref = Rotation.from_matrix(err[:, :3, :3]).as_euler("xyz")
    for a in range(3):
        np.testing.assert_array_equal(got[a], idx[a])
    np.testing.assert_array_equal(got[4], idx[4])
    centre = grid.errors(flat)
    up = centre[:, 4] > 0
    in_plane = np.where(up, centre[:, 3] - centre[:, 5], centre[:, 3] + centre[:, 5])
    want = np.where(up, ref[:, 0] - ref[:, 2], ref[:, 0] + ref[:, 2])
    off = np.abs(np.angle(np.exp(1j * (in_plane - want))))
    assert off.max() <= grid.r_step + 1e-5


def test_mass_outside_the_grid_counts_as_failure():
    inside = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    outside_t = [0.031, 0.0, 0.0, 0.0, 0.0, 0.0]  # beyond tx = 0.02 + half a step
    outside_r = [0.0, 0.0, 0.0, 0.8, 0.0, 0.0]  # beyond rx = 30 degrees + half a step
    s = error_samples([inside, outside_t, outside_r])
    acc = np.ones(GRID.shape, bool)
    w = np.array([0.5, 0.3, 0.2])
    assert float(success_probability(acc, GRID, np.eye(4), s, w)) == pytest.approx(0.5)
    assert float(success_probability(acc, GRID, np.eye(4), s[1:])) == 0.0


def test_p_thres_drops_thin_cells():
    s = error_samples([[0.0] * 6, [0.01, 0, 0, 0, 0, 0]])
    acc = np.ones(GRID.shape, bool)
    w = np.array([0.9, 0.1])
    assert float(success_probability(acc, GRID, np.eye(4), s, w, p_thres=0.05)) == pytest.approx(1)
    assert float(success_probability(acc, GRID, np.eye(4), s, w, p_thres=0.2)) == pytest.approx(0.9)


def test_cell_probabilities_sum_to_the_inside_fraction():
    case = random_case(5)
    grid, _, est, samples, w, _, _, _ = case
    p = np.asarray(cell_probabilities(grid, est, samples, w))
    ones = np.ones(grid.shape)
    assert p.shape == grid.shape
    assert p.sum() == pytest.approx(float(success_probability(ones, grid, est, samples, w)), 1e-5)


def test_jit_vmap_over_estimates_matches_loop():
    grid, acc, est, samples, w, _, _, _ = random_case(7)
    rng = np.random.default_rng(1)
    nudges = error_samples(rng.normal(size=(64, 6)) * np.array([0.01] * 3 + [0.1] * 3))
    estimates = jp.asarray(est @ nudges)

    def score(e):
        return success_probability(acc, grid, e, samples, w, 1e-4)

    batched = np.asarray(jax.jit(jax.vmap(score))(estimates))
    looped = np.array([float(score(e)) for e in estimates])
    np.testing.assert_allclose(batched, looped, atol=1e-6)
    assert np.std(looped) > 0.003  # the estimates really lead to different answers


def test_inside_users_jit_with_traced_p_thres():
    grid, acc, est, samples, w, _, _, _ = random_case(8)
    f = jax.jit(lambda s, p: success_probability(acc, grid, est, s, w, p))
    assert float(f(samples, 1e-3)) == pytest.approx(
        float(success_probability(acc, grid, est, samples, w, 1e-3)), abs=1e-6
    )


def bad_rotation():
    s = error_samples([[0.0] * 6])
    s[0, 0, 0] = 1.1
    return s


@pytest.mark.parametrize(
    ("name", "kwargs"),
    [
        ("acceptance", {"acceptance": np.ones((2, 2), bool)}),
        ("acceptance", {"acceptance": np.full(GRID.shape, 1.5)}),
        ("acceptance", {"acceptance": np.full(GRID.shape, np.nan)}),
        ("grid", {"grid": "grasp"}),
        ("estimate", {"estimate": np.eye(3)}),
        ("estimate", {"estimate": np.full((4, 4), np.nan)}),
        ("estimate", {"estimate": 2 * np.eye(4)}),
        ("samples", {"samples": np.eye(4)}),
        ("samples", {"samples": np.zeros((0, 4, 4))}),
        ("samples", {"samples": bad_rotation()}),
        ("samples", {"samples": np.full((1, 4, 4), np.inf)}),
        ("weights", {"weights": np.ones(3)}),
        ("weights", {"weights": -np.ones(1)}),
        ("weights", {"weights": np.zeros(1)}),
        ("weights", {"weights": np.array([np.nan])}),
        ("p_thres", {"p_thres": -0.1}),
        ("p_thres", {"p_thres": 1.0}),
    ],
)
def test_bad_input_raises_naming_the_argument(name, kwargs):
    args = {
        "acceptance": np.ones(GRID.shape, bool),
        "grid": GRID,
        "estimate": np.eye(4),
        "samples": error_samples([[0.0] * 6]),
        "weights": None,
        "p_thres": 0.0,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        success_probability(**args)
