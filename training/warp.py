"""Ground-truth correspondences between two frames of one sequence, from their depth, poses and K: the one
implementation `visynth eval --temporal` (eval.temporal, TAE) and the SML's temporal loss (training.losses,
training.cache's frame pairs) share.

Every pixel p of frame a with ground-truth depth g_a(p) is carried into b, ``X_b = T_b^-1 T_a K^-1 [p, 1] g_a(p)``,
and lands at q = pi(X_b). It is *co-visible* when q falls inside b with four valid ground-truth neighbours, and
*not occluded* when b's ground truth at q (bilinear) agrees with the carried depth within ``OCCLUSION_RTOL`` (an
object in front, a disocclusion or a moving object all fail this test). Any other depth map of a (a prediction)
is carried along the same transform: ``z'(p) = [T_ba K^-1 [p, 1] d_a(p)]_z = d_a(p) ray_z(p) + t_z``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from visynth.base.errors import InputError

OCCLUSION_RTOL = 0.03  # relative depth agreement for "the same surface" (bilinear at edges blends and fails)


def check_pose(pose, what: str) -> np.ndarray:
    pose = np.asarray(pose, np.float64)
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise InputError(f"{what}: expected a finite 4x4 T_world_cam, got shape {pose.shape}")
    return pose


def bilinear(image: np.ndarray, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``image`` at float pixel coordinates (pixel centres at integers) and whether all four neighbours are > 0
    (outside the image: False)."""
    height, width = image.shape
    inside = (u >= 0) & (v >= 0) & (u <= width - 1) & (v <= height - 1)
    x0 = np.clip(np.floor(u), 0, width - 2).astype(np.int64)
    y0 = np.clip(np.floor(v), 0, height - 2).astype(np.int64)
    fx = np.clip(u - x0, 0.0, 1.0)
    fy = np.clip(v - y0, 0.0, 1.0)
    x0 = np.where(inside, x0, 0)
    y0 = np.where(inside, y0, 0)
    corners = [image[y0, x0], image[y0, x0 + 1], image[y0 + 1, x0], image[y0 + 1, x0 + 1]]
    value = (
        corners[0] * (1 - fx) * (1 - fy)
        + corners[1] * fx * (1 - fy)
        + corners[2] * (1 - fx) * fy
        + corners[3] * fx * fy
    )
    valid = inside & np.all([c > 0 for c in corners], axis=0)
    return np.where(valid, value, 0.0), valid


@dataclass(frozen=True)
class Correspondence:
    """Ground-truth correspondences from frame a into frame b: the source pixels (flat indices into a), where they
    land in b (u, v), and the relative pose T_b<-a."""

    source: np.ndarray  # flat pixel indices of a
    u: np.ndarray
    v: np.ndarray
    T_ba: np.ndarray

    @property
    def count(self) -> int:
        return int(self.source.size)


def carry(depth_flat: np.ndarray, source: np.ndarray, K: np.ndarray, T_ba: np.ndarray, width: int) -> np.ndarray:
    """Points of a (flat indices, their depths) in b's camera frame, N x 3."""
    rows, cols = np.divmod(source, width)
    z = depth_flat[source].astype(np.float64)
    x = (cols - K[0, 2]) / K[0, 0] * z
    y = (rows - K[1, 2]) / K[1, 1] * z
    points = np.stack([x, y, z], axis=1)
    return points @ T_ba[:3, :3].T + T_ba[:3, 3]


def correspondences(
    gt_a: np.ndarray,
    gt_b: np.ndarray,
    pose_a: np.ndarray,
    pose_b: np.ndarray,
    K: np.ndarray,
    valid_a: np.ndarray | None = None,
    occlusion_rtol: float = OCCLUSION_RTOL,
) -> Correspondence:
    """The co-visible, non-occluded pixels of a in b, from the ground truth (see the module docstring)."""
    gt_a, gt_b = np.asarray(gt_a, np.float64), np.asarray(gt_b, np.float64)
    if gt_a.ndim != 2 or gt_a.shape != gt_b.shape:
        raise InputError(f"warp: ground truths must be two H x W maps, got {gt_a.shape} and {gt_b.shape}")
    K = np.asarray(K, np.float64)
    if K.shape != (3, 3):
        raise InputError(f"warp: K must be 3x3, got {K.shape}")
    T_ba = np.linalg.inv(check_pose(pose_b, "pose of frame b")) @ check_pose(pose_a, "pose of frame a")
    mask = np.isfinite(gt_a) & (gt_a > 0)
    if valid_a is not None:
        mask &= np.asarray(valid_a, bool)
    source = np.flatnonzero(mask)
    carried = carry(gt_a.reshape(-1), source, K, T_ba, gt_a.shape[1])
    ahead = carried[:, 2] > 1e-6
    source, carried = source[ahead], carried[ahead]
    u = K[0, 0] * carried[:, 0] / carried[:, 2] + K[0, 2]
    v = K[1, 1] * carried[:, 1] / carried[:, 2] + K[1, 2]
    seen, covisible = bilinear(np.where(np.isfinite(gt_b), gt_b, 0.0), u, v)
    same = covisible & (np.abs(seen - carried[:, 2]) <= occlusion_rtol * carried[:, 2])
    return Correspondence(source[same], u[same], v[same], T_ba)


@dataclass(frozen=True)
class DenseWarp:
    """``Correspondence`` as H x W maps over frame a's pixels, for batching: where each pixel lands in b (u, v;
    0 where not ``valid``), ``ray_z`` with ``z'(p) = d_a(p) ray_z(p) + t_z`` for any depth d_a of a, and
    ``t_z``, the relative pose's z translation."""

    u: np.ndarray
    v: np.ndarray
    ray_z: np.ndarray
    t_z: float
    valid: np.ndarray

    def flipped(self) -> "DenseWarp":
        """The same pair with both frames mirrored left-right (a horizontal-flip augmentation): pixel x of a
        becomes W-1-x and so does its landing point in b; the depth along each ray is unchanged."""
        width = self.u.shape[1]
        u = np.where(self.valid, (width - 1) - self.u, 0.0)
        return DenseWarp(
            np.ascontiguousarray(u[:, ::-1]),
            np.ascontiguousarray(self.v[:, ::-1]),
            np.ascontiguousarray(self.ray_z[:, ::-1]),
            self.t_z,
            np.ascontiguousarray(self.valid[:, ::-1]),
        )


def dense_warp(gt_a, gt_b, pose_a, pose_b, K, occlusion_rtol: float = OCCLUSION_RTOL) -> DenseWarp:
    """The co-visible, non-occluded correspondences of a in b (``correspondences``) as H x W maps."""
    corr = correspondences(gt_a, gt_b, pose_a, pose_b, K, occlusion_rtol=occlusion_rtol)
    height, width = np.shape(gt_a)
    K = np.asarray(K, np.float64)
    cols, rows = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    r = corr.T_ba[2, :3]
    ray_z = r[0] * (cols - K[0, 2]) / K[0, 0] + r[1] * (rows - K[1, 2]) / K[1, 1] + r[2]
    u = np.zeros(height * width)
    v = np.zeros(height * width)
    valid = np.zeros(height * width, bool)
    u[corr.source], v[corr.source], valid[corr.source] = corr.u, corr.v, True
    shape = (height, width)
    return DenseWarp(
        u.reshape(shape).astype(np.float32),
        v.reshape(shape).astype(np.float32),
        ray_z.astype(np.float32),
        float(corr.T_ba[2, 3]),
        valid.reshape(shape),
    )
