"""Objects to grasp: their configs, and `load_object`, which builds one in the object frame.

Every object is returned as an `ObjectModel` in the object frame of `docs/architecture.md`: origin at
the bottom centre of the axis-aligned bounds in the stable resting pose, z up, resting on z = 0. Its
collision geometry is a short tuple of convex vertex sets (one MuJoCo mesh geom each).

- `procedural.py`: the stand-ins of the five YCB objects, generated from the dimensions of the YCB
  google_16k meshes (see `assets/objects/README.md`), with analytic hulls.
- `meshes.py`: real meshes read from a path, and the hull vertex cap.
- `coacd.py`: CoACD decompositions of real meshes, cached on disk by mesh bytes and parameters.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.resources
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from scipy.spatial.transform import Rotation

from taskpose_mjx.sim.objects import coacd, meshes, procedural

_CONF_DIR = importlib.resources.files("taskpose_mjx.conf") / "object"
PROCEDURAL_OBJECTS = ("cracker_box", "mustard_bottle", "bleach_cleanser", "bowl", "mug")
# The YCB set's folder name of each object, as its google_16k meshes are distributed
# (`<folder>/google_16k/textured.obj`); real meshes are loaded from a path, never fetched.
YCB_IDS = {
    "cracker_box": "003_cracker_box",
    "mustard_bottle": "006_mustard_bottle",
    "bleach_cleanser": "021_bleach_cleanser",
    "bowl": "024_bowl",
    "mug": "025_mug",
}


@dataclass(frozen=True)
class GraspPose:
    """Tool pose in the object frame, `T_og` (tool frame as in `docs/architecture.md`).

    Attributes:
        pos: TCP position in metres, object frame.
        euler: Tool orientation, radians, scipy extrinsic 'xyz'.
    """

    pos: tuple[float, float, float]
    euler: tuple[float, float, float]

    def __post_init__(self):
        object.__setattr__(self, "pos", _vec3(self.pos, "grasp.pos"))
        object.__setattr__(self, "euler", _vec3(self.euler, "grasp.euler"))

    def matrix(self) -> np.ndarray:
        """Returns the (4, 4) homogeneous transform object -> tool."""
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("xyz", self.euler).as_matrix()
        T[:3, 3] = self.pos
        return T


@dataclass(frozen=True)
class CoacdConfig:
    """Parameters of the CoACD decomposition of a real mesh (names follow `coacd.run_coacd`).

    Attributes:
        threshold: Concavity threshold; larger gives fewer, coarser hulls.
        max_hulls: Upper bound on the number of hulls (`max_convex_hull`); CoACD merges to meet it.
        max_hull_vertices: Vertices per hull, kept by `reduce_hull` from CoACD's full hulls.
        seed: Random seed of the tree search, for reproducible hulls.
        resolution: Sampling resolution of the concavity metric.
        preprocess_resolution: Voxel resolution of the manifold pre-processing.
        mcts_iterations: Tree-search iterations per cut.
    """

    threshold: float = 0.05
    max_hulls: int = 8
    max_hull_vertices: int = 48
    seed: int = 0
    resolution: int = 2000
    preprocess_resolution: int = 50
    mcts_iterations: int = 150

    def __post_init__(self):
        object.__setattr__(self, "threshold", _number(self.threshold, "coacd.threshold"))
        for f in (
            "max_hulls",
            "max_hull_vertices",
            "seed",
            "resolution",
            "preprocess_resolution",
            "mcts_iterations",
        ):
            object.__setattr__(self, f, _integer(getattr(self, f), f"coacd.{f}"))
        if not self.threshold > 0:
            raise ValueError(f"coacd.threshold must be positive, got {self.threshold}")
        if self.max_hulls < 1:
            raise ValueError(f"coacd.max_hulls must be >= 1, got {self.max_hulls}")
        if self.max_hull_vertices < 4:
            raise ValueError(
                f"coacd.max_hull_vertices must be >= 4 (a tetrahedron), got {self.max_hull_vertices}"
            )


YAW_SYMMETRIES = ("none", "half_turn", "any")


@dataclass(frozen=True)
class SymmetryConfig:
    """Rotations about the object's vertical axis that leave its shape and its grasp the same.

    A robot planning from an estimate may replace the estimated yaw by any twin of it under these
    rotations (its base planner picks the twin nearest its approach direction). No simulated
    outcome depends on it, yet it is part of the object's config and so of a store's hash.

    Attributes:
        yaw: `none`, `half_turn` (boxes and bottles: a turn by pi) or `any` (the bowl).
        axis_xy: where the symmetry axis meets the table, in the object frame (m).
        until_seen: a feature that breaks the symmetry once the camera has seen it (the mug's
            `handle`): from then on the estimated yaw stands; None when nothing breaks it.
    """

    yaw: str = "none"
    axis_xy: tuple[float, float] = (0.0, 0.0)
    until_seen: str | None = None

    def __post_init__(self):
        if self.yaw not in YAW_SYMMETRIES:
            raise ValueError(
                f"symmetry.yaw must be one of {', '.join(YAW_SYMMETRIES)}, got {self.yaw!r}"
            )
        axis = tuple(_number(v, "symmetry.axis_xy") for v in self.axis_xy)
        if len(axis) != 2:
            raise ValueError(f"symmetry.axis_xy must be two numbers, got {self.axis_xy!r}")
        object.__setattr__(self, "axis_xy", axis)
        if self.until_seen is not None and self.yaw == "none":
            raise ValueError("symmetry.until_seen needs a symmetry (yaw half_turn or any) to break")


@dataclass(frozen=True)
class ObjectConfig:
    """What to grasp: geometry source, physical properties and the default grasp.

    Attributes:
        name: One of `PROCEDURAL_OBJECTS`, or any label when `mesh` is given.
        mass: Mass in kg.
        friction: Sliding friction coefficient of the object's geoms.
        grasp: Default top-down grasp `T_og`.
        mesh: Path to a real mesh (any format trimesh reads); None selects the stand-in of `name`.
        scale: Uniform scale applied after `euler`.
        euler: Rotation (extrinsic 'xyz', radians) applied first, to stand a real mesh upright.
        coacd: Decomposition parameters (real meshes) and the per-hull vertex cap (all objects).
        symmetry: The yaw twins a base planner may choose among (`SymmetryConfig`).
        timestep: The object's own physics step (s) for the grasp, where the default 4 ms is too
            coarse for it (the mug: 1 ms, docs/physics.md's timestep study); None: the default.
            The grasp config takes it as `sim.timestep` unless that is named
            (`grasp.GraspConfig`), so a store's hash covers it there, once, and leaves it out
            here (`outcome: False`): the same physics gives the same hash however it was chosen.
    """

    name: str
    mass: float
    friction: float
    grasp: GraspPose
    mesh: str | None = None
    scale: float = 1.0
    euler: tuple[float, float, float] = (0.0, 0.0, 0.0)
    coacd: CoacdConfig = field(default_factory=CoacdConfig)
    symmetry: SymmetryConfig = field(default_factory=SymmetryConfig)
    timestep: float | None = field(default=None, metadata={"outcome": False})

    def __post_init__(self):
        for f in ("mass", "friction", "scale"):
            object.__setattr__(self, f, _number(getattr(self, f), f))
        if self.timestep is not None:
            object.__setattr__(self, "timestep", _number(self.timestep, "timestep"))
            if not self.timestep > 0:
                raise ValueError(f"object timestep must be positive, got {self.timestep}")
        if not isinstance(self.grasp, GraspPose):
            raise ValueError(f"object grasp must be a GraspPose, got {self.grasp!r}")
        if not isinstance(self.coacd, CoacdConfig):
            raise ValueError(f"object coacd must be a CoacdConfig, got {self.coacd!r}")
        if not isinstance(self.symmetry, SymmetryConfig):
            raise ValueError(f"object symmetry must be a SymmetryConfig, got {self.symmetry!r}")
        if self.mesh is None and self.name not in PROCEDURAL_OBJECTS:
            raise ValueError(
                f"unknown object {self.name!r}: known procedural objects are "
                f"{', '.join(PROCEDURAL_OBJECTS)}; pass mesh=PATH for any other object"
            )
        if not self.mass > 0:
            raise ValueError(f"object mass must be positive, got {self.mass}")
        if not self.friction > 0:
            raise ValueError(f"object friction must be positive, got {self.friction}")
        if not self.scale > 0:
            raise ValueError(f"object scale must be positive, got {self.scale}")
        object.__setattr__(self, "euler", _vec3(self.euler, "euler"))
        if self.mesh is not None:
            object.__setattr__(self, "mesh", str(self.mesh))


@dataclass(frozen=True, eq=False)
class ObjectModel:
    """An object ready for scene assembly, in the object frame.

    Attributes:
        name: Object name.
        mass: Mass in kg.
        friction: Sliding friction coefficient.
        hulls: Convex collision pieces, each (k_i, 3) float64 vertices with k_i <= max_hull_vertices.
        visual_vertices: (v, 3) vertices of the visual mesh.
        visual_faces: (f, 3) triangle indices of the visual mesh.
        extents: (3,) axis-aligned size.
        mesh_hash: sha256 of the mesh file bytes, or of the generator parameters (procedural).
        T_og: (4, 4) default grasp pose, object -> tool.
    """

    name: str
    mass: float
    friction: float
    hulls: tuple[np.ndarray, ...]
    visual_vertices: np.ndarray
    visual_faces: np.ndarray
    extents: np.ndarray
    mesh_hash: str
    T_og: np.ndarray


def default_config(name: str) -> ObjectConfig:
    """Returns the packaged config of a procedural object (`conf/object/<name>.yaml`).

    Args:
        name: One of `PROCEDURAL_OBJECTS`.

    Returns:
        The object's config.

    Raises:
        ValueError: If `name` is not a packaged object.
    """
    if name not in PROCEDURAL_OBJECTS:
        raise ValueError(
            f"unknown object {name!r}: known objects are {', '.join(PROCEDURAL_OBJECTS)}"
        )
    text = (_CONF_DIR / f"{name}.yaml").read_text()
    return config_from_dict(yaml.safe_load(text))


def config_from_dict(d: Mapping) -> ObjectConfig:
    """Builds an `ObjectConfig` from a plain mapping (e.g. a resolved Hydra config).

    Args:
        d: Mapping with the fields of `ObjectConfig`; `grasp`, `coacd` and `symmetry` are nested
            mappings.

    Returns:
        The frozen config; sequences become tuples.

    Raises:
        ValueError: On unknown or missing keys, or invalid values.
    """
    d = dict(d)
    _check_keys(d, ObjectConfig, "object")
    grasp = d.get("grasp")
    if not isinstance(grasp, Mapping):
        raise ValueError(f"object.grasp must be a mapping with pos and euler, got {grasp!r}")
    _check_keys(grasp, GraspPose, "object.grasp")
    d["grasp"] = GraspPose(**grasp)
    if d.get("coacd") is not None:
        if not isinstance(d["coacd"], Mapping):
            raise ValueError(f"object.coacd must be a mapping, got {d['coacd']!r}")
        _check_keys(d["coacd"], CoacdConfig, "object.coacd")
        d["coacd"] = CoacdConfig(**d["coacd"])
    else:
        d.pop("coacd", None)
    if d.get("symmetry") is not None:
        if not isinstance(d["symmetry"], Mapping):
            raise ValueError(f"object.symmetry must be a mapping, got {d['symmetry']!r}")
        _check_keys(d["symmetry"], SymmetryConfig, "object.symmetry")
        d["symmetry"] = SymmetryConfig(**d["symmetry"])
    else:
        d.pop("symmetry", None)
    return ObjectConfig(**d)


def load_mesh(cfg: ObjectConfig) -> tuple[np.ndarray, np.ndarray, str]:
    """Returns the object's visual mesh in the object frame, without building collision hulls.

    The source (real mesh or procedural stand-in) is rotated by `cfg.euler`, scaled by `cfg.scale`
    and shifted so that its bounds are centred in x and y and its lowest point is at z = 0.

    Args:
        cfg: Object config.

    Returns:
        `(vertices (v, 3), faces (f, 3), mesh_hash)`.

    Raises:
        ValueError: If the mesh file is missing or unreadable as a triangle mesh.
    """
    vertices, faces, _, mesh_hash = _geometry(cfg)
    return vertices, faces, mesh_hash


def load_object(cfg: ObjectConfig, cache_dir: str | Path | None = None) -> ObjectModel:
    """Builds the object model: geometry in the object frame, collision hulls, grasp pose.

    Args:
        cfg: Object config.
        cache_dir: Where CoACD results of real meshes are cached; defaults to `$TASKPOSE_CACHE`,
            else `~/.cache/taskpose_mjx/coacd`. Unused for procedural objects.

    Returns:
        The object model.

    Raises:
        ValueError: If the mesh file is missing or unreadable as a triangle mesh.
    """
    vertices, faces, hulls, mesh_hash = _geometry(cfg)
    if hulls is None:
        hulls = coacd.cached_hulls(vertices, faces, mesh_hash, cfg, cache_dir)
    hulls = tuple(_readonly(meshes.reduce_hull(h, cfg.coacd.max_hull_vertices)) for h in hulls)
    return ObjectModel(
        name=cfg.name,
        mass=float(cfg.mass),
        friction=float(cfg.friction),
        hulls=hulls,
        visual_vertices=_readonly(vertices),
        visual_faces=_readonly(faces),
        extents=_readonly(vertices.max(0) - vertices.min(0)),
        mesh_hash=mesh_hash,
        T_og=_readonly(cfg.grasp.matrix()),
    )


def _geometry(cfg: ObjectConfig) -> tuple[np.ndarray, np.ndarray, list[np.ndarray] | None, str]:
    """Visual mesh and (procedural only) hulls in the object frame, and the mesh hash."""
    R = Rotation.from_euler("xyz", cfg.euler).as_matrix() * cfg.scale
    if cfg.mesh is None:
        hulls, visual, mesh_hash = procedural.generate(cfg.name)
        vertices, faces = np.asarray(visual.vertices), np.asarray(visual.faces)
    else:
        path = Path(cfg.mesh).expanduser()
        if not path.is_file():
            raise ValueError(f"object mesh file not found: {path}")
        mesh_hash = hashlib.sha256(path.read_bytes()).hexdigest()
        vertices, faces = meshes.read_mesh(path)
        hulls = None
    vertices = vertices @ R.T
    lo, hi = vertices.min(0), vertices.max(0)
    offset = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    if hulls is not None:
        hulls = [h @ R.T - offset for h in hulls]
    return vertices - offset, np.asarray(faces, dtype=np.int64), hulls, mesh_hash


# --- helpers ---------------------------------------------------------------------------------


def _vec3(v, what: str) -> tuple[float, float, float]:
    try:
        out = tuple(float(x) for x in v)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a sequence of 3 numbers, got {v!r}") from None
    if len(out) != 3 or not np.all(np.isfinite(out)):
        raise ValueError(f"{what} must be 3 finite numbers, got {v!r}")
    return out


def _number(v, what: str) -> float:
    try:
        out = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a number, got {v!r}") from None
    if not np.isfinite(out):
        raise ValueError(f"{what} must be finite, got {v!r}")
    return out


def _integer(v, what: str) -> int:
    if isinstance(v, bool) or int(_number(v, what)) != _number(v, what):
        raise ValueError(f"{what} must be an integer, got {v!r}")
    return int(v)


def _check_keys(d: Mapping, cls: type, what: str) -> None:
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(d) - names)
    if unknown:
        raise ValueError(f"unknown key(s) in {what} config: {', '.join(map(str, unknown))}")
    required = {
        f.name
        for f in dataclasses.fields(cls)
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    }
    missing = sorted(required - set(d))
    if missing:
        raise ValueError(f"missing key(s) in {what} config: {', '.join(missing)}")


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64 if a.dtype.kind == "f" else a.dtype)
    a.flags.writeable = False
    return a
