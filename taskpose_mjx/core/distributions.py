"""Adapters from common pose-distribution formats to the scorer's `(samples, weights)` pair.

Every adapter returns `samples (N, 4, 4)` float32 poses and `weights (N,)` float32 summing to one.
"""

import numpy as np
from jax.typing import ArrayLike
from scipy.spatial.transform import Rotation


def from_particles(samples: ArrayLike, weights: ArrayLike | None = None):
    """Weighted (N, 4, 4) pose particles, weights uniform when None.

    Raises:
      ValueError: if the shapes disagree or the weights are negative or sum to zero.
    """
    s = np.asarray(samples, dtype=np.float32)
    if s.ndim != 3 or s.shape[1:] != (4, 4) or len(s) == 0:
        raise ValueError(f"samples must have shape (N, 4, 4) with N >= 1, got {s.shape}")
    return s, _normalize("weights", weights, len(s))


def from_positions_quaternions(
    positions: ArrayLike, quaternions: ArrayLike, weights: ArrayLike | None = None
):
    """Particles given as positions (N, 3) and unit quaternions (N, 4) in `(w, x, y, z)` order.

    Raises:
      ValueError: if the shapes disagree, a quaternion is far from unit norm, or bad weights.
    """
    p = np.asarray(positions, dtype=np.float64)
    q = np.asarray(quaternions, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
        raise ValueError(f"positions must have shape (N, 3) with N >= 1, got {p.shape}")
    if q.shape != (len(p), 4):
        raise ValueError(f"quaternions must have shape ({len(p)}, 4) in wxyz order, got {q.shape}")
    norm = np.linalg.norm(q, axis=1)
    if not np.all(np.abs(norm - 1.0) < 1e-3):
        raise ValueError("quaternions must have unit norm (wxyz); normalise them first")
    rot = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()
    return _poses(rot, p), _normalize("weights", weights, len(p))


def from_rotation_set(
    rotations: ArrayLike,
    rotation_probs: ArrayLike,
    translations: ArrayLike,
    translation_weights: ArrayLike | None = None,
):
    """A discrete rotation set with probabilities, crossed with translation samples.

    The form of Rao-Blackwellised trackers (PoseRBPF: each translation particle carries a
    distribution over a rotation codebook) and of rotation-grid densities (SpyroPose, implicit-PDF):
    sample `(t, r)` has weight `w_t * p(r | t)`.

    This materialises all `T * R` poses (a PoseRBPF posterior, 100 x 191,808, is 1.2 GB of float32
    poses). To score such a distribution, use `success_probability_rotation_set`, which takes the
    rotations, probabilities and translations as they are and gives the same probability at
    O(T + R) pose arithmetic; this adapter is for the other consumers of `(samples, weights)`.

    Args:
      rotations: (R, 3, 3) rotation matrices, or (R, 4) unit quaternions in `(w, x, y, z)` order.
      rotation_probs: (R,) probabilities shared by all translations, or (T, R) one row per
        translation; each row is normalised.
      translations: (T, 3) translation samples.
      translation_weights: (T,) weights of the translations; uniform when None.

    Returns:
      `(samples, weights)` with `N = T * R` samples, translation-major.

    Raises:
      ValueError: on shape mismatches or negative / zero-sum probabilities.
    """
    r = np.asarray(rotations, dtype=np.float64)
    if r.ndim == 2 and r.shape[1] == 4:
        r = Rotation.from_quat(r[:, [1, 2, 3, 0]]).as_matrix()
    if r.ndim != 3 or r.shape[1:] != (3, 3) or len(r) == 0:
        raise ValueError(f"rotations must have shape (R, 3, 3) or (R, 4), got {r.shape}")
    t = np.asarray(translations, dtype=np.float64)
    if t.ndim != 2 or t.shape[1] != 3 or len(t) == 0:
        raise ValueError(f"translations must have shape (T, 3) with T >= 1, got {t.shape}")
    p = np.asarray(rotation_probs, dtype=np.float64)
    if p.shape == (len(r),):
        p = np.broadcast_to(p, (len(t), len(r)))
    if p.shape != (len(t), len(r)):
        raise ValueError(
            f"rotation_probs must have shape ({len(r)},) or ({len(t)}, {len(r)}), got {p.shape}"
        )
    rows = np.stack([_normalize("rotation_probs", row, len(r)) for row in p])
    w_t = _normalize("translation_weights", translation_weights, len(t))
    weights = (w_t[:, None] * rows).reshape(-1)
    samples = _poses(np.tile(r, (len(t), 1, 1)), np.repeat(t, len(r), axis=0))
    return samples, (weights / weights.sum()).astype(np.float32)


def _poses(rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
    out = np.tile(np.eye(4, dtype=np.float32), (len(rot), 1, 1))
    out[:, :3, :3] = rot
    out[:, :3, 3] = pos
    return out


def _normalize(name: str, weights: ArrayLike | None, n: int) -> np.ndarray:
    if weights is None:
        return np.full(n, 1.0 / n, dtype=np.float32)
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {w.shape}")
    if not np.all(np.isfinite(w)) or w.min() < 0 or not w.sum() > 0:
        raise ValueError(f"{name} must be finite, non-negative and have a positive sum")
    return (w / w.sum()).astype(np.float32)
