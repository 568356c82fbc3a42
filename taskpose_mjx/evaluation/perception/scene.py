"""The observation scene: the object on a table beside a box occluder, seen from eight viewpoints.

One MuJoCo model per object mesh holds a table (top at z = 0), the object, one box occluder and a
camera, each on a mocap body, so that a trial only moves bodies and resizes the box; nothing is
simulated, the model is only rendered (depth and segmentation, MuJoCo's offscreen renderer: set
`MUJOCO_GL=egl` on a GPU host, `MUJOCO_GL=osmesa` for Mesa's software renderer).

Occlusion is measured, not assumed: the occluded fraction of a view is one minus the number of
object pixels seen with the occluder over the number seen without it (`occlusion`).
`place_occluder` stands the box between the object and the first camera and slides it sideways
(bisection on its lateral offset) until the first view's measured occlusion is within `tolerance`
of the trial's level; at level 0 the box stands beside the line of sight, in the scene but hiding
nothing from the first view. Later views see the same box from elsewhere, so their occlusion is
whatever the geometry makes it.
"""

import dataclasses
import math

import mujoco
import numpy as np

from taskpose_mjx.evaluation.perception.sensor import Camera, CameraConfig

# Labels of `ObservationScene.render`'s segmentation.
BACKGROUND, TABLE, OBJECT, OCCLUDER = 0, 1, 2, 3
_TABLE_HALF = 0.6  # the table is 1.2 m square
_GROUP_SCENE, _GROUP_OCCLUDER = 0, 1


@dataclasses.dataclass(frozen=True)
class ViewpointConfig:
    """Where the camera goes: `views` viewpoints on a path around the object.

    View `k` looks at the object from azimuth `a0 + k * azimuth_step` (plus jitter), with `a0`
    uniform; distance and elevation are drawn per view within their ranges.

    Attributes:
      views: viewpoints per trial.
      distance: range of camera distances from the object's centre (m).
      elevation: range of elevations above the table (degrees).
      azimuth_step: azimuth between consecutive views (degrees).
      azimuth_jitter: uniform jitter of each view's azimuth (± degrees).
      aim_noise: the camera aims at the object's centre plus this much Gaussian noise (m), as a
        robot aiming at a detection would.
    """

    views: int = 8
    distance: tuple[float, float] = (0.45, 0.6)
    elevation: tuple[float, float] = (25.0, 50.0)
    azimuth_step: float = 45.0
    azimuth_jitter: float = 8.0
    aim_noise: float = 0.01

    def __post_init__(self):
        if self.views < 1:
            raise ValueError(f"viewpoints.views must be at least 1, got {self.views}")
        lo, hi = self.distance
        if not 0.2 < lo <= hi:
            raise ValueError(
                f"viewpoints.distance must be a range above 0.2 m, got {self.distance}"
            )
        lo, hi = self.elevation
        if not 5.0 <= lo <= hi <= 85.0:
            raise ValueError(f"viewpoints.elevation must lie in [5, 85] deg, got {self.elevation}")


@dataclasses.dataclass(frozen=True)
class OccluderConfig:
    """The box occluder and its placement.

    Attributes:
      gap: clearance between the object's bounding circle and the box (m).
      thickness: the box's depth along the line of sight (m).
      margin: the box is wider than the object's bounding circle by this on each side (m).
      tolerance: the first view's measured occlusion lands within this of the level.
      iterations: bisection steps of the lateral offset at most.
    """

    gap: float = 0.05
    thickness: float = 0.04
    margin: float = 0.02
    tolerance: float = 0.03
    iterations: int = 14

    def __post_init__(self):
        for name in ("gap", "thickness", "tolerance"):
            if not getattr(self, name) > 0:
                raise ValueError(f"occluder.{name} must be positive, got {getattr(self, name)}")
        if self.iterations < 1:
            raise ValueError("occluder.iterations must be at least 1")


@dataclasses.dataclass(frozen=True)
class SceneConfig:
    """The observation scene.

    Attributes:
      camera: the depth camera's intrinsics.
      viewpoints: the path of viewpoints.
      occluder: the box occluder.
      placement: half-size (m) of the square of the table in which the object's origin is placed.
    """

    camera: CameraConfig = CameraConfig()
    viewpoints: ViewpointConfig = ViewpointConfig()
    occluder: OccluderConfig = OccluderConfig()
    placement: float = 0.1


@dataclasses.dataclass(frozen=True)
class Occluder:
    """A box standing on the table.

    Attributes:
      center: (3,) world position of its centre.
      yaw: rotation about world z (rad).
      half_sizes: (3,) half extents along its own axes (m).
    """

    center: tuple[float, float, float]
    yaw: float
    half_sizes: tuple[float, float, float]


class ObservationScene:
    """A MuJoCo model of one object on the table with a box occluder, for rendering views.

    Args:
      vertices: (v, 3) the object's mesh in its object frame (resting on z = 0).
      faces: (f, 3) its triangles.
      camera: the camera's intrinsics (one renderer of that size).

    Raises:
      RuntimeError: when MuJoCo has no offscreen OpenGL (`MUJOCO_GL` unset without a display).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, camera: CameraConfig):
        self.camera_config = camera
        spec = mujoco.MjSpec()
        spec.stat.extent = 1.0
        spec.visual.map.znear = 0.05
        spec.visual.map.zfar = 10.0
        spec.visual.global_.offwidth = camera.width
        spec.visual.global_.offheight = camera.height
        spec.visual.global_.fovy = camera.fovy
        spec.worldbody.add_geom(
            name="table",
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[_TABLE_HALF, _TABLE_HALF, 0.05],
            group=_GROUP_SCENE,
        )
        spec.add_mesh(
            name="object",
            uservert=np.asarray(vertices, np.float32).reshape(-1).tolist(),
            userface=np.asarray(faces, np.int32).reshape(-1).tolist(),
        )
        body = spec.worldbody.add_body(name="object", mocap=True)
        body.add_geom(
            name="object", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="object", group=_GROUP_SCENE
        )
        box = spec.worldbody.add_body(name="occluder", mocap=True, pos=[0, 0, -5])
        box.add_geom(
            name="occluder",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.05, 0.05, 0.05],
            group=_GROUP_OCCLUDER,
        )
        eye = spec.worldbody.add_body(name="camera", mocap=True, pos=[1, 0, 1])
        eye.add_camera(name="camera", fovy=camera.fovy)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._labels = np.full(m.ngeom + 1, BACKGROUND, np.int8)  # index -1 = nothing
        for name, label in (("table", TABLE), ("object", OBJECT), ("occluder", OCCLUDER)):
            self._labels[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)] = label
        self._occluder_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "occluder")
        self._mocap = {
            name: m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)]
            for name in ("object", "occluder", "camera")
        }
        try:
            self._renderer = mujoco.Renderer(m, height=camera.height, width=camera.width)
        except mujoco.FatalError as e:
            raise RuntimeError(
                "the observation scene cannot render: set MUJOCO_GL=egl (a GPU) or "
                "MUJOCO_GL=osmesa (Mesa's software renderer, Debian's libosmesa6) before Python "
                f"imports mujoco ({e})"
            ) from None
        self._options = {}
        for occluders in (False, True):
            option = mujoco.MjvOption()
            option.geomgroup[:] = 0
            option.geomgroup[_GROUP_SCENE] = 1
            option.geomgroup[_GROUP_OCCLUDER] = int(occluders)
            self._options[occluders] = option

    def close(self) -> None:
        """Frees the renderer's GL context."""
        self._renderer.close()

    def __enter__(self) -> "ObservationScene":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def set_object(self, pose: np.ndarray) -> None:
        """Places the object at a (4, 4) world pose."""
        self._set_mocap("object", pose[:3, 3], pose[:3, :3])

    def set_occluder(self, occluder: Occluder | None) -> None:
        """Places the box occluder, or takes it off the table (None)."""
        if occluder is None:
            self._set_mocap("occluder", np.array([0.0, 0.0, -5.0]), np.eye(3))
            return
        c, s = math.cos(occluder.yaw), math.sin(occluder.yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        self.model.geom_size[self._occluder_geom] = occluder.half_sizes
        self.model.geom_rbound[self._occluder_geom] = float(np.linalg.norm(occluder.half_sizes))
        self._set_mocap("occluder", np.asarray(occluder.center, float), rot)

    def render(self, camera: Camera, occluders: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Clean z-depth (H, W) float32 (0 where nothing is seen) and labels (H, W) int8.

        Args:
          camera: the posed camera; its intrinsics must be the scene's.
          occluders: whether the box occluder is drawn.

        Raises:
          ValueError: when the camera's intrinsics differ from the scene's.
        """
        if camera.config != self.camera_config:
            raise ValueError("the camera's intrinsics differ from the scene's renderer")
        # MuJoCo's camera looks along its -z with y up; OpenCV's along +z with y down.
        self._set_mocap("camera", camera.pose[:3, 3], camera.pose[:3, :3] @ np.diag([1, -1, -1]))
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        r = self._renderer
        r.update_scene(self.data, camera="camera", scene_option=self._options[occluders])
        r.enable_depth_rendering()
        depth = r.render()
        r.disable_depth_rendering()
        r.enable_segmentation_rendering()
        seg = r.render()
        r.disable_segmentation_rendering()
        labels = self._labels[seg[..., 0]]
        return np.where(labels != BACKGROUND, depth, 0.0).astype(np.float32), labels

    def object_pixels(self, camera: Camera, occluders: bool) -> np.ndarray:
        """(H, W) bool: the object's pixels in a clean render."""
        return self.render(camera, occluders)[1] == OBJECT

    def _set_mocap(self, name: str, pos: np.ndarray, rot: np.ndarray) -> None:
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rot, float).reshape(-1))
        self.data.mocap_pos[self._mocap[name]] = pos
        self.data.mocap_quat[self._mocap[name]] = quat


def occlusion(scene: ObservationScene, camera: Camera) -> float:
    """The measured occluded fraction of the object in a view: 1 - seen with / seen without the
    occluders (0 when the object is out of view either way)."""
    without = scene.object_pixels(camera, occluders=False).sum()
    if without == 0:
        return 0.0
    return 1.0 - float(scene.object_pixels(camera, occluders=True).sum()) / float(without)


def bounding_circle(vertices: np.ndarray) -> tuple[float, float]:
    """`(radius, height)`: the object frame's horizontal bounding radius about its origin and its
    height."""
    v = np.asarray(vertices, float)
    return float(np.linalg.norm(v[:, :2], axis=1).max()), float(v[:, 2].max())


def viewpoints(
    object_pose: np.ndarray,
    vertices: np.ndarray,
    cfg: SceneConfig,
    rng: np.random.Generator,
) -> list[Camera]:
    """The trial's cameras, in the order the robot visits them.

    Args:
      object_pose: (4, 4) the object's world pose (the robot aims at its centre, with noise).
      vertices: the object's mesh vertices (object frame), for its centre height.
      cfg: the scene config.
      rng: the trial's generator.
    """
    vp = cfg.viewpoints
    _, height = bounding_circle(vertices)
    centre = object_pose[:3, 3] + np.array([0.0, 0.0, height / 2])
    a0 = rng.uniform(-math.pi, math.pi)
    cameras = []
    for k in range(vp.views):
        az = a0 + math.radians(k * vp.azimuth_step + rng.uniform(-1, 1) * vp.azimuth_jitter)
        el = math.radians(rng.uniform(*vp.elevation))
        dist = rng.uniform(*vp.distance)
        eye = centre + dist * np.array(
            [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)]
        )
        target = centre + vp.aim_noise * rng.normal(size=3)
        cameras.append(Camera.look_at(cfg.camera, eye, target))
    return cameras


def place_occluder(
    scene: ObservationScene,
    object_pose: np.ndarray,
    vertices: np.ndarray,
    camera: Camera,
    level: float,
    cfg: OccluderConfig,
    rng: np.random.Generator,
) -> tuple[Occluder, float]:
    """Stands the box so that `camera`'s view is `level` occluded, measured from the renders.

    The box faces the camera, `gap` beyond the object's bounding circle, as tall as the object
    plus what the camera's elevation needs to hide its far side, and wider than it by `margin`.
    Its lateral offset (to a random side) is bisected: the measured occlusion falls as the box
    slides away from the line of sight.

    Args:
      scene: the scene, with the object already placed at `object_pose`.
      object_pose: (4, 4) the object's world pose.
      vertices: the object's mesh vertices (object frame).
      camera: the first view's camera.
      level: the target occluded fraction in [0, 0.9].
      cfg: the occluder config.
      rng: the trial's generator.

    Returns:
      `(occluder, measured occlusion)`; the occluder is left placed in the scene.

    Raises:
      ValueError: when `level` is outside [0, 0.9] or the object is not in the camera's view.
    """
    if not 0.0 <= level <= 0.9:
        raise ValueError(f"occlusion level must lie in [0, 0.9], got {level}")
    radius, height = bounding_circle(vertices)
    centre = object_pose[:3, 3]
    to_camera = camera.pose[:3, 3] - centre
    horizontal = math.hypot(to_camera[0], to_camera[1])
    d = to_camera[:2] / horizontal
    normal = np.array([-d[1], d[0]]) * rng.choice([-1.0, 1.0])
    elevation = math.atan2(to_camera[2] - height, horizontal)
    along = radius + cfg.gap + cfg.thickness / 2
    box_height = min(height + (along + radius) * math.tan(max(elevation, 0.0)) + 0.01, 0.4)
    half = (cfg.thickness / 2, radius + cfg.margin, box_height / 2)
    yaw = math.atan2(d[1], d[0])

    def put(offset: float) -> Occluder:
        xy = centre[:2] + along * d + offset * normal
        occluder = Occluder((float(xy[0]), float(xy[1]), box_height / 2), yaw, half)
        scene.set_occluder(occluder)
        return occluder

    reference = scene.object_pixels(camera, occluders=False).sum()
    if reference == 0:
        raise ValueError("the object is not in the first camera's view")

    def occluded(offset: float) -> float:
        put(offset)
        return 1.0 - scene.object_pixels(camera, occluders=True).sum() / reference

    # Beyond `clear` the box can no longer hide the object (its edge clears the bounding circle
    # as the camera sees it, with a perspective allowance).
    clear = (half[1] + radius) * 1.5 + 0.02
    if level == 0.0:
        offset = clear * rng.uniform(1.0, 1.5)
        while occluded(offset) > 0.0:
            offset *= 1.25
        return put(offset), 0.0
    lo, hi = 0.0, clear
    best = (math.inf, 0.0, 0.0)
    for _ in range(cfg.iterations):
        mid = 0.5 * (lo + hi)
        value = occluded(mid)
        if abs(value - level) < best[0]:
            best = (abs(value - level), mid, value)
        if abs(value - level) <= cfg.tolerance / 2:
            break
        lo, hi = (mid, hi) if value > level else (lo, mid)
    _, offset, value = best
    return put(offset), float(value)
