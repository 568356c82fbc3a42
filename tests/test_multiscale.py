"""Tests of the multiscale map's scoring against a plain numpy reference on hand-built maps."""

import math

import jax
import jax.numpy as jp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.core.multiscale import (
    MultiscaleAcceptance,
    RefineSpec,
    level_factors,
)
from taskpose_mjx.core.rotation_set import success_probability_rotation_set
from taskpose_mjx.core.success_probability import success_probability


def small_grid() -> ErrorGrid:
    """5 x 5 x 1 x 1 x 3 x 12: tx, ty at 1 cm, tz and rx single-valued, ry ±30°, rz periodic."""
    return ErrorGrid((0.02, 0.02, 0.0), 0.01, (0.0, math.pi / 6, math.pi), math.pi / 6)


def reference_value(grid, level0, blocks, factor, error):
    """Plain numpy: the level-0 cell by rounding, then the nearest child of each refined parent.

    `blocks` maps a level-0 flat index to its children's values (an array of the block shape,
    one refined level).
    """
    idx, centre = [], []
    for a in range(6):
        x = (error[a] - grid.starts[a]) / grid.steps[a]
        k = int(np.round(x))
        if grid.periodic[a]:
            k %= grid.shape[a]
        elif not 0 <= k < grid.shape[a]:
            return None
        idx.append(k)
        centre.append(grid.axes[a][k])
    flat = int(np.ravel_multi_index(idx, grid.shape))
    if flat not in blocks:
        return float(level0.reshape(-1)[flat])
    children = blocks[flat]
    local = []
    for a in range(6):
        f = children.shape[a]
        d = error[a] - centre[a]
        if grid.periodic[a]:
            d = (d + math.pi) % (2 * math.pi) - math.pi
        offsets = (np.arange(f) - (f - 1) / 2) * grid.steps[a] / f
        local.append(int(np.argmin(np.abs(d - offsets))))
    return float(children[tuple(local)])


def random_poses(rng, errors):
    out = np.tile(np.eye(4), (len(errors), 1, 1))
    out[:, :3, :3] = Rotation.from_euler("xyz", errors[:, 3:]).as_matrix()
    out[:, :3, 3] = errors[:, :3]
    return out


@pytest.mark.parametrize("factor", [2, 3])
def test_one_refined_block_scores_each_sample_from_the_right_level(factor):
    grid = small_grid()
    rng = np.random.default_rng(factor)
    level0 = rng.uniform(size=grid.shape).astype(np.float32)
    spec = RefineSpec(levels=1, factor=factor)
    (f,) = level_factors(grid, spec)
    assert f == (factor, factor, 1, 1, factor, factor)  # single-value axes stay whole
    # Refine the cell at the rz seam (rz = -pi) and next to the ry edge, so periodic wrap and
    # the non-periodic edge both matter.
    parent_idx = (2, 1, 0, 0, 2, 0)
    parent = int(np.ravel_multi_index(parent_idx, grid.shape))
    children = rng.uniform(size=f).astype(np.float32)
    table = np.full(grid.size, -1, np.int32)
    table[parent] = 0
    acc = MultiscaleAcceptance(
        grid, (f,), jp.asarray(level0), (jp.asarray(table),), (jp.asarray(children.reshape(-1)),)
    )
    # Samples concentrated on the refined cell and its neighbours, plus some anywhere.
    centre = np.array([grid.axes[a][k] for a, k in enumerate(parent_idx)])
    near = centre + rng.uniform(-1, 1, size=(3000, 6)) * np.array(grid.steps) * 0.6
    anywhere = rng.uniform(-1, 1, size=(1000, 6)) * np.array([0.03, 0.03, 0.0, 0, 0.7, np.pi])
    errors = np.concatenate([near, anywhere])
    errors[:, 2:4] = 0.0
    errors[:, 5] = (errors[:, 5] + np.pi) % (2 * np.pi) - np.pi
    errors[:, 4] = np.clip(errors[:, 4], -1.5, 1.5)
    expected = np.array(
        [
            np.nan if (v := reference_value(grid, level0, {parent: children}, factor, e)) is None
            else v
            for e in errors
        ]
    )  # fmt: skip
    value, _, inside = acc.lookup(jp.asarray(errors, jp.float32))
    np.testing.assert_array_equal(np.asarray(inside), ~np.isnan(expected))
    ok = ~np.isnan(expected)
    in_parent = np.isin(expected, children)
    assert ok.sum() > 2000 and in_parent.sum() > 500 and (ok & ~in_parent).sum() > 500
    np.testing.assert_allclose(np.asarray(value)[ok], expected[ok], rtol=0, atol=0)
    # Scoring: the weighted mean of the reference values, outside counting as failure.
    estimate = random_poses(rng, rng.normal(0, 0.1, size=(1, 6)) * [0.1, 0.1, 0.1, 1, 1, 1])[0]
    samples = estimate @ random_poses(rng, errors)
    weights = rng.uniform(0.1, 1.0, size=len(errors))
    p = success_probability(acc, grid, estimate, samples, weights)
    truth = _reference_score(grid, level0, {parent: children}, factor, estimate, samples, weights)
    np.testing.assert_allclose(float(p), truth, atol=2e-5)


def _reference_score(grid, level0, blocks, factor, estimate, samples, weights):
    inv = np.linalg.inv(estimate)
    rel = inv @ samples
    err = np.concatenate(
        [rel[:, :3, 3], Rotation.from_matrix(rel[:, :3, :3]).as_euler("xyz")], axis=1
    )
    vals = [reference_value(grid, level0, blocks, factor, e) for e in err]
    vals = np.array([0.0 if v is None else v for v in vals])
    return float(np.sum(weights * vals) / np.sum(weights))


def test_without_refined_blocks_it_equals_the_dense_scorer():
    grid = small_grid()
    rng = np.random.default_rng(0)
    level0 = rng.uniform(size=grid.shape)
    (f,) = level_factors(grid, RefineSpec(levels=1))
    acc = MultiscaleAcceptance(
        grid, (f,), jp.asarray(level0), (jp.full(grid.size, -1, jp.int32),), (jp.zeros(0),)
    )
    errors = rng.uniform(-1, 1, size=(2000, 6)) * np.array([0.03, 0.03, 0.0, 0, 0.7, np.pi])
    samples = random_poses(rng, errors)
    for p_thres in (0.0, 0.002):
        dense = success_probability(level0, grid, np.eye(4), samples, p_thres=p_thres)
        multi = success_probability(acc, grid, np.eye(4), samples, p_thres=p_thres)
        np.testing.assert_allclose(float(multi), float(dense), atol=1e-6)


@pytest.mark.parametrize("p_thres", [0.0, 1e-4])
def test_factored_scorer_on_a_multiscale_map_equals_the_product_distribution(p_thres):
    from taskpose_mjx.core.distributions import from_rotation_set

    grid = small_grid()
    rng = np.random.default_rng(5)
    level0 = rng.uniform(size=grid.shape).astype(np.float32)
    (f,) = level_factors(grid, RefineSpec(levels=1, factor=2))
    parents = rng.choice(grid.size, size=40, replace=False)
    table = np.full(grid.size, -1, np.int32)
    table[parents] = np.arange(40)
    children = rng.uniform(size=40 * math.prod(f)).astype(np.float32)
    acc = MultiscaleAcceptance(
        grid, (f,), jp.asarray(level0), (jp.asarray(table),), (jp.asarray(children),)
    )
    estimate = random_poses(rng, np.array([[0.004, -0.003, 0.0, 0.0, 0.05, 0.3]]))[0]
    rot_err = rng.uniform(-1, 1, size=(60, 6)) * [0, 0, 0, 0, 0.6, np.pi]
    rotations = (estimate[:3, :3] @ random_poses(rng, rot_err)[:, :3, :3]).astype(np.float32)
    translations = estimate[:3, 3] + rng.uniform(-0.025, 0.025, size=(30, 3)) * [1, 1, 0]
    probs = rng.uniform(0.1, 1.0, size=(30, 60))
    weights = rng.uniform(0.1, 1.0, size=30)
    factored = success_probability_rotation_set(
        acc, grid, estimate, rotations, probs, translations, weights, p_thres
    )
    samples, w = from_rotation_set(rotations, probs, translations, weights)
    dense = success_probability(acc, grid, estimate, samples, w, p_thres=p_thres)
    np.testing.assert_allclose(float(factored), float(dense), atol=2e-5)
    assert 0.05 < float(dense) < 0.95


def test_bad_multiscale_inputs_are_refused_naming_the_argument():
    grid = small_grid()
    (f,) = level_factors(grid, RefineSpec(levels=1))
    table = jp.full(grid.size, -1, jp.int32)
    acc = MultiscaleAcceptance(grid, (f,), jp.zeros(grid.shape), (table,), (jp.zeros(0),))
    other = ErrorGrid((0.02, 0.02, 0.0), 0.01, (0.0, 0.0, math.pi), math.pi / 6)
    with pytest.raises(ValueError, match="multiscale map on the grid"):
        success_probability(acc, other, np.eye(4), np.eye(4)[None])
    with pytest.raises(ValueError, match="samples"):
        success_probability(acc, grid, np.eye(4), np.eye(4))
    bad = MultiscaleAcceptance(grid, (f,), jp.zeros(grid.shape), (table,), (jp.full(16, 2.0),))
    with pytest.raises(ValueError, match="acceptance values"):
        success_probability(bad, grid, np.eye(4), np.eye(4)[None])
    with pytest.raises(ValueError, match="weights"):
        success_probability(acc, grid, np.eye(4), np.eye(4)[None], -np.ones(1))


def test_jit_and_vmap_over_estimates():
    grid = small_grid()
    rng = np.random.default_rng(1)
    (f,) = level_factors(grid, RefineSpec(levels=1))
    table = np.full(grid.size, -1, np.int32)
    table[7] = 0
    acc = MultiscaleAcceptance(
        grid, (f,), jp.asarray(rng.uniform(size=grid.shape)), (jp.asarray(table),),
        (jp.asarray(rng.uniform(size=math.prod(f))),),
    )  # fmt: skip
    errors = rng.uniform(-1, 1, size=(300, 6)) * np.array([0.03, 0.03, 0.0, 0, 0.7, np.pi])
    samples = random_poses(rng, errors)
    estimates = random_poses(rng, rng.normal(0, 0.01, size=(4, 6)))
    batched = jax.jit(jax.vmap(lambda e: success_probability(acc, grid, e, samples)))(estimates)
    looped = [float(success_probability(acc, grid, e, samples)) for e in estimates]
    np.testing.assert_allclose(np.asarray(batched), looped, atol=1e-6)
