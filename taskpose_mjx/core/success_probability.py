"""The task success probability `P(task | ô) = Σ_n 1_acc(ε_n) · P(ε_n | ô)`.

`P(ε_n | ô)` is the estimated error space (`error_space.py`); mass outside the grid and cells at or
below `p_thres` contribute nothing, so they count as failure.
"""

import functools

import jax
import jax.numpy as jp
import numpy as np
from jax.typing import ArrayLike

from taskpose_mjx.core.error_space import normalized_weights, sample_errors
from taskpose_mjx.core.grid import ErrorGrid

ROTATION_TOLERANCE = 1e-4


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
    flat, inside = grid.nearest(sample_errors(estimate, samples))
    w = normalized_weights(weights, flat.shape[0]) * inside
    acc = acceptance.reshape(-1).astype(w.dtype)[flat]
    if cut:
        cell_p = jax.ops.segment_sum(w, flat, num_segments=grid.size)
        acc = jp.where(cell_p[flat] > p_thres, acc, 0.0)
    return jp.sum(w * acc)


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
    acc = np.asarray(acceptance)
    if acc.dtype != bool:
        if not np.issubdtype(acc.dtype, np.number):
            raise ValueError(f"acceptance must be bool or numeric, got dtype {acc.dtype}")
        if not np.all(np.isfinite(acc)) or acc.min() < 0 or acc.max() > 1:
            raise ValueError("acceptance values must be finite and in [0, 1]")
    _check_poses("estimate", np.asarray(estimate)[None])
    _check_poses("samples", np.asarray(samples))
    if weights is not None:
        w = np.asarray(weights)
        if not np.all(np.isfinite(w)):
            raise ValueError("weights must be finite")
        if w.min() < 0:
            raise ValueError(f"weights must be non-negative, got a minimum of {w.min()}")
        if not w.sum() > 0:
            raise ValueError("weights must have a positive sum")
    p = np.asarray(p_thres)
    if p.shape != () or not np.isfinite(p) or not 0 <= p < 1:
        raise ValueError(f"p_thres must be a finite scalar in [0, 1), got {p_thres!r}")


def _check_poses(name: str, t: np.ndarray) -> None:
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{name} must be finite (found NaN or inf)")
    if np.abs(t[:, 3] - np.array([0.0, 0.0, 0.0, 1.0])).max() > ROTATION_TOLERANCE:
        raise ValueError(f"{name} must be homogeneous transforms with last row [0, 0, 0, 1]")
    r = t[:, :3, :3].astype(np.float64)
    gram = np.einsum("nki,nkj->nij", r, r)
    error = np.abs(gram - np.eye(3)).max(axis=(1, 2))
    bad = np.flatnonzero((error > ROTATION_TOLERANCE) | (np.linalg.det(r) <= 0))
    if bad.size:
        raise ValueError(
            f"{name} must have orthonormal rotations (tolerance {ROTATION_TOLERANCE}); "
            f"{bad.size} are not, first at index {bad[0]} (error {error[bad[0]]:.2e})"
        )
