"""The factored scorer: `P(task | ô)` for a rotation set crossed with translation samples.

Rao-Blackwellised trackers (PoseRBPF: each translation particle carries a distribution over a
rotation codebook) and rotation-grid densities (SpyroPose, implicit-PDF) give `T` translations
`t_i` with weights `w_i` and `R` rotations `R_j` with probabilities `p(j | i)`: `T * R` hypotheses.
The error of hypothesis `(R_j, t_i)` against the estimate `X̂ = (R̂, t̂)` has rotation `R̂ᵀ R_j`
(rotation `j` alone) and translation `R̂ᵀ (t_i - t̂)` (translation `i` alone), so each rotation's
and each translation's cell is computed once, and

    P = Σ_i w_i Σ_j p(j | i) · 1_acc[cell_t(i), cell_r(j)]

is a gather over a (T, R) table, after O(T + R) pose arithmetic instead of O(T · R).

With `p_thres`, the cell probabilities `P(ε_n | ô)` are needed. They are the product of the
one-hot (translation cells x T) matrix and the (T x rotation cells) histograms of the rows; only
the translation cells that hold a sample are formed, as `same @ (rows' histograms)` with `same` the
(T, T) "same translation cell" matrix, and each cell is counted once, at the first translation in
it. The rotation histograms are over the grid's rotation cells when there are no more of those
than rotations, and otherwise over the distinct cells the rotations occupy (found by a sort), so
nothing larger than T x min(R, rotation cells) is formed.
"""

import functools
import math

import jax
import jax.numpy as jp
import numpy as np
from jax.typing import ArrayLike

from taskpose_mjx.core import se3
from taskpose_mjx.core.grid import ErrorGrid
from taskpose_mjx.core.success_probability import (
    check_acceptance,
    check_p_thres,
    check_poses,
    check_rotations,
    check_weights,
)

_HIGHEST = jax.lax.Precision.HIGHEST  # float32 products, not TF32, on GPUs
ROW_BATCH = 1 << 22  # hypotheses per batch of rows in the (T, R) loops


def success_probability_rotation_set(
    acceptance: ArrayLike,
    grid: ErrorGrid,
    estimate: ArrayLike,
    rotations: ArrayLike,
    rotation_probs: ArrayLike,
    translations: ArrayLike,
    translation_weights: ArrayLike | None = None,
    p_thres: float | ArrayLike = 0.0,
) -> jax.Array:
    """Success probability of a rotation set crossed with translation samples, without the product.

    Equals `success_probability` on the `T * R` poses `(rotations[j], translations[i])` with
    weights `w_i * p(j | i)` (what `distributions.from_rotation_set` builds), at O(T + R) pose
    arithmetic. Pure and jit-compatible with `grid` static; `jax.vmap` over estimates works.
    Called with concrete arrays it validates its inputs first; under a trace only shapes are
    checked.

    Args:
      acceptance: array of `grid.shape`, bool or float in [0, 1]: `1_acc(ε_n)` (or a success rate).
      grid: the error grid the acceptance map was simulated on.
      estimate: (4, 4) pose estimate `X̂` (camera -> object).
      rotations: (R, 3, 3) rotation matrices of the set (e.g. a tracker's codebook).
      rotation_probs: (R,) probabilities shared by all translations, or (T, R), one row per
        translation; each row is non-negative with a positive sum, normalised here.
      translations: (T, 3) translation samples (camera frame, like the estimate's).
      translation_weights: (T,) non-negative weights with a positive sum, normalised here;
        uniform when None.
      p_thres: cells of the estimated error space with probability at most this are dropped.

    Returns:
      A scalar float array in [0, 1].

    Raises:
      ValueError: naming the argument, on a wrong shape, or (eagerly) non-finite values, rotations
        or an estimate that are not orthonormal within 1e-4, negative probabilities or weights, a
        row or weights with a zero sum, or acceptance values outside [0, 1].
    """
    if not isinstance(grid, ErrorGrid):
        raise ValueError(f"grid must be an ErrorGrid, got {type(grid).__name__}")
    args = (acceptance, estimate, rotations, rotation_probs, translations, translation_weights)
    _check_shapes(grid, *args)
    if not any(isinstance(a, jax.core.Tracer) for a in (*args, p_thres)):
        _check_values(*args, p_thres)
    cut = isinstance(p_thres, jax.core.Tracer) or float(np.asarray(p_thres)) > 0.0
    return _kernel(jp.asarray(acceptance), grid, *args[1:], p_thres, cut)


@functools.partial(jax.jit, static_argnames=("grid", "cut", "row_loop"))
def _kernel(
    acceptance,
    grid,
    estimate,
    rotations,
    probs,
    translations,
    t_weights,
    p_thres,
    cut,
    row_loop=True,
):
    # `row_loop=False` maps over rows with vmap instead (one fused loop): kept for benchmarks.py,
    # which times both on each device.
    estimate, probs = jp.asarray(estimate), jp.asarray(probs)
    arrays = [rotations, probs, translations] + ([] if t_weights is None else [t_weights])
    dtype = jp.promote_types(jp.result_type(*arrays), float)
    ra, ta = estimate[:3, :3], estimate[:3, 3]
    # O(R + T) pose arithmetic: the cells of the rotation errors and of the translation errors.
    flat_r, in_r = grid.nearest(se3.relative_euler(ra, rotations), axes=(3, 4, 5))
    d = jp.asarray(translations) - ta
    t_err = jp.stack([sum(ra[k, i] * d[:, k] for k in range(3)) for i in range(3)], axis=-1)
    flat_t, in_t = grid.nearest(t_err, axes=(0, 1, 2))
    cells_r = math.prod(grid.shape[3:])
    table = acceptance.reshape(-1).astype(dtype)  # C order: translation cell, rotation cell
    n_t, n_r = t_err.shape[0], flat_r.shape[0]
    w = jp.ones((n_t,), dtype) if t_weights is None else jp.asarray(t_weights, dtype)
    w_in = jp.where(in_t, w, 0.0) / jp.sum(w)  # normalised; outside translations carry nothing
    shared = probs.ndim == 1
    probs = probs.astype(dtype)
    scale = w_in / jp.sum(probs, axis=-1)  # (T,): each row's weight over its sum
    # Rotation keys: the rotation cells themselves, or, when there are more cells than rotations
    # and the cut needs a histogram, the distinct cells occupied.
    if cells_r <= n_r or not cut:
        n_keys, key, key_cell = cells_r, flat_r, jp.arange(cells_r)
    else:
        key_cell, key = jp.unique(flat_r, size=n_r, fill_value=0, return_inverse=True)
        n_keys, key = n_r, key.reshape(-1)

    key_in = jp.where(in_r, key, n_keys)  # rotations outside the grid: out of range, dropped

    def rotation_histogram(p_row):  # (R,) -> (keys,)
        return jax.ops.segment_sum(p_row, key_in, num_segments=n_keys)

    def over_rows(f, xs):
        # Rows in batches of ~4 M hypotheses. The loop also keeps the per-rotation cells
        # materialised: fused into a (T, R) loop, XLA would redo each rotation's pose arithmetic
        # once per translation, the O(T * R) work this kernel exists to avoid.
        if not row_loop:
            return jax.vmap(f)(xs)
        return jax.lax.map(f, xs, batch_size=max(1, min(n_t, ROW_BATCH // n_r)))

    if not cut:
        if cells_r <= n_r and shared:
            # Histogram the rotations once; then a (T, rotation cells) dot product.
            rows = table.reshape(-1, cells_r)[flat_t]
            return jp.einsum("i,ic,c->", scale, rows, rotation_histogram(probs), precision=_HIGHEST)

        # The gather over the (T, R) table, row by row.
        def row_sum(cell_t, p_row):
            acc = table[cell_t * cells_r + flat_r]
            return jp.sum(jp.where(in_r, acc * p_row, 0.0))

        if shared:
            sums = over_rows(lambda cell_t: row_sum(cell_t, probs), flat_t)
        else:
            sums = over_rows(lambda args: row_sum(*args), (flat_t, probs))
        return jp.sum(scale * sums)

    # The cut needs each cell's probability: at the translations' cells, (same-cell matrix) x
    # (rows' rotation histograms), each cell counted at the first translation in it.
    same = (flat_t[:, None] == flat_t[None, :]) & in_t[:, None] & in_t[None, :]
    first = in_t & ~jp.any(jp.tril(same, k=-1), axis=1)
    if shared:
        cell_t = jp.matmul(same.astype(dtype), scale, precision=_HIGHEST)
        mass = cell_t[:, None] * rotation_histogram(probs)[None, :]
    else:
        weighted = same.astype(dtype) * scale[None, :]
        h_r = over_rows(rotation_histogram, probs)  # (T, keys)
        mass = jp.matmul(weighted, h_r, precision=_HIGHEST)
    acc = table[flat_t[:, None] * cells_r + key_cell[None, :]]
    return jp.sum(jp.where(first[:, None] & (mass > p_thres), mass * acc, 0.0))


def _check_shapes(grid, acceptance, estimate, rotations, probs, translations, t_weights) -> None:
    if jp.shape(acceptance) != grid.shape:
        raise ValueError(
            f"acceptance has shape {jp.shape(acceptance)}, but grid.shape is {grid.shape}"
        )
    if jp.shape(estimate) != (4, 4):
        raise ValueError(f"estimate must have shape (4, 4), got {jp.shape(estimate)}")
    r = jp.shape(rotations)
    if len(r) != 3 or r[1:] != (3, 3) or r[0] < 1:
        raise ValueError(f"rotations must have shape (R, 3, 3) with R >= 1, got {r}")
    t = jp.shape(translations)
    if len(t) != 2 or t[1] != 3 or t[0] < 1:
        raise ValueError(f"translations must have shape (T, 3) with T >= 1, got {t}")
    if jp.shape(probs) not in ((r[0],), (t[0], r[0])):
        raise ValueError(
            f"rotation_probs must have shape ({r[0]},) or ({t[0]}, {r[0]}), got {jp.shape(probs)}"
        )
    if t_weights is not None and jp.shape(t_weights) != (t[0],):
        raise ValueError(
            f"translation_weights must have shape ({t[0]},) to match translations, "
            f"got {jp.shape(t_weights)}"
        )


def _check_values(acceptance, estimate, rotations, probs, translations, t_weights, p_thres) -> None:
    check_acceptance(acceptance)
    check_poses("estimate", np.asarray(estimate)[None])
    check_rotations("rotations", np.asarray(rotations))
    probs = np.asarray(probs)
    check_weights("rotation_probs", probs, axis=-1)
    if not np.all(np.isfinite(np.asarray(translations))):
        raise ValueError("translations must be finite (found NaN or inf)")
    if t_weights is not None:
        check_weights("translation_weights", np.asarray(t_weights))
    check_p_thres(p_thres)
