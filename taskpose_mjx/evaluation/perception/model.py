"""The tracker's object model: what the robot knows of the object, a scan of it with errors.

A real tracker never holds the very mesh that the camera sees: its model is a scan or a CAD model,
off by a calibration error in scale, by the scanner's smooth surface distortion and by its noise,
and its frame is the model's own (the bottom centre of the model's bounds), not the object's. A
tracker given the rendered mesh itself is handed the answer: its estimate is exact up to the sensor
noise, and every policy that executes succeeds alike. `scan_model` makes the model from the world's
mesh with these errors, drawn from a seed:

- scale: the horizontal axes scaled by `1 + U(-scale, scale)` and the vertical one by another
  draw, about the object frame's origin (a scan's metric calibration, about 1 % for a
  structured-light scanner);
- distortion: every vertex moved along its normal by a smooth profile of its height, a sum of
  `waves` waves of wavelengths about `wavelength` and total amplitude `distortion` (m): the scan's
  surface bulges and shrinks ring by ring, as a turntable scan's registration drift makes it;
- noise: every vertex moved along its normal by Gaussian noise of `noise` (m);
- frame: the model's origin re-set to the bottom centre of its own bounds, the object frame's
  convention, so the frame the tracker estimates differs from the true one by what the errors
  above move the bounds.

The distortion and the scale are turntable-shaped (functions of height, the same in every
horizontal direction), so an object's symmetries survive in its model: a scan of a bowl is still
round, and which yaw the tracker believes comes from the views, not from the scan's artefacts.
A 2 mm distortion that varied around the object instead would make the tracker pick a yaw of the
bowl with certainty (tried: 96 % of its mass in one quarter turn after eight views).

The faces are kept; the vertices are rounded to 0.1 µm, so the model (and its SDF cache key,
`sdf.cache_key`) is the same on every machine that runs the same numpy.
"""

import dataclasses
import zlib

import numpy as np


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """The tracker's object model.

    Attributes:
      source: `scan` (the world's mesh with the errors below) or `world` (the rendered mesh
        itself: a tracker handed the answer, for tests of the tracker alone).
      scale: half-width of the relative scale errors (horizontal, vertical).
      distortion: amplitude (m) of the smooth surface distortion, a profile of height.
      wavelength: its typical wavelength (m).
      waves: waves in the profile.
      noise: standard deviation (m) of the per-vertex surface noise.
      seed: the errors' seed (with the object's name).
    """

    source: str = "scan"
    scale: float = 0.01
    distortion: float = 0.002
    wavelength: float = 0.06
    waves: int = 6
    noise: float = 0.0005
    seed: int = 0

    def __post_init__(self):
        if self.source not in ("scan", "world"):
            raise ValueError(f"model.source must be scan or world, got {self.source!r}")
        if not 0.0 <= self.scale < 0.5:
            raise ValueError(f"model.scale must lie in [0, 0.5), got {self.scale}")
        if min(self.distortion, self.noise) < 0.0 or self.wavelength <= 0.0 or self.waves < 1:
            raise ValueError(
                "model.distortion and model.noise must be >= 0, model.wavelength > 0 and "
                "model.waves >= 1"
            )


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (numpy only, so the same on every machine)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    face_normals = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    normals = np.zeros_like(v)
    for k in range(3):
        np.add.at(normals, f[:, k], face_normals)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return normals / np.where(length > 0, length, 1.0)


def scan_model(
    vertices: np.ndarray, faces: np.ndarray, cfg: ModelConfig, name: str
) -> tuple[np.ndarray, np.ndarray]:
    """The tracker's model of a mesh (module docstring).

    Args:
      vertices: (V, 3) the world's mesh, object frame (resting on z = 0).
      faces: (F, 3) its triangles.
      cfg: the model's errors.
      name: the object's name; with `cfg.seed`, it seeds the errors.

    Returns:
      `(vertices, faces)` of the model, in the model's own frame.
    """
    v = np.asarray(vertices, np.float64)
    faces = np.asarray(faces, np.int64)
    if cfg.source == "world":
        return v, faces
    rng = np.random.default_rng((cfg.seed, zlib.crc32(name.encode())))
    normals = vertex_normals(v, faces)
    wavelengths = cfg.wavelength * rng.uniform(0.7, 1.3, cfg.waves)
    phases = rng.uniform(0.0, 2.0 * np.pi, cfg.waves)
    field = np.sin(2.0 * np.pi * v[:, 2:3] / wavelengths + phases).sum(1)
    field *= cfg.distortion / np.sqrt(cfg.waves / 2.0)  # a wave's variance is 1/2
    offset = field + rng.normal(0.0, cfg.noise, len(v))
    horizontal, vertical = 1.0 + rng.uniform(-cfg.scale, cfg.scale, 2)
    scale = np.array([horizontal, horizontal, vertical])
    out = (v + offset[:, None] * normals) * scale
    low, high = out.min(0), out.max(0)
    out -= np.array([(low[0] + high[0]) / 2, (low[1] + high[1]) / 2, low[2]])
    return np.round(out, 7), faces
