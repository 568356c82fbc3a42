"""The factored scorer against the dense one on materialised poses, and against plain numpy/scipy."""

import math
import warnings

import jax
import jax.numpy as jp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from taskpose_mjx import ErrorGrid, success_probability, success_probability_rotation_set
from taskpose_mjx.core import rotation_set
from taskpose_mjx.core.distributions import from_rotation_set


def reference_probability(acc, grid_args, estimate, rots, probs, trans, t_weights, p_thres):
    """Plain numpy over all T x R hypotheses: scipy Euler angles, per-axis rounding, histogram."""
    t_limits, t_step, r_limits, r_step = grid_args
    est = estimate.astype(np.float64)
    r_err = est[:3, :3].T @ rots.astype(np.float64)
    euler = Rotation.from_matrix(r_err).as_euler("xyz")  # (R, 3)
    t_err = (trans.astype(np.float64) - est[:3, 3]) @ est[:3, :3]  # (T, 3)
    idx, inside = [], []
    for a, (v, n, d) in enumerate(
        [(t_err[:, i], t_limits[i], t_step) for i in range(3)]
        + [(euler[:, i], r_limits[i], r_step) for i in range(3)]
    ):
        if a == 4:
            n = min(n, math.pi / 2)  # ry is never periodic; its limit is clamped to pi/2
        if a in (3, 5) and n >= math.pi - 1e-4:
            k_max = round(2 * math.pi / d)
            k = np.mod(np.round((v + math.pi) / (2 * math.pi / k_max)), k_max)
            ok = np.ones(len(v), bool)
        else:
            k_max = round(2 * n / d) + 1
            k = np.round((v + n) / d)
            ok = (k >= 0) & (k < k_max)
        idx.append(np.clip(k, 0, k_max - 1).astype(int))
        inside.append(ok)
    t_w = np.ones(len(trans)) if t_weights is None else t_weights.astype(np.float64)
    t_w = t_w / t_w.sum()
    p = np.broadcast_to(probs.astype(np.float64), (len(trans), len(rots)))
    w = t_w[:, None] * p / p.sum(axis=1, keepdims=True)  # (T, R)
    w = w * (inside[0] & inside[1] & inside[2])[:, None] * (inside[3] & inside[4] & inside[5])
    ti, rj = np.meshgrid(np.arange(len(trans)), np.arange(len(rots)), indexing="ij")
    cell = tuple(idx[a][ti] for a in range(3)) + tuple(idx[a][rj] for a in range(3, 6))
    hist = np.zeros(acc.shape)
    np.add.at(hist, cell, w)
    hist[hist <= p_thres] = 0.0
    return float((hist * acc).sum())


def jittered_errors(rng, grid, n, axes):
    """Values of `axes` at random cell centres, moved at most 0.4 steps (away from boundaries).

    On a non-periodic axis one error in ten lies a cell beyond either end, outside the grid.
    """
    out = []
    for a in axes:
        k_max = grid.shape[a]
        k = rng.integers(0, k_max, n)
        if not grid.periodic[a]:
            k = np.where(rng.random(n) < 0.1, rng.choice([-1, k_max], n), k)
        v = grid.starts[a] + grid.steps[a] * (k + rng.uniform(-0.4, 0.4, n))
        if a == 4:  # ry beyond +-pi/2 is not an Euler angle; stay inside its end cells
            v = np.clip(v, -math.pi / 2 + 1e-3, math.pi / 2 - 1e-3)
        out.append(v)
    return np.stack(out, axis=-1)


def random_case(seed):
    rng = np.random.default_rng(seed)
    t_step = float(rng.choice([0.005, 0.01, 0.02]))
    t_limits = [t_step * int(rng.integers(0, 3)) for _ in range(3)]  # 0: a single-value axis
    r_step = math.pi / int(rng.choice([4, 6, 8]))
    r_limits = []
    for axis in range(3):
        full = (math.pi / 2, math.pi)[seed % 2] if axis == 1 else math.pi  # pi on ry: clamped
        r_limits.append(full if rng.random() < 0.5 else r_step * int(rng.integers(0, 3)))
    grid_args = (t_limits, t_step, r_limits, r_step)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the ry clamp's warning; test_grid checks it
        grid = ErrorGrid(*grid_args)
    acc = rng.random(grid.shape) < rng.uniform(0.3, 0.8)
    if seed % 3 == 0:
        acc = rng.random(grid.shape).astype(np.float32)  # a success rate
    estimate = np.eye(4)
    estimate[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    estimate[:3, 3] = rng.normal(size=3) * 0.3
    # Both regimes of the cut: fewer rotations than rotation cells, and more.
    n_r = (40, 1500)[seed // 2 % 2]
    n_t = int(rng.integers(1, 25))
    r_err = Rotation.from_euler("xyz", jittered_errors(rng, grid, n_r, (3, 4, 5))).as_matrix()
    rots = estimate[:3, :3] @ r_err
    t_err = jittered_errors(rng, grid, n_t, (0, 1, 2))
    if n_t > 3:
        t_err[1] = t_err[0]  # translations that share a cell
    trans = estimate[:3, 3] + t_err @ estimate[:3, :3].T
    if seed % 2:
        probs = rng.random((n_t, n_r)) ** 3 * (rng.random((n_t, n_r)) < 0.7)  # sparse rows
        probs[:, 0] += 0.01  # no empty row
    else:
        probs = rng.random(n_r) ** 3
    t_weights = None if seed % 4 == 1 else rng.random(n_t) + (np.arange(n_t) == 0)
    p_thres = (0.0, 1e-4, 1e-3, 5e-3)[seed // 4 % 4]
    f32 = [x if x is None else np.asarray(x, np.float32) for x in (estimate, rots, probs, trans)]
    tw = None if t_weights is None else t_weights.astype(np.float32)
    return grid, grid_args, acc, *f32, tw, p_thres


# Shared rows for even seeds, per-translation rows for odd ones; 40 or 1,500 rotations; the four
# p_thres in turn.
CASES = range(20)


@pytest.mark.parametrize("seed", CASES)
def test_factored_equals_dense_on_materialised_poses(seed):
    grid, _, acc, est, rots, probs, trans, tw, p_thres = random_case(seed)
    samples, weights = from_rotation_set(rots, probs, trans, tw)
    dense = float(success_probability(acc, grid, est, samples, weights, p_thres))
    factored = success_probability_rotation_set(acc, grid, est, rots, probs, trans, tw, p_thres)
    assert float(factored) == pytest.approx(dense, abs=1e-6)


@pytest.mark.parametrize("seed", CASES)
def test_factored_matches_numpy_reference(seed):
    grid, grid_args, acc, est, rots, probs, trans, tw, p_thres = random_case(seed)
    got = float(success_probability_rotation_set(acc, grid, est, rots, probs, trans, tw, p_thres))
    want = reference_probability(acc, grid_args, est, rots, probs, trans, tw, p_thres)
    assert got == pytest.approx(want, abs=1e-6)


def test_cases_are_not_trivial():
    """The cases mix outcomes, cover both kinds of rows and rotation keys with and without a cut,
    and the cut changes answers."""
    values, cut_changes, regimes = [], 0, set()
    for seed in CASES:
        grid, grid_args, acc, est, rots, probs, trans, tw, p_thres = random_case(seed)
        values.append(reference_probability(acc, grid_args, est, rots, probs, trans, tw, 0.0))
        cut = reference_probability(acc, grid_args, est, rots, probs, trans, tw, p_thres)
        cut_changes += abs(cut - values[-1]) > 1e-4
        regimes.add((math.prod(grid.shape[3:]) <= len(rots), probs.ndim, p_thres > 0))
    assert 0.05 < np.mean(values) < 0.95 and np.std(values) > 0.05
    assert cut_changes >= 5
    assert len(regimes) == 8


@pytest.mark.parametrize("seed", [7, 13])  # per-translation rows; both kinds of rotation keys
def test_rows_in_several_batches(seed, monkeypatch):
    """At tracker scale the (T, R) loops run over batches of rows; small batches, same answer."""
    grid, _, acc, est, rots, probs, trans, tw, _ = random_case(seed)
    assert len(trans) % 4 and probs.ndim == 2
    want = [
        float(success_probability_rotation_set(acc, grid, est, rots, probs, trans, tw, p))
        for p in (0.0, 1e-3)
    ]
    monkeypatch.setattr(rotation_set, "ROW_BATCH", 4 * len(rots))  # 4 rows, and a remainder
    kernel = jax.jit(rotation_set._kernel.__wrapped__, static_argnames=("grid", "cut"))
    got = [
        float(kernel(jp.asarray(acc), grid, est, rots, probs, trans, tw, p, p > 0))
        for p in (0.0, 1e-3)
    ]
    np.testing.assert_allclose(got, want, atol=1e-6)
    assert want[0] != want[1]


@pytest.mark.parametrize("seed", [3, 5, 2])  # per-translation rows, and shared; both key kinds
def test_jit_and_vmap_over_estimates(seed):
    grid, _, acc, est, rots, probs, trans, tw, _ = random_case(seed)
    rng = np.random.default_rng(1)
    nudges = np.tile(np.eye(4, dtype=np.float32), (48, 1, 1))
    nudges[:, :3, :3] = Rotation.from_rotvec(rng.normal(size=(48, 3)) * 0.2).as_matrix()
    nudges[:, :3, 3] = rng.normal(size=(48, 3)) * grid.t_step
    estimates = jp.asarray(est @ nudges)
    for p_thres in (0.0, 1e-3):

        def score(e, p_thres=p_thres):
            return success_probability_rotation_set(acc, grid, e, rots, probs, trans, tw, p_thres)

        batched = np.asarray(jax.jit(jax.vmap(score))(estimates))
        looped = np.array([float(score(e)) for e in estimates])
        np.testing.assert_allclose(batched, looped, atol=1e-6)
        assert np.std(looped) > 0.01  # the estimates really lead to different answers


def test_inside_users_jit_with_traced_p_thres_and_probabilities():
    grid, _, acc, est, rots, probs, trans, tw, _ = random_case(4)  # shared probabilities
    f = jax.jit(
        lambda p, pt: success_probability_rotation_set(acc, grid, est, rots, p, trans, tw, pt)
    )
    for pt in (0.0, 1e-3):
        want = float(success_probability_rotation_set(acc, grid, est, rots, probs, trans, tw, pt))
        assert float(f(probs, pt)) == pytest.approx(want, abs=1e-6)


GRID = ErrorGrid((0.02, 0.02, 0.0), 0.01, (0.5235987755982988, 0.0, math.pi), 0.2617993877991494)


def bad_rotations():
    r = np.tile(np.eye(3), (2, 1, 1))
    r[1, 0, 0] = 1.1
    return r


@pytest.mark.parametrize(
    ("name", "kwargs"),
    [
        ("acceptance", {"acceptance": np.ones((2, 2), bool)}),
        ("acceptance", {"acceptance": np.full(GRID.shape, 1.5)}),
        ("grid", {"grid": "grasp"}),
        ("estimate", {"estimate": np.eye(3)}),
        ("estimate", {"estimate": 2 * np.eye(4)}),
        ("rotations", {"rotations": np.eye(3)}),
        ("rotations", {"rotations": np.zeros((0, 3, 3))}),
        ("rotations", {"rotations": bad_rotations()}),
        ("rotations", {"rotations": np.full((2, 3, 3), np.nan)}),
        ("rotation_probs", {"rotation_probs": np.ones(3)}),
        ("rotation_probs", {"rotation_probs": np.ones((3, 2))}),
        ("rotation_probs", {"rotation_probs": -np.ones(2)}),
        ("rotation_probs", {"rotation_probs": np.array([[1.0, 0.0], [0.0, 0.0]])}),
        ("rotation_probs", {"rotation_probs": np.array([np.inf, 1.0])}),
        ("translations", {"translations": np.zeros((2, 2))}),
        ("translations", {"translations": np.zeros((0, 3))}),
        ("translations", {"translations": np.full((2, 3), np.nan)}),
        ("translation_weights", {"translation_weights": np.ones(3)}),
        ("translation_weights", {"translation_weights": np.zeros(2)}),
        ("translation_weights", {"translation_weights": np.array([1.0, -1.0])}),
        ("p_thres", {"p_thres": -0.1}),
        ("p_thres", {"p_thres": 1.0}),
    ],
)
def test_bad_input_raises_naming_the_argument(name, kwargs):
    args = {
        "acceptance": np.ones(GRID.shape, bool),
        "grid": GRID,
        "estimate": np.eye(4),
        "rotations": np.tile(np.eye(3), (2, 1, 1)),
        "rotation_probs": np.ones(2),
        "translations": np.zeros((2, 3)),
        "translation_weights": None,
        "p_thres": 0.0,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        success_probability_rotation_set(**args)
