"""The observation likelihood of object pose hypotheses given one depth view.

A hypothesis is a world pose `(R, t)` of the object. Two terms, both from the object model:

- **Surface term.** Each observed object point `p_k` (a back-projected pixel of the object's
  segment) is mapped into the object frame, `q_k = Rᵀ (p_k - t)`, and its signed distance `d_k`
  looked up in the model's SDF. Robust Gaussian, a Gaussian of `σ_k² = σ_z(z_k)² + σ_model²` (the
  sensor's axial noise at the point's depth plus the model's own error: voxels, a mesh that
  differs from the object) mixed with an outlier rate `ε` (flying pixels, segmentation leaks), in
  its max form (truncated least squares, no transcendental per hypothesis and point):
  `ρ_k = max(-d_k² / 2σ_k², log(ε / (1 - ε)))`.
- **Free-space term.** Each model surface point `m_l` is placed at `R m_l + t` and projected into the
  view. Where the sensor measured a surface *behind* it (`z_obs > z_pred + δ`), the ray passed
  through space the model claims to fill; the point costs `log ε_fs` (the likelihood of seeing
  through a solid), ramped in linearly over `s`:
  `ρ_l = log(ε_fs) · clip((z_obs - z_pred - δ) / s, 0, 1)`. A model point behind what was seen (an
  occluder, the object's own front, `z_obs < z_pred`), off the image, or on a pixel without a
  measurement costs nothing: occlusion is never evidence. `z_obs` is the nearest measurement
  within `free_space_window` pixels (`free_space_depth`), so that a silhouette one or two pixels
  off (lateral noise, pixel quantisation) is not read as seeing through the object.

Pixels are not independent measurements (neighbours share surface, noise is correlated), so each
term is a mean over its points scaled by an effective count: `L = n_surface · f · mean_k ρ_k +
n_free · mean_l ρ_l`, with `f = min(1, pixels / reference_pixels)` so that a view that sees little
of the object says little.

Everything is jitted JAX over a (T translations) x (R rotations) table of hypotheses, the same code
on CPU and GPU; translations are processed in chunks (`lax.map`) to bound memory.
"""

import dataclasses
import math

import jax
import jax.numpy as jp
import numpy as np
from scipy import ndimage

from taskpose_mjx.evaluation.perception.sdf import SignedDistanceField, lookup


@dataclasses.dataclass(frozen=True)
class LikelihoodConfig:
    """Parameters of the two terms (module docstring).

    Attributes:
      outlier: `ε`, the outlier rate of observed points.
      model_sigma: `σ_model` (m).
      free_space_margin: `δ` (m): how far behind a model point a measurement must lie to count.
      free_space_scale: `s` (m), the width of the ramp.
      free_space_floor: `ε_fs`, the likelihood of a measurement seen through the model.
      free_space_window: side (pixels) of the window of `free_space_depth`.
      surface_weight: `n_surface`, the effective count of the surface term.
      free_space_weight: `n_free`, that of the free-space term.
      reference_pixels: object pixels of a view that counts fully.
      chunk: translations per `lax.map` step (1 is fastest on a CPU, whose caches like small
        steps; a GPU wants them all at once).
    """

    outlier: float = 0.1
    model_sigma: float = 0.002
    free_space_margin: float = 0.01
    free_space_scale: float = 0.004
    free_space_floor: float = 0.05
    free_space_window: int = 5
    surface_weight: float = 20.0
    free_space_weight: float = 20.0
    reference_pixels: int = 600
    chunk: int = 1

    def __post_init__(self):
        for name in ("outlier", "free_space_floor"):
            if not 0.0 < getattr(self, name) < 1.0:
                raise ValueError(f"likelihood.{name} must lie in (0, 1), got {getattr(self, name)}")
        for name in (
            "model_sigma",
            "free_space_scale",
            "reference_pixels",
            "chunk",
            "free_space_window",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(f"likelihood.{name} must be positive, got {getattr(self, name)}")
        for name in ("free_space_margin", "surface_weight", "free_space_weight"):
            if getattr(self, name) < 0:
                raise ValueError(f"likelihood.{name} must be >= 0, got {getattr(self, name)}")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ObjectModel:
    """What the tracker knows of the object.

    Attributes:
      sdf: the model's signed distance field (object frame).
      surface: (M, 3) points sampled uniformly on the model's surface (object frame).
    """

    sdf: SignedDistanceField
    surface: jax.Array


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ViewData:
    """One view as the likelihood reads it, padded to fixed sizes.

    Attributes:
      points: (P, 3) world points of the object's segment (padding anywhere).
      point_weights: (P,) 1 for a point, 0 for padding.
      point_sigma: (P,) the sensor's axial standard deviation at each point (m).
      depth: (H, W) `free_space_depth` of the measured depth: the nearest measurement within a
        window (m), 0 where the window has none.
      camera_rotation: (3, 3) camera-to-world rotation (OpenCV axes).
      camera_position: (3,) camera centre in the world.
      focal: focal length (pixels).
      informative: `min(1, pixels / reference_pixels)`.
    """

    points: jax.Array
    point_weights: jax.Array
    point_sigma: jax.Array
    depth: jax.Array
    camera_rotation: jax.Array
    camera_position: jax.Array
    focal: jax.Array
    informative: jax.Array


def free_space_depth(depth: np.ndarray, window: int) -> np.ndarray:
    """The nearest measurement (H, W) within a `window` x `window` neighbourhood of each pixel, 0
    where there is none: the depth the free-space term compares with."""
    far = np.where(depth > 0, depth, np.inf)
    near = ndimage.minimum_filter(far, size=window, mode="nearest")
    return np.where(np.isfinite(near), near, 0.0).astype(np.float32)


def surface_term(
    model: ObjectModel, view: ViewData, cfg: LikelihoodConfig, t: jax.Array, rotations: jax.Array
) -> jax.Array:
    """Mean robust point log-likelihood (R,) of one translation `t` (3,) over rotations (R, 3, 3)."""
    u = view.points - t  # (P, 3)
    q = jp.einsum("rji,pj->rpi", rotations, u)  # Rᵀ u
    d = lookup(model.sdf, q)
    half_precision = 0.5 / (view.point_sigma**2 + cfg.model_sigma**2)
    rho = jp.maximum(-d * d * half_precision, math.log(cfg.outlier / (1 - cfg.outlier)))
    w = view.point_weights
    return (rho * w).sum(-1) / jp.maximum(w.sum(), 1.0)


def free_space_term(
    view: ViewData, cfg: LikelihoodConfig, t: jax.Array, model_in_camera: jax.Array
) -> jax.Array:
    """Mean free-space log-likelihood (R,) of one translation `t` (3,).

    Args:
      view: the view.
      cfg: the likelihood's parameters.
      t: (3,) the translation.
      model_in_camera: (R, M, 3) `R_wcᵀ R m_l` for every rotation: the model points rotated into
        the camera frame, before the translation.
    """
    h, w = view.depth.shape
    x = model_in_camera + view.camera_rotation.T @ (t - view.camera_position)
    z = x[..., 2]
    safe = jp.maximum(z, 1e-3)
    col = jp.floor(view.focal * x[..., 0] / safe + w / 2).astype(jp.int32)
    row = jp.floor(view.focal * x[..., 1] / safe + h / 2).astype(jp.int32)
    inside = (z > 1e-3) & (col >= 0) & (col < w) & (row >= 0) & (row < h)
    flat = jp.clip(row, 0, h - 1) * w + jp.clip(col, 0, w - 1)
    z_obs = view.depth.reshape(-1)[flat]
    seen = inside & (z_obs > 0)
    through = jp.clip((z_obs - z - cfg.free_space_margin) / cfg.free_space_scale, 0.0, 1.0)
    rho = math.log(cfg.free_space_floor) * through
    return jp.where(seen, rho, 0.0).mean(-1)


def log_likelihood(
    model: ObjectModel,
    view: ViewData,
    cfg: LikelihoodConfig,
    translations: jax.Array,
    rotations: jax.Array,
) -> jax.Array:
    """The log-likelihood table (T, R) of every translation crossed with every rotation.

    Pure and jit-compatible (`cfg` static).

    Args:
      model: the object model.
      view: one view.
      cfg: the likelihood's parameters.
      translations: (T, 3) world translations of the object frame.
      rotations: (R, 3, 3) world rotations of the object frame.

    Returns:
      (T, R) log-likelihoods, up to a constant shared by all hypotheses.
    """
    model_in_camera = jp.einsum(
        "ji,rjk,mk->rmi", view.camera_rotation, rotations, model.surface
    )  # R_wcᵀ R m

    def one(t):
        surface = surface_term(model, view, cfg, t, rotations)
        free = free_space_term(view, cfg, t, model_in_camera)
        return cfg.surface_weight * view.informative * surface + cfg.free_space_weight * free

    return jax.lax.map(one, translations, batch_size=cfg.chunk)
