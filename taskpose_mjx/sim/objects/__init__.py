"""Objects to grasp: procedural YCB stand-ins, real meshes from a path, CoACD collision hulls.

Every object is returned as an `ObjectModel` in the object frame of `docs/architecture.md`: origin at
the bottom centre of the axis-aligned bounds in the stable resting pose, z up, resting on z = 0. Its
collision geometry is a short tuple of convex vertex sets (one MuJoCo mesh geom each).

Procedural stand-ins are generated here from the dimensions of the YCB google_16k meshes (measured
once, see `assets/objects/README.md`); their hulls are built analytically, so no decomposition runs.
Real meshes are decomposed with CoACD and the result is cached on disk, keyed by the mesh bytes and
every parameter that changes the hulls.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.resources
import json
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh
import yaml
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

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

# Bump when a generator or the hull pipeline changes, so stale caches and hashes are not reused.
_GENERATOR_VERSION = 1
_CACHE_VERSION = 2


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
    """

    name: str
    mass: float
    friction: float
    grasp: GraspPose
    mesh: str | None = None
    scale: float = 1.0
    euler: tuple[float, float, float] = (0.0, 0.0, 0.0)
    coacd: CoacdConfig = field(default_factory=CoacdConfig)

    def __post_init__(self):
        for f in ("mass", "friction", "scale"):
            object.__setattr__(self, f, _number(getattr(self, f), f))
        if not isinstance(self.grasp, GraspPose):
            raise ValueError(f"object grasp must be a GraspPose, got {self.grasp!r}")
        if not isinstance(self.coacd, CoacdConfig):
            raise ValueError(f"object coacd must be a CoacdConfig, got {self.coacd!r}")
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
        d: Mapping with the fields of `ObjectConfig`; `grasp` and `coacd` are nested mappings.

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
        hulls = _cached_coacd(vertices, faces, mesh_hash, cfg, cache_dir)
    hulls = tuple(_readonly(reduce_hull(h, cfg.coacd.max_hull_vertices)) for h in hulls)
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


def reduce_hull(points: np.ndarray, max_vertices: int) -> np.ndarray:
    """Returns the vertices of the convex hull of `points`, at most `max_vertices` of them.

    When the hull has too many vertices, a subset is chosen by farthest-point sampling (starting
    from the vertex farthest from the centroid) and its hull is returned. The result lies inside
    the original hull and keeps its extreme points, which is what contact needs.

    Args:
        points: (n, 3) points, n >= 4, not all coplanar.
        max_vertices: Cap on the returned vertex count, >= 4.

    Returns:
        (k, 3) float64 hull vertices, k <= max_vertices.
    """
    points = np.asarray(points, dtype=np.float64)
    verts = points[ConvexHull(points).vertices]
    if len(verts) <= max_vertices:
        return verts
    chosen = [int(np.argmax(np.linalg.norm(verts - verts.mean(0), axis=1)))]
    dist = np.linalg.norm(verts - verts[chosen[0]], axis=1)
    for _ in range(max_vertices - 1):
        i = int(np.argmax(dist))
        chosen.append(i)
        dist = np.minimum(dist, np.linalg.norm(verts - verts[i], axis=1))
    sub = verts[np.sort(chosen)]
    return sub[ConvexHull(sub).vertices]


def default_cache_dir() -> Path:
    """Returns the CoACD cache folder: `$TASKPOSE_CACHE` or `~/.cache/taskpose_mjx/coacd`."""
    env = os.environ.get("TASKPOSE_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "taskpose_mjx" / "coacd"


def coacd_cache_key(mesh_hash: str, cfg: ObjectConfig) -> str:
    """Returns the cache key of a decomposition: mesh bytes, CoACD parameters, euler and scale."""
    key = {
        "version": _CACHE_VERSION,
        "mesh_hash": mesh_hash,
        "coacd": dataclasses.asdict(cfg.coacd),
        "euler": list(cfg.euler),
        "scale": cfg.scale,
    }
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


def _geometry(cfg: ObjectConfig) -> tuple[np.ndarray, np.ndarray, list[np.ndarray] | None, str]:
    """Visual mesh and (procedural only) hulls in the object frame, and the mesh hash."""
    R = Rotation.from_euler("xyz", cfg.euler).as_matrix() * cfg.scale
    if cfg.mesh is None:
        hulls, visual, mesh_hash = _procedural(cfg.name)
        vertices, faces = np.asarray(visual.vertices), np.asarray(visual.faces)
    else:
        path = Path(cfg.mesh).expanduser()
        if not path.is_file():
            raise ValueError(f"object mesh file not found: {path}")
        mesh_hash = hashlib.sha256(path.read_bytes()).hexdigest()
        vertices, faces = _read_mesh(path)
        hulls = None
    vertices = vertices @ R.T
    lo, hi = vertices.min(0), vertices.max(0)
    offset = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    if hulls is not None:
        hulls = [h @ R.T - offset for h in hulls]
    return vertices - offset, np.asarray(faces, dtype=np.int64), hulls, mesh_hash


# --- real meshes -----------------------------------------------------------------------------


def _read_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    try:
        loaded = trimesh.load(str(path), force="mesh", process=False)
    except Exception as e:  # trimesh raises many types for unreadable files
        raise ValueError(f"cannot read object mesh {path}: {e}") from e
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise ValueError(f"object mesh {path} holds no triangles")
    # Textured OBJs split vertices along UV seams; only geometry matters here, so weld them.
    mesh = trimesh.Trimesh(vertices=loaded.vertices, faces=loaded.faces, process=True)
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)


def _cached_coacd(
    vertices: np.ndarray,
    faces: np.ndarray,
    mesh_hash: str,
    cfg: ObjectConfig,
    cache_dir: str | Path | None,
) -> list[np.ndarray]:
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = folder / f"{coacd_cache_key(mesh_hash, cfg)}.npz"
    if path.is_file():
        try:
            with np.load(path) as z:
                return np.split(z["vertices"], z["offsets"][1:-1])
        except (OSError, KeyError, ValueError):
            pass  # a corrupt or foreign file: decompose again and overwrite it
    hulls = _run_coacd(vertices, faces, cfg.coacd)
    offsets = np.cumsum([0] + [len(h) for h in hulls])
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=path.stem, suffix=".tmp.npz")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, vertices=np.concatenate(hulls), offsets=offsets)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; a shared cache should be readable
        os.replace(tmp, path)  # atomic: a concurrent reader sees the old file or the new one
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return hulls


def _run_coacd(vertices: np.ndarray, faces: np.ndarray, c: CoacdConfig) -> list[np.ndarray]:
    import coacd  # imported late: it prints a banner and is only needed for real meshes

    coacd.set_log_level("error")
    parts = coacd.run_coacd(
        coacd.Mesh(vertices, faces),
        threshold=c.threshold,
        max_convex_hull=c.max_hulls,
        max_ch_vertex=c.max_hull_vertices,
        # CoACD's own decimation cuts the hulls' corners (a bottle's hulls then ended 2 mm above
        # its base and it sank on the table); `reduce_hull` keeps a subset of the hull vertices
        # spread by farthest-point sampling, so the extremes survive.
        decimate=False,
        resolution=c.resolution,
        preprocess_resolution=c.preprocess_resolution,
        mcts_iterations=c.mcts_iterations,
        seed=c.seed,
    )
    hulls = []
    for v, _ in parts:
        v = np.asarray(v, dtype=np.float64)
        # Slivers CoACD sometimes emits have no volume and no use for contact.
        if len(v) >= 4 and np.linalg.matrix_rank(v - v.mean(0), tol=1e-6) == 3:
            hulls.append(reduce_hull(v, c.max_hull_vertices))
    if not hulls:
        raise ValueError("CoACD returned no usable convex hull")
    return hulls


# --- procedural stand-ins --------------------------------------------------------------------
#
# Dimensions in metres, measured on the YCB google_16k meshes (see assets/objects/README.md).
# Bottle and box cross-sections are described by rings (z, semi-axis x, semi-axis y, centre x);
# the hull of consecutive rings is convex where the radius profile is concave, which these are.

_PARAMS: dict[str, dict] = {
    "cracker_box": {"size": [0.060, 0.158, 0.210]},
    "mustard_bottle": {
        "ring_points": 16,
        "pieces": [
            [
                [0.000, 0.0440, 0.0270, 0.0],
                [0.017, 0.0480, 0.0285, 0.0],
                [0.070, 0.0405, 0.0252, 0.0],
            ],
            [
                [0.070, 0.0405, 0.0252, 0.0],
                [0.110, 0.0480, 0.0256, 0.0],
                [0.133, 0.0420, 0.0262, 0.0],
            ],
            [
                [0.133, 0.0420, 0.0262, 0.0],
                [0.147, 0.0290, 0.0262, 0.0],
                [0.155, 0.0200, 0.0200, 0.0],
            ],
            [
                [0.155, 0.0200, 0.0200, 0.0],
                [0.171, 0.0200, 0.0200, 0.0],
                [0.191, 0.0090, 0.0090, 0.0],
            ],
        ],
    },
    "bleach_cleanser": {
        "ring_points": 16,
        "pieces": [
            [
                [0.000, 0.0482, 0.0330, -0.0020],
                [0.060, 0.0476, 0.0307, 0.0024],
                [0.154, 0.0419, 0.0249, 0.0083],
            ],
            [[0.154, 0.0419, 0.0249, 0.0083], [0.213, 0.0350, 0.0255, 0.0110]],
            [[0.213, 0.0350, 0.0255, 0.0110], [0.229, 0.0160, 0.0160, 0.0090]],
            [
                [0.229, 0.0155, 0.0155, 0.0090],
                [0.241, 0.0155, 0.0155, 0.0090],
                [0.2506, 0.0120, 0.0120, 0.0090],
            ],
        ],
    },
    # Shell of revolution: the (r, z) profile of the wall, the floor disc, and the sector count.
    "bowl": {
        "outer": [[0.0661, 0.000], [0.0808, 0.055]],
        "inner": [[0.0631, 0.004], [0.0768, 0.055]],
        "floor": [0.0645, 0.004],
        "sectors": 15,
    },
    "mug": {
        "outer": [[0.0413, 0.000], [0.0465, 0.081]],
        "inner": [[0.0397, 0.006], [0.0445, 0.081]],
        "floor": [0.0400, 0.006],
        "sectors": 12,
        # Handle centreline in the (x, z) plane from the upper to the lower root, bar thickness in
        # that plane and width along y.
        "handle": [[0.040, 0.0655], [0.0665, 0.0615], [0.0674, 0.0235], [0.040, 0.0165]],
        "handle_thickness": 0.0060,
        "handle_width": 0.0140,
    },
}


def _procedural(name: str) -> tuple[list[np.ndarray], trimesh.Trimesh, str]:
    p = _PARAMS[name]
    blob = json.dumps({"name": name, "version": _GENERATOR_VERSION, "params": p}, sort_keys=True)
    mesh_hash = hashlib.sha256(blob.encode()).hexdigest()
    if name == "cracker_box":
        hulls, visual = _box(p)
    elif name in ("mustard_bottle", "bleach_cleanser"):
        hulls, visual = _bottle(p)
    else:
        hulls, visual = _vessel(p)
    return hulls, visual, mesh_hash


def _box(p: dict) -> tuple[list[np.ndarray], trimesh.Trimesh]:
    visual = trimesh.creation.box(extents=p["size"])
    visual.apply_translation([0.0, 0.0, p["size"][2] / 2])
    return [np.asarray(visual.vertices, dtype=np.float64)], visual


def _bottle(p: dict) -> tuple[list[np.ndarray], trimesh.Trimesh]:
    t = np.linspace(0.0, 2 * np.pi, p["ring_points"], endpoint=False)
    hulls = []
    for piece in p["pieces"]:
        rings = [
            np.column_stack([cx + a * np.cos(t), b * np.sin(t), np.full_like(t, z)])
            for z, a, b, cx in piece
        ]
        hulls.append(np.concatenate(rings))
    return hulls, _union_of_hulls(hulls)


def _vessel(p: dict) -> tuple[list[np.ndarray], trimesh.Trimesh]:
    """A bowl or mug: floor disc, a ring of wall sectors, optionally a handle on +x."""
    (ro0, zo0), (ro1, zo1) = p["outer"]
    (ri0, zi0), (ri1, zi1) = p["inner"]
    profile = np.array([[ro0, zo0], [ro1, zo1], [ri1, zi1], [ri0, zi0]])
    n = p["sectors"]
    hulls = []
    rf, zf = p["floor"]
    t = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
    disc = np.column_stack([rf * np.cos(t), rf * np.sin(t)])
    hulls.append(np.concatenate([np.column_stack([disc, np.full(24, z)]) for z in (0.0, zf)]))
    # Each sector's hull is convex because its (r, z) profile is; the concave inner arc is
    # bridged by a chord, which thickens the wall by r (1 - cos(pi / n)) at the sector middle.
    for k in range(n):
        angles = 2 * np.pi * (k + np.array([0.0, 0.5, 1.0])) / n
        hulls.append(
            np.array([[r * np.cos(a), r * np.sin(a), z] for a in angles for r, z in profile])
        )
    section = np.array([[0.0, 0.0], [ro0, zo0], [ro1, zo1], [ri1, zi1], [ri0, zi0], [0.0, zi0]])
    body = trimesh.creation.revolve(np.vstack([section, section[:1]]), sections=6 * n)
    if "handle" not in p:
        return hulls, body
    handle = _handle(p["handle"], p["handle_thickness"], p["handle_width"])
    hulls += handle
    return hulls, trimesh.util.concatenate([body, _union_of_hulls(handle)])


def _handle(centreline: list, thickness: float, width: float) -> list[np.ndarray]:
    """Straight bars along a polyline in the xz plane, each a box extended by half its thickness
    at both ends so that consecutive bars overlap at the bends."""
    pts = np.asarray(centreline, dtype=np.float64)
    bars = []
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        u = (b - a) / np.linalg.norm(b - a)
        nrm = np.array([-u[1], u[0]])
        h = thickness / 2
        corners = [end + s * h * nrm for end in (a - h * u, b + h * u) for s in (-1.0, 1.0)]
        bars.append(np.array([[c[0], y, c[1]] for c in corners for y in (-width / 2, width / 2)]))
    return bars


def _union_of_hulls(hulls: list[np.ndarray]) -> trimesh.Trimesh:
    return trimesh.util.concatenate([trimesh.convex.convex_hull(h) for h in hulls])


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
