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


REL_DELTA_TOL = 0.1  # evo_rpe's default --delta_tol: a pair is kept when its path is within 10 % of delta


def evo_path_pairs(poses: np.ndarray, delta: float, rel_tol: float = REL_DELTA_TOL) -> tuple[np.ndarray, np.ndarray]:
    """The (i, j) pairs ``evo_rpe --delta D --delta_unit m --all_pairs`` compares, by the rule its
    ``filters.filter_pairs_by_path`` states: for every i, the later j whose travelled path from i (summed
    frame-to-frame distances of ``poses``) is closest to ``delta`` (the first such j on a tie), kept only if
    it is within ``rel_tol * delta`` of it. A frame with no later frame inside the tolerance has no pair."""
    step = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
    along = np.concatenate([[0.0], np.cumsum(step)])
    first, second = [], []
    for i in range(len(along) - 1):
        miss = np.abs(along[i + 1 :] - along[i] - delta)
        k = int(np.argmin(miss))
        if miss[k] <= rel_tol * delta:
            first.append(i)
            second.append(i + 1 + k)
    return np.array(first, dtype=int), np.array(second, dtype=int)


def rpe(est: np.ndarray, gt: np.ndarray, times: np.ndarray, delta: float, unit: str) -> dict:
    """Relative pose error: RMSE of the translation (m) and rotation (deg) of E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)
    (Q the truth, P the estimate), evo's definition.

    ``unit`` "m": the pairs evo_rpe takes with ``--delta_unit m --all_pairs`` and its defaults
    (:func:`evo_path_pairs` on the *estimate's* path, as evo without ``--pairs_from_reference``), so the figure
    is the one ``evo_rpe tum trajectory.tum vio_<name>.tum --delta 1 --delta_unit m --all_pairs`` prints.
    ``unit`` "s" (evo has no time unit): each frame with the first frame at least ``delta`` later."""
    if unit == "m":
        i, j = evo_path_pairs(est, delta)
    else:
        along = np.asarray(times, dtype=np.float64)
        j = np.searchsorted(along, along + delta)
        i = np.flatnonzero(j < len(along))
        j = j[i]
    if len(i) == 0:
        return {"pairs": 0, "translation_rmse_m": None, "rotation_rmse_deg": None}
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
