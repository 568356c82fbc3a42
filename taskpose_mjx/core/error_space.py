"""The estimated error space `P(ε_n | ô)`: pose samples as errors of the estimate, binned on the grid.

A sample `x` of the pose distribution is a possible true pose, so `ε = inv(X̂) · x` is a possible error
of the estimate `X̂`. Each error snaps to its nearest grid cell; the normalised weights summed per cell
give `P(ε_n | ô)`, and cells with `P <= p_thres` are dropped. Mass outside the grid stays out of every
cell, so the cells sum to the fraction of the distribution the grid covers.
"""

import jax
import jax.numpy as jp
from jax.typing import ArrayLike

from taskpose_mjx.core import se3
from taskpose_mjx.core.grid import ErrorGrid


def sample_errors(estimate: ArrayLike, samples: ArrayLike) -> jax.Array:
    """Error 6-vectors (N, 6) of pose samples (N, 4, 4) with respect to the estimate (4, 4)."""
    return se3.relative_error(estimate, samples)


def sample_cells(
    grid: ErrorGrid, estimate: ArrayLike, samples: ArrayLike
) -> tuple[jax.Array, jax.Array]:
    """Nearest cell of each sample's error: `(flat_index, inside)` as `ErrorGrid.nearest` gives."""
    return grid.nearest(sample_errors(estimate, samples))


def normalized_weights(weights: ArrayLike | None, n: int) -> jax.Array:
    """Weights (n,) scaled to sum to one; uniform when `weights` is None."""
    if weights is None:
        return jp.full((n,), 1.0 / n)
    w = jp.asarray(weights)
    return w / jp.sum(w)


def cell_probabilities(
    grid: ErrorGrid,
    estimate: ArrayLike,
    samples: ArrayLike,
    weights: ArrayLike | None = None,
    p_thres: float | ArrayLike = 0.0,
) -> jax.Array:
    """The estimated error space `P(ε_n | ô)` as an array of `grid.shape`.

    Args:
      grid: the error grid (static).
      estimate: (4, 4) pose estimate `X̂`.
      samples: (N, 4, 4) pose samples.
      weights: (N,) non-negative weights, normalised here; uniform when None.
      p_thres: cells whose probability is at most this are set to zero.

    Returns:
      float array of `grid.shape`; it sums to the in-grid fraction of the weight (before the cut).
    """
    flat, inside = sample_cells(grid, estimate, samples)
    w = normalized_weights(weights, flat.shape[0]) * inside
    p = jax.ops.segment_sum(w, flat, num_segments=grid.size)
    return jp.where(p > p_thres, p, 0.0).reshape(grid.shape)
