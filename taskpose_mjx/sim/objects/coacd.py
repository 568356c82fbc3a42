"""CoACD decompositions of real meshes into convex hulls, cached on disk.

A decomposition takes minutes; its hulls are cached as an npz keyed by the mesh bytes and every
parameter that changes them (`cache_key`), in `$TASKPOSE_CACHE` or `~/.cache/taskpose_mjx/coacd`.
"""

import dataclasses
import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from taskpose_mjx.sim.objects.meshes import reduce_hull

if TYPE_CHECKING:
    from taskpose_mjx.sim.objects import CoacdConfig, ObjectConfig

# Bump when the hull pipeline changes, so that stale caches are not reused.
CACHE_VERSION = 2


def default_cache_dir() -> Path:
    """Returns the CoACD cache folder: `$TASKPOSE_CACHE` or `~/.cache/taskpose_mjx/coacd`."""
    env = os.environ.get("TASKPOSE_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "taskpose_mjx" / "coacd"


def cache_key(mesh_hash: str, cfg: "ObjectConfig") -> str:
    """Returns the cache key of a decomposition: mesh bytes, CoACD parameters, euler and scale."""
    key = {
        "version": CACHE_VERSION,
        "mesh_hash": mesh_hash,
        "coacd": dataclasses.asdict(cfg.coacd),
        "euler": list(cfg.euler),
        "scale": cfg.scale,
    }
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()


def cached_hulls(
    vertices: np.ndarray,
    faces: np.ndarray,
    mesh_hash: str,
    cfg: "ObjectConfig",
    cache_dir: str | Path | None,
) -> list[np.ndarray]:
    """The CoACD hulls of a mesh in the object frame, from the cache or decomposed (and cached).

    Args:
        vertices, faces: the mesh in the object frame (after `cfg.euler` and `cfg.scale`).
        mesh_hash: sha256 of the mesh file's bytes.
        cfg: the object config (its `coacd` parameters, euler and scale key the cache).
        cache_dir: the cache folder; by default `default_cache_dir()`.

    Raises:
        ValueError: if CoACD returns no usable hull.
    """
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = folder / f"{cache_key(mesh_hash, cfg)}.npz"
    if path.is_file():
        try:
            with np.load(path) as z:
                return np.split(z["vertices"], z["offsets"][1:-1])
        except (OSError, KeyError, ValueError):
            pass  # a corrupt or foreign file: decompose again and overwrite it
    hulls = decompose(vertices, faces, cfg.coacd)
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


def decompose(vertices: np.ndarray, faces: np.ndarray, c: "CoacdConfig") -> list[np.ndarray]:
    """Runs CoACD on a mesh and returns its usable hulls, each capped at `c.max_hull_vertices`.

    Raises:
        ValueError: if CoACD returns no usable hull.
    """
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
