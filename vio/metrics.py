"""Trajectory error as evo and the TUM benchmark define it: ATE after an SE(3) or Sim(3) alignment
(Umeyama: the rotation from ``scipy``'s Kabsch solver, the scale from the aligned cross-correlation), RPE
over a distance or a time, and the scale error (the Sim(3) scale minus one)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from visynth.sim.frames import invert_pose, make_pose


@dataclass(frozen=True)
class Alignment:
    R: np.ndarray
    t: np.ndarray
    scale: float

    def apply(self, T_world_cam: np.ndarray) -> np.ndarray:
        """Map estimated poses into the ground-truth world (positions scaled)."""
        R = self.R @ T_world_cam[:, :3, :3]
        p = self.scale * T_world_cam[:, :3, 3] @ self.R.T + self.t
        return make_pose(R, p)


def umeyama(est: np.ndarray, gt: np.ndarray, with_scale: bool) -> Alignment:
    """The similarity (or rigid motion) that best maps positions ``est`` (N,3) onto ``gt`` (N,3)."""
    mu_e, mu_g = est.mean(axis=0), gt.mean(axis=0)
    e, g = est - mu_e, gt - mu_g
    if len(est) < 3 or np.allclose(e, 0):
        return Alignment(np.eye(3), mu_g - mu_e, 1.0)
    rot, _ = Rotation.align_vectors(g, e)  # rotation taking e onto g, least squares
    R = rot.as_matrix()
    scale = float(np.sum(g * (e @ R.T)) / np.sum(e * e)) if with_scale else 1.0
    return Alignment(R, mu_g - scale * R @ mu_e, scale)


def ate_rmse(est: np.ndarray, gt: np.ndarray, with_scale: bool) -> tuple[float, Alignment]:
    """RMSE (m) of camera positions after alignment, and the alignment."""
    a = umeyama(est[:, :3, 3], gt[:, :3, 3], with_scale)
    aligned = a.apply(est)[:, :3, 3]
    return float(np.sqrt(np.mean(np.sum((aligned - gt[:, :3, 3]) ** 2, axis=1)))), a


def path_length(poses: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)))


def rpe(est: np.ndarray, gt: np.ndarray, times: np.ndarray, delta: float, unit: str) -> dict:
    """Relative pose error between each frame and the first frame ``delta`` later (``unit`` "m": along the
    true path, "s": in time): RMSE of the translation (m) and rotation (deg) of E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)."""
    if unit == "m":
        along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1))])
    else:
        along = np.asarray(times, dtype=np.float64)
    j = np.searchsorted(along, along + delta)
    i = np.flatnonzero(j < len(along))
    if len(i) == 0:
        return {"pairs": 0, "translation_rmse_m": None, "rotation_rmse_deg": None}
    j = j[i]
    rel_gt = invert_pose(gt[i]) @ gt[j]
    rel_est = invert_pose(est[i]) @ est[j]
    E = invert_pose(rel_gt) @ rel_est
    trans = np.linalg.norm(E[:, :3, 3], axis=1)
    rot = np.degrees(np.linalg.norm(Rotation.from_matrix(E[:, :3, :3]).as_rotvec(), axis=1))
    return {
        "pairs": int(len(i)),
        "translation_rmse_m": float(np.sqrt(np.mean(trans**2))),
        "rotation_rmse_deg": float(np.sqrt(np.mean(rot**2))),
    }
