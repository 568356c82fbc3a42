"""The task success probability `P(task | ô) = Σ_n 1_acc(ε_n) · P(ε_n | ô)`.

`P(ε_n | ô)` is the estimated error space (`error_space.py`); mass outside the grid and cells at or
below `p_thres` contribute nothing, so they count as failure.
"""

import functools

import jax
import jax.numpy as jp
import numpy as np
from jax.typing import ArrayLike

from taskpose_mjx.core import pallas_kernel
from taskpose_mjx.core.error_space import sample_cells
from taskpose_mjx.core.grid import ErrorGrid

ROTATION_TOLERANCE = 1e-4
# From this many float32 samples on, CUDA devices run the Pallas kernel when there is no cut: at
# 100 K both kernels take the same time on an H100, at 10 M the Pallas one half (BENCHMARKS.md).
PALLAS_MIN_SAMPLES = 1 << 17


def success_probability(
    acceptance: ArrayLike,
    grid: ErrorGrid,
    estimate: ArrayLike,
    samples: ArrayLike,
    weights: ArrayLike | None = None,
    p_thres: float | ArrayLike = 0.0,
) -> jax.Array:
    """Probability that the task succeeds given a pose estimate and a pose distribution.

    Pure and jit-compatible with `grid` static; `jax.vmap` over estimates or sample sets works.
    Called with concrete arrays it validates its inputs first; under a trace only shapes are checked.

    Args:
      acceptance: array of `grid.shape`, bool or float in [0, 1]: `1_acc(ε_n)` (or a success rate).
      grid: the error grid the acceptance map was simulated on.
      estimate: (4, 4) pose estimate `X̂` (camera -> object).
      samples: (N, 4, 4) samples of the pose distribution, possible true poses.
      weights: (N,) non-negative weights with a positive sum, normalised here; uniform when None.
      p_thres: cells of the estimated error space with probability at most this are dropped.

    Returns:
      A scalar float array in [0, 1].

    Raises:
      ValueError: naming the argument, on a wrong shape, or (eagerly) non-finite values, rotations
        that are not orthonormal within 1e-4, negative weights or a zero weight sum, or acceptance
        values outside [0, 1].
    """
    if not isinstance(grid, ErrorGrid):
        raise ValueError(f"grid must be an ErrorGrid, got {type(grid).__name__}")
    _check_shapes(acceptance, grid, estimate, samples, weights)
    args = (acceptance, estimate, samples, weights, p_thres)
    if not any(isinstance(a, jax.core.Tracer) for a in args):
        _check_values(*args)
    # Without a cut, a gather of the acceptance at each sample's cell replaces the histogram.
    cut = isinstance(p_thres, jax.core.Tracer) or float(np.asarray(p_thres)) > 0.0
    return _kernel(jp.asarray(acceptance), grid, estimate, samples, weights, p_thres, cut)


@functools.partial(jax.jit, static_argnames=("grid", "cut"))
def _kernel(acceptance, grid, estimate, samples, weights, p_thres, cut):
    args = (acceptance, estimate, samples, weights, p_thres)
    xla = functools.partial(_xla_kernel, grid=grid, cut=cut)
    if cut or samples.shape[0] < PALLAS_MIN_SAMPLES or jp.result_type(samples) != jp.float32:
        return xla(*args)
    # Chosen when the computation is lowered for its device: the compiler sees one branch.
    return jax.lax.platform_dependent(
        *args,
        cuda=lambda a, e, s, w, _: pallas_kernel.dense(a, e, s, w, grid=grid),
        default=xla,
    )


def _xla_kernel(acceptance, estimate, samples, weights, p_thres, *, grid, cut):
    # One pass over the samples: pose arithmetic, cell index and gather (or the scatter's index)
    # fuse into one loop, so no per-sample error or index array is written. Weights are
    # normalised by their sum at the end.
    flat, inside = sample_cells(grid, estimate, samples)
    dtype = jp.promote_types(
        jp.result_type(samples, *([] if weights is None else [weights])), float
    )
    table = acceptance.reshape(-1).astype(dtype)
    w = jp.ones((), dtype) if weights is None else jp.asarray(weights, dtype)
    total = flat.shape[0] if weights is None else jp.sum(w)
    if not cut:
        # Without a cut, a gather of the acceptance at each sample's cell replaces the histogram.
        return jp.sum(jp.where(inside, w * table[flat], 0.0)) / total
    # Samples outside the grid get an out-of-range cell, which the scatter drops: the weights
    # then enter unchanged, and only the cell index depends on the pose arithmetic.
    cell = jp.where(inside, flat, grid.size)
    w = jp.broadcast_to(w, flat.shape)
    cell_p = jax.ops.segment_sum(w, cell, num_segments=grid.size) / total
    return jp.sum(jp.where(cell_p > p_thres, cell_p * table, 0.0))


def _check_shapes(acceptance, grid, estimate, samples, weights) -> None:
    if jp.shape(acceptance) != grid.shape:
        raise ValueError(
            f"acceptance has shape {jp.shape(acceptance)}, but grid.shape is {grid.shape}"
        )
    if jp.shape(estimate) != (4, 4):
        raise ValueError(f"estimate must have shape (4, 4), got {jp.shape(estimate)}")
    s = jp.shape(samples)
    if len(s) != 3 or s[1:] != (4, 4) or s[0] < 1:
        raise ValueError(f"samples must have shape (N, 4, 4) with N >= 1, got {s}")
    if weights is not None and jp.shape(weights) != (s[0],):
        raise ValueError(
            f"weights must have shape ({s[0]},) to match samples, got {jp.shape(weights)}"
        )


def _check_values(acceptance, estimate, samples, weights, p_thres) -> None:
    check_acceptance(acceptance)
    check_poses("estimate", np.asarray(estimate)[None])
    check_poses("samples", np.asarray(samples))
    if weights is not None:
        check_weights("weights", np.asarray(weights))
    check_p_thres(p_thres)


# The eager checks below are shared with the factored scorer (`rotation_set.py`).


def check_acceptance(acceptance: ArrayLike) -> None:
    """Raises ValueError unless `acceptance` is bool, or numeric, finite and in [0, 1]."""
    acc = np.asarray(acceptance)
    if acc.dtype != bool:
        if not np.issubdtype(acc.dtype, np.number):
            raise ValueError(f"acceptance must be bool or numeric, got dtype {acc.dtype}")
        if not np.all(np.isfinite(acc)) or acc.min() < 0 or acc.max() > 1:
            raise ValueError("acceptance values must be finite and in [0, 1]")


def check_weights(name: str, w: np.ndarray, axis: int | None = None) -> None:
    """Raises ValueError unless `w` is finite, non-negative and sums (along `axis`) to > 0."""
    if not np.all(np.isfinite(w)):
        raise ValueError(f"{name} must be finite")
    if w.min() < 0:
        raise ValueError(f"{name} must be non-negative, got a minimum of {w.min()}")
    sums = np.atleast_1d(w.sum(axis=axis))
    if not np.all(sums > 0):
        where = "" if axis is None else f"; row {int(np.flatnonzero(~(sums > 0))[0])} does not"
        raise ValueError(f"{name} must have a positive sum{where}")


def check_p_thres(p_thres: float | ArrayLike) -> None:
    """Raises ValueError unless `p_thres` is a finite scalar in [0, 1)."""
    p = np.asarray(p_thres)
    if p.shape != () or not np.isfinite(p) or not 0 <= p < 1:
        raise ValueError(f"p_thres must be a finite scalar in [0, 1), got {p_thres!r}")


def check_poses(name: str, t: np.ndarray) -> None:
    """Raises ValueError unless `t` holds finite (n, 4, 4) rigid transforms."""
    if not np.isfinite(t).all():
        raise ValueError(f"{name} must be finite (found NaN or inf)")
    if np.abs(t[:, 3] - np.array([0.0, 0.0, 0.0, 1.0], t.dtype)).max() > ROTATION_TOLERANCE:
        raise ValueError(f"{name} must be homogeneous transforms with last row [0, 0, 0, 1]")
    check_rotations(name, t[:, :3, :3])


def check_rotations(name: str, r: np.ndarray) -> None:
    """Raises ValueError unless `r` holds finite (n, 3, 3) rotations, orthonormal within 1e-4."""
    if not np.isfinite(r).all():
        raise ValueError(f"{name} must be finite (found NaN or inf)")
    # Column by column, in the input's precision (float32 round-off is far below the tolerance):
    # with millions of samples this check would otherwise cost more than the kernel.
    c = [r[:, :, j] for j in range(3)]
    error = np.zeros(len(r), r.dtype if np.issubdtype(r.dtype, np.floating) else np.float64)
    for i in range(3):
        for j in range(i, 3):
            g = np.einsum("nk,nk->n", c[i], c[j])
            np.maximum(error, np.abs(g - 1.0) if i == j else np.abs(g), out=error)
    det = np.einsum("nk,nk->n", c[0], np.cross(c[1], c[2]))
    bad = np.flatnonzero((error > ROTATION_TOLERANCE) | (det <= 0))
    if bad.size:
        raise ValueError(
            f"{name} must have orthonormal rotations (tolerance {ROTATION_TOLERANCE}); "
            f"{bad.size} are not, first at index {bad[0]} (error {error[bad[0]]:.2e})"
        )
