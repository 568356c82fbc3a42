"""Real object meshes read from a path, and the cap on a collision hull's vertices."""

from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import ConvexHull


def read_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (v, 3) and triangles (f, 3) of a mesh file, its UV seams welded.

    Raises:
        ValueError: if trimesh cannot read it or it holds no triangles.
    """
    try:
        loaded = trimesh.load(str(path), force="mesh", process=False)
    except Exception as e:  # trimesh raises many types for unreadable files
        raise ValueError(f"cannot read object mesh {path}: {e}") from e
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise ValueError(f"object mesh {path} holds no triangles")
    # Textured OBJs split vertices along UV seams; only geometry matters here, so weld them.
    mesh = trimesh.Trimesh(vertices=loaded.vertices, faces=loaded.faces, process=True)
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)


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
