"""The RGB-D sensor: a pinhole camera, a depth noise model of a real structured-light sensor, and
back-projection of the object's pixels to points.

Camera frame: OpenCV's (x right, y down, z forward along the optical axis); `Camera.pose` maps
camera coordinates to world coordinates. Pixel `(row v, column u)` covers `[u, u + 1) x [v, v + 1)`
in image coordinates, so its centre back-projects through `((u + 0.5 - cx) / f, (v + 0.5 - cy) / f, 1)`.
Depth images hold the z coordinate (metres) of the surface seen by each pixel; 0 marks a pixel
without a measurement.

The noise model is Nguyen, Izadi and Lovell, "Modeling Kinect Sensor Noise for Improved 3D
Reconstruction and Tracking" (3DIMPVT 2012), measured on a Kinect v1 (structured light, the class of
the seed paper's era; RealSense D400 stereo noise also grows with the square of the depth):

- axial noise, Gaussian, `σ_z(z, θ) = 1.2 mm + 1.9 mm (z - 0.4 m)² / m² + 0.1 mm (θ² / (π/2 - θ)²) / √z`,
  with `θ` the angle between the surface normal and the viewing ray (their eq. for 10° < θ < 80°);
- lateral noise, `σ_L(θ) = 0.8 px + 0.035 px θ / (π/2 - θ)`, here as a per-pixel shift of where the
  pixel samples the scene (which also makes silhouettes ragged, as on the real sensor);
- dropouts: no measurement beyond the sensor's range, at grazing angles (`θ` above 80°, where
  their model ends and the projected pattern is lost), with probability `edge_dropout` on depth
  discontinuities (the shadow band of a projector-camera baseline), and at random with `dropout`.
"""

import dataclasses
import math

import numpy as np
from scipy import ndimage


@dataclasses.dataclass(frozen=True)
class CameraConfig:
    """Intrinsics of the depth camera.

    Attributes:
      width: image width in pixels.
      height: image height in pixels.
      fovy: vertical field of view (degrees). 45° at 320 x 240 is a 2x-binned crop of a Kinect or
        RealSense depth image: a focal length of 290 px.
    """

    width: int = 320
    height: int = 240
    fovy: float = 45.0

    def __post_init__(self):
        if self.width < 8 or self.height < 8:
            raise ValueError(
                f"camera images need at least 8 x 8 pixels, got {self.width} x {self.height}"
            )
        if not 1.0 < self.fovy < 170.0:
            raise ValueError(f"camera.fovy must lie in (1, 170) degrees, got {self.fovy}")

    @property
    def focal(self) -> float:
        """Focal length in pixels (square pixels)."""
        return 0.5 * self.height / math.tan(math.radians(self.fovy) / 2)


@dataclasses.dataclass(frozen=True, eq=False)
class Camera:
    """A posed pinhole camera.

    Attributes:
      config: its intrinsics.
      pose: (4, 4) camera-to-world transform, OpenCV axes.
    """

    config: CameraConfig
    pose: np.ndarray

    @staticmethod
    def look_at(config: CameraConfig, eye: np.ndarray, target: np.ndarray) -> "Camera":
        """A camera at `eye` looking at `target`, image up towards world +z.

        Raises:
          ValueError: when the viewing direction is vertical (no image up is defined).
        """
        eye, target = np.asarray(eye, float), np.asarray(target, float)
        forward = target - eye
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, [0.0, 0.0, 1.0])
        if np.linalg.norm(right) < 1e-6:
            raise ValueError("look_at needs a viewing direction that is not vertical")
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        pose = np.eye(4)
        pose[:3, :3] = np.stack([right, down, forward], axis=1)
        pose[:3, 3] = eye
        return Camera(config, pose)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Continuous image coordinates `(u, v)` and depth `z` of world points (n, 3)."""
        pc = (np.asarray(points, float) - self.pose[:3, 3]) @ self.pose[:3, :3]
        c = self.config
        z = pc[:, 2]
        u = c.focal * pc[:, 0] / z + c.width / 2
        v = c.focal * pc[:, 1] / z + c.height / 2
        return u, v, z

    def rays(self) -> np.ndarray:
        """(H, W, 3) camera-frame rays through the pixel centres, with z = 1."""
        c = self.config
        u = (np.arange(c.width) + 0.5 - c.width / 2) / c.focal
        v = (np.arange(c.height) + 0.5 - c.height / 2) / c.focal
        uu, vv = np.meshgrid(u, v)
        return np.stack([uu, vv, np.ones_like(uu)], axis=-1)


@dataclasses.dataclass(frozen=True)
class SensorConfig:
    """The depth noise model (module docstring; Nguyen et al. 2012 for the coefficients).

    Attributes:
      axial_base: constant part of the axial standard deviation (m).
      axial_quadratic: coefficient of `(z - axial_reference)²` (1/m).
      axial_reference: depth of the axial minimum (m).
      axial_angle: coefficient of the angle term, `θ² / (π/2 - θ)² / √z` (m^1.5).
      lateral_base: constant part of the lateral standard deviation (pixels).
      lateral_angle: coefficient of `θ / (π/2 - θ)` (pixels).
      grazing_angle: no measurement where `θ` exceeds this (degrees).
      edge_jump: a depth step larger than this (m) within a pixel's 3 x 3 neighbourhood is an edge.
      edge_dropout: probability that an edge pixel has no measurement.
      dropout: probability that any other pixel has none.
      min_depth: the sensor's near limit (m).
      max_depth: its far limit (m).
    """

    axial_base: float = 0.0012
    axial_quadratic: float = 0.0019
    axial_reference: float = 0.4
    axial_angle: float = 0.0001
    lateral_base: float = 0.8
    lateral_angle: float = 0.035
    grazing_angle: float = 80.0
    edge_jump: float = 0.02
    edge_dropout: float = 0.5
    dropout: float = 0.005
    min_depth: float = 0.2
    max_depth: float = 3.0

    def __post_init__(self):
        for name in ("axial_base", "axial_quadratic", "axial_angle", "lateral_base"):
            if getattr(self, name) < 0:
                raise ValueError(f"sensor.{name} must be non-negative, got {getattr(self, name)}")
        for name in ("edge_dropout", "dropout"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"sensor.{name} must be a probability, got {getattr(self, name)}")
        if not 0.0 < self.min_depth < self.max_depth:
            raise ValueError("sensor depths need 0 < min_depth < max_depth")
        if not 0.0 < self.grazing_angle <= 90.0:
            raise ValueError(f"sensor.grazing_angle must lie in (0, 90], got {self.grazing_angle}")


def axial_sigma(z: np.ndarray, theta: np.ndarray, cfg: SensorConfig) -> np.ndarray:
    """Axial standard deviation (m) at depth `z` (m) and incidence angle `theta` (rad)."""
    z = np.maximum(np.asarray(z, float), 1e-3)
    theta = np.clip(np.asarray(theta, float), 0.0, math.radians(89.0))
    angle = theta**2 / (math.pi / 2 - theta) ** 2
    return (
        cfg.axial_base
        + cfg.axial_quadratic * (z - cfg.axial_reference) ** 2
        + cfg.axial_angle * angle / np.sqrt(z)
    )


def incidence_angles(depth: np.ndarray, camera: Camera) -> np.ndarray:
    """(H, W) angle (rad) between each pixel's surface normal and its viewing ray.

    Normals come from central differences of the back-projected depth image; pixels without a
    measurement or on a discontinuity get π/2 (no usable surface).
    """
    points = camera.rays() * depth[..., None]
    du = np.gradient(points, axis=1)
    dv = np.gradient(points, axis=0)
    normal = np.cross(du, dv)
    norm = np.linalg.norm(normal, axis=-1)
    ray = camera.rays()
    ray /= np.linalg.norm(ray, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.abs((normal * ray).sum(-1)) / norm
    theta = np.arccos(np.clip(np.nan_to_num(cos, nan=0.0), 0.0, 1.0))
    return np.where((depth > 0) & (norm > 0), theta, math.pi / 2)


def add_noise(
    depth: np.ndarray,
    labels: np.ndarray,
    camera: Camera,
    cfg: SensorConfig,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """A noisy measurement of a clean rendered depth image, with its labels registered to it.

    Args:
      depth: (H, W) clean z-depth (m) as rendered; pixels that see nothing hold the far plane or 0.
      labels: (H, W) integer segmentation of the same view (e.g. geom ids).
      camera: the camera that rendered it.
      cfg: the noise model.
      rng: the random generator (seeded per trial and view).

    Returns:
      `(noisy depth, labels)`: the depth with 0 where the sensor gives no measurement, and the
      labels shifted with the same lateral noise (an RGB-D pair registered to each other).
    """
    clean = np.where((depth >= cfg.min_depth) & (depth <= cfg.max_depth), depth, 0.0)
    theta = incidence_angles(clean, camera)
    h, w = clean.shape
    sigma_l = cfg.lateral_base + cfg.lateral_angle * np.minimum(theta, 1.5) / (
        math.pi / 2 - np.minimum(theta, 1.5)
    )
    rows = np.clip(np.rint(np.arange(h)[:, None] + sigma_l * rng.normal(size=(h, w))), 0, h - 1)
    cols = np.clip(np.rint(np.arange(w)[None, :] + sigma_l * rng.normal(size=(h, w))), 0, w - 1)
    rows, cols = rows.astype(int), cols.astype(int)
    shifted = clean[rows, cols]
    out_labels = labels[rows, cols]
    theta = theta[rows, cols]
    noisy = shifted + axial_sigma(shifted, theta, cfg) * rng.normal(size=(h, w))

    valid = shifted > 0
    valid &= theta <= math.radians(cfg.grazing_angle)
    big = np.where(clean > 0, clean, cfg.max_depth * 2)
    jump = ndimage.maximum_filter(big, size=3) - ndimage.minimum_filter(big, size=3)
    edge = (jump > cfg.edge_jump)[rows, cols]
    valid &= ~(edge & (rng.random((h, w)) < cfg.edge_dropout))
    valid &= rng.random((h, w)) >= cfg.dropout
    return np.where(valid, noisy, 0.0).astype(np.float32), out_labels


@dataclasses.dataclass(frozen=True, eq=False)
class Observation:
    """What the sensor gives the tracker from one viewpoint: nothing of the truth.

    Attributes:
      depth: (H, W) float32 measured z-depth (m), 0 where there is no measurement.
      mask: (H, W) bool, the object's segment (registered to the depth).
      camera: the posed camera (the robot knows where its camera is).
    """

    depth: np.ndarray
    mask: np.ndarray
    camera: Camera

    def points(self) -> np.ndarray:
        """World points (n, 3) of the object's segment that have a measurement."""
        return back_project(self.depth, self.mask, self.camera)


def back_project(depth: np.ndarray, mask: np.ndarray, camera: Camera) -> np.ndarray:
    """World points (n, 3) of the pixels of `mask` that have a measurement.

    Args:
      depth: (H, W) z-depth (m), 0 where there is no measurement.
      mask: (H, W) bool, the pixels to back-project (e.g. the object's segment).
      camera: the camera of the image.

    Returns:
      The points, row-major pixel order.
    """
    keep = mask & (depth > 0)
    pc = camera.rays()[keep] * depth[keep][:, None]
    return pc @ camera.pose[:3, :3].T + camera.pose[:3, 3]
