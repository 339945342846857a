"""Geometric queries on a Scene: signed distance to the solids (for free-space checks) and object bounds.

Primitives use their exact signed distance functions. A triangle mesh is bounded by the box of its
vertices in its own frame: conservative (never reports free space inside a mesh), cheap, and good enough
for keeping cameras clear of geometry.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.spatial.transform import Rotation

from visynth.scenes.description import Primitive, Scene, TriangleMesh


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


class _Solids:
    """The scene's solids stacked by shape (rotations, centres, sizes as arrays), so that the distance
    from N points to M solids is a few array operations rather than M Python calls."""

    def __init__(self, scene: Scene):
        self.groups = []
        for shape in ("box", "sphere", "cylinder", "mesh"):
            objs = [
                o
                for o in scene.objects
                if (isinstance(o, TriangleMesh) and shape == "mesh") or (isinstance(o, Primitive) and o.shape == shape)
            ]
            if not objs:
                continue
            R = Rotation.from_quat([o.orientation for o in objs]).as_matrix()  # (M,3,3) local -> world
            if shape == "mesh":
                lo = np.array([o.vertices.min(axis=0) for o in objs])
                hi = np.array([o.vertices.max(axis=0) for o in objs])
                centre = np.asarray([o.position for o in objs]) + np.einsum("mij,mj->mi", R, (lo + hi) / 2)
                size = np.maximum((hi - lo) / 2, 1e-6)
                shape = "box"
            else:
                centre = np.asarray([o.position for o in objs], dtype=np.float64)
                size = np.array([o.size + (0.0,) * (3 - len(o.size)) for o in objs])
            radius = {
                "box": np.linalg.norm(size, axis=1),
                "sphere": size[:, 0],
                "cylinder": np.hypot(size[:, 0], size[:, 1]),
            }[shape]
            self.groups.append((shape, R, centre, size, radius))
        self.centre = np.concatenate([g[2] for g in self.groups])
        self.radius = np.concatenate([g[4] for g in self.groups])

    def distance(self, points: np.ndarray) -> np.ndarray:
        best = np.full(len(points), np.inf)
        for start in range(0, len(points), 256):  # bounded memory: 256 points x M solids at a time
            p = points[start : start + 256]
            # Every surface point of a solid lies within its bounding radius r of its centre c, so its distance
            # is within |p - c| +- r: only solids whose lower bound beats some point's best upper bound count.
            dc = np.linalg.norm(p[:, None, :] - self.centre[None], axis=-1)
            upper = (dc + self.radius).min(axis=1)
            near = np.any(dc - self.radius <= upper[:, None], axis=0)
            offset = 0
            for shape, R, centre, size, radius in self.groups:
                keep = near[offset : offset + len(centre)]
                offset += len(centre)
                if not keep.any():
                    continue
                R, centre, size = R[keep], centre[keep], size[keep]
                local = np.matmul((p[:, None, :] - centre[None])[:, :, None, :], R[None])[:, :, 0, :]  # (n,M,3)
                if shape == "box":
                    q = np.abs(local) - size[None]
                    d = np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)
                elif shape == "sphere":
                    d = np.linalg.norm(local, axis=-1) - size[None, :, 0]
                else:
                    q = np.stack(
                        [
                            np.linalg.norm(local[..., :2], axis=-1) - size[None, :, 0],
                            np.abs(local[..., 2]) - size[None, :, 1],
                        ],
                        axis=-1,
                    )
                    d = np.minimum(q.max(axis=-1), 0.0) + np.linalg.norm(np.maximum(q, 0.0), axis=-1)
                best[start : start + 256] = np.minimum(best[start : start + 256], d.min(axis=1))
        return best


def signed_distance(scene: Scene, points: np.ndarray) -> np.ndarray:
    """Distance (m) from each world point (N,3) to the nearest solid of the scene; negative inside one."""
    points = np.atleast_2d(np.asarray(points, dtype=np.float64))
    solids = scene.__dict__.get("_solids")
    if solids is None:  # built once per scene (scenes are immutable), kept on the instance
        solids = _Solids(scene)
        object.__setattr__(scene, "_solids", solids)
    return solids.distance(points)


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
