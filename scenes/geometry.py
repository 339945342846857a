"""Geometric queries on a Scene: signed distance to the solids (for free-space checks) and object bounds.

Primitives use their exact signed distance functions. A triangle mesh is bounded by the box of its
vertices in its own frame: conservative (never reports free space inside a mesh), cheap, and good enough
for keeping cameras clear of geometry.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.spatial.transform import Rotation

from scenes.description import Primitive, Scene, TriangleMesh


@functools.lru_cache(maxsize=4096)
def _rotation_matrix(quat_xyzw: tuple[float, ...]) -> np.ndarray:
    # A path search asks thousands of times per object; a scipy Rotation each time was 70% of its cost.
    return Rotation.from_quat(quat_xyzw).as_matrix()


def _to_local(obj: Primitive | TriangleMesh, points: np.ndarray) -> np.ndarray:
    # Row vectors: local = R^T (p - t)  <=>  (p - t) @ R
    return (points - np.asarray(obj.position)) @ _rotation_matrix(tuple(map(float, obj.orientation)))


def _box_sdf(p: np.ndarray, half: np.ndarray) -> np.ndarray:
    q = np.abs(p) - half
    return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)


def object_sdf(obj: Primitive | TriangleMesh, points: np.ndarray) -> np.ndarray:
    """Signed distance (m) from world points (N,3) to one object: negative inside."""
    p = _to_local(obj, np.atleast_2d(points))
    if isinstance(obj, TriangleMesh):
        lo, hi = obj.vertices.min(axis=0), obj.vertices.max(axis=0)
        return _box_sdf(p - (lo + hi) / 2.0, np.maximum((hi - lo) / 2.0, 1e-6))
    if obj.shape == "box":
        return _box_sdf(p, np.asarray(obj.size))
    if obj.shape == "sphere":
        return np.linalg.norm(p, axis=-1) - obj.size[0]
    if obj.shape == "cylinder":
        r, h = obj.size
        d = np.stack([np.linalg.norm(p[:, :2], axis=-1) - r, np.abs(p[:, 2]) - h], axis=-1)
        return np.minimum(d.max(axis=-1), 0.0) + np.linalg.norm(np.maximum(d, 0.0), axis=-1)
    raise AssertionError(obj.shape)


def signed_distance(scene: Scene, points: np.ndarray) -> np.ndarray:
    """Distance (m) from each world point (N,3) to the nearest solid of the scene; negative inside one."""
    points = np.atleast_2d(np.asarray(points, dtype=np.float64))
    return np.min([object_sdf(o, points) for o in scene.objects], axis=0)


def object_corners(obj: Primitive | TriangleMesh) -> np.ndarray:
    """The 8 world-frame corners of the object's local bounding box (for maps and extents)."""
    if isinstance(obj, TriangleMesh):
        lo, hi = obj.vertices.min(axis=0), obj.vertices.max(axis=0)
    else:
        if obj.shape == "box":
            half = np.asarray(obj.size)
        elif obj.shape == "sphere":
            half = np.full(3, obj.size[0])
        else:
            half = np.array([obj.size[0], obj.size[0], obj.size[1]])
        lo, hi = -half, half
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    return Rotation.from_quat(obj.orientation).apply(corners) + np.asarray(obj.position)


def scene_extent(scene: Scene) -> float:
    """Diameter (m) of the box around all objects: the scale renderers set clip planes from."""
    pts = np.concatenate([object_corners(o) for o in scene.objects])
    return float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
