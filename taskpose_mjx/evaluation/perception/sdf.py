"""The object model's signed distance field: a voxel grid computed once with point-cloud-utils and
cached on disk, looked up in JAX.

The distances come from `point_cloud_utils.signed_distance_to_mesh` (closest point on the mesh,
sign from fast winding numbers, so meshes that are not watertight still get a consistent inside),
evaluated at the centres of a regular grid that covers the mesh's bounds plus `margin`. Negative
inside the object. A lookup takes the nearest voxel: at the default 2 mm voxel the distance is off
by at most 1.7 mm (0.6 mm RMS for a surface crossing voxels at random), under the depth noise the
tracker's likelihood allows for; one gather per point is what keeps the tracker cheap on a CPU
(trilinear interpolation costs eight). Points outside the grid read the value at its border,
at least `margin` from the surface, which the likelihood's outlier term absorbs.
"""

import dataclasses
import hashlib
import os
import tempfile
from pathlib import Path

import jax
import jax.numpy as jp
import numpy as np

_CACHE_VERSION = 1


@dataclasses.dataclass(frozen=True)
class SdfConfig:
    """Resolution of the voxel grid.

    Attributes:
      voxel: edge of a voxel (m).
      margin: the grid extends this far beyond the mesh's bounds (m).
    """

    voxel: float = 0.002
    margin: float = 0.03

    def __post_init__(self):
        if not 1e-4 <= self.voxel <= 0.05:
            raise ValueError(f"sdf.voxel must lie in [0.1 mm, 5 cm], got {self.voxel}")
        if not self.margin > 2 * self.voxel:
            raise ValueError("sdf.margin must exceed two voxels")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SignedDistanceField:
    """A voxel grid of signed distances (object frame).

    Attributes:
      values: (nx * ny * nz,) float32 distances (m), C order over (x, y, z).
      origin: (3,) centre of voxel (0, 0, 0).
      voxel: voxel edge (m); static.
      shape: (nx, ny, nz); static.
    """

    values: jax.Array
    origin: jax.Array
    voxel: float = dataclasses.field(metadata=dict(static=True))
    shape: tuple[int, int, int] = dataclasses.field(metadata=dict(static=True))

    def grid(self) -> np.ndarray:
        """The distances as an (nx, ny, nz) numpy array."""
        return np.asarray(self.values).reshape(self.shape)


def lookup(sdf: SignedDistanceField, points: jax.Array) -> jax.Array:
    """Signed distances (...,) at object-frame points (..., 3), nearest voxel.

    Pure and jit-compatible; any batch shape.
    """
    idx = jp.rint((points - sdf.origin) / sdf.voxel).astype(jp.int32)
    hi = jp.asarray(sdf.shape, jp.int32) - 1
    idx = jp.clip(idx, 0, hi)
    nx, ny, nz = sdf.shape
    flat = (idx[..., 0] * ny + idx[..., 1]) * nz + idx[..., 2]
    return sdf.values[flat]


def compute(vertices: np.ndarray, faces: np.ndarray, cfg: SdfConfig) -> SignedDistanceField:
    """Computes the field of a triangle mesh (no cache).

    Args:
      vertices: (v, 3) mesh vertices (m).
      faces: (f, 3) triangle indices.
      cfg: the grid's resolution.

    Returns:
      The field, covering the mesh's bounds plus `cfg.margin`.
    """
    import point_cloud_utils as pcu  # a compiled extension, only needed when a field is built

    v = np.ascontiguousarray(vertices, np.float64)
    f = np.ascontiguousarray(faces, np.int64)
    lo = v.min(0) - cfg.margin
    shape = tuple(int(n) for n in np.ceil((v.max(0) + cfg.margin - lo) / cfg.voxel) + 1)
    axes = [lo[i] + cfg.voxel * np.arange(shape[i]) for i in range(3)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    distances, _, _ = pcu.signed_distance_to_mesh(centres, v, f)
    return SignedDistanceField(
        values=jp.asarray(np.asarray(distances, np.float32)),
        origin=jp.asarray(lo, jp.float32),
        voxel=float(cfg.voxel),
        shape=shape,
    )


def default_cache_dir() -> Path:
    """The field cache: `$TASKPOSE_SDF_CACHE`, else `~/.cache/taskpose_mjx/sdf`."""
    env = os.environ.get("TASKPOSE_SDF_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "taskpose_mjx" / "sdf"


def cache_key(vertices: np.ndarray, faces: np.ndarray, cfg: SdfConfig) -> str:
    """The cache key of a field: the mesh's bytes, the resolution and the cache version."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(vertices, np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, np.int64).tobytes())
    h.update(f"{_CACHE_VERSION} {cfg.voxel!r} {cfg.margin!r}".encode())
    return h.hexdigest()


def load_or_compute(
    vertices: np.ndarray,
    faces: np.ndarray,
    cfg: SdfConfig = SdfConfig(),
    cache_dir: str | Path | None = None,
) -> SignedDistanceField:
    """The mesh's field from the cache, computed and cached on a miss.

    Args:
      vertices: (v, 3) mesh vertices (m).
      faces: (f, 3) triangle indices.
      cfg: the grid's resolution.
      cache_dir: the cache folder; `default_cache_dir()` when None.

    Returns:
      The field.
    """
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = folder / f"{cache_key(vertices, faces, cfg)}.npz"
    if path.is_file():
        try:
            with np.load(path) as z:
                return SignedDistanceField(
                    values=jp.asarray(z["values"].reshape(-1)),
                    origin=jp.asarray(z["origin"]),
                    voxel=float(z["voxel"]),
                    shape=tuple(int(n) for n in z["values"].shape),
                )
        except (OSError, KeyError, ValueError):
            pass  # a corrupt or foreign file: compute again and overwrite it
    field = compute(vertices, faces, cfg)
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=path.stem, suffix=".tmp.npz")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(
                f, values=field.grid(), origin=np.asarray(field.origin), voxel=field.voxel
            )
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)  # atomic: a concurrent reader sees the old file or the new one
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return field
