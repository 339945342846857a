"""Every frame convention of visynth, in one module (docs/design.md §3).

visynth's own convention: world right-handed, z up; camera frame OpenCV (x right, y down, z forward);
a pose is ``T_world_cam`` (4x4, maps camera-frame points into the world).

Other conventions we translate to, and only here:

* OpenGL-style cameras (MuJoCo and Blender): x right, y up, looking along -z. The camera body axes are
  OpenCV's with y and z negated: ``R_world_gl = R_world_cv @ diag(1, -1, -1)``.
* TartanAir: world axes NED-like (x_ned = x, y_ned = -y, z_ned = -z: a half turn about x) and camera body
  axes x forward, y right, z down. OpenCV camera coordinates c relate to TartanAir body coordinates b by
  c = (b_y, b_z, b_x), which is TartanAir's own ``ned2cam`` relation (cam x = ned y, cam y = ned z,
  cam z = ned x).
* Quaternions are (x, y, z, w) in code (scipy); MuJoCo wants (w, x, y, z); EuRoC files are w-first.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

GRAVITY_WORLD = np.array([0.0, 0.0, -9.80665])

# OpenCV camera axes -> OpenGL camera axes (and back: the matrix is its own inverse).
CV_TO_GL = np.diag([1.0, -1.0, -1.0])
# visynth world (z up) -> TartanAir world (NED-like): a half turn about x (its own inverse).
WORLD_TO_NED = np.diag([1.0, -1.0, -1.0])
# TartanAir body coordinates b (forward, right, down) -> OpenCV camera coordinates c = (b_y, b_z, b_x).
NED_BODY_TO_CV = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def make_pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Stack rotation(s) (...,3,3) and translation(s) (...,3) into homogeneous 4x4 matrices."""
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def invert_pose(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transform(s) (...,4,4) without a general matrix inverse."""
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    Rt = np.swapaxes(R, -1, -2)
    return make_pose(Rt, -np.einsum("...ij,...j->...i", Rt, t))


def cv_to_gl_pose(T_world_cv: np.ndarray) -> np.ndarray:
    """OpenCV camera pose -> OpenGL-style camera pose (MuJoCo, Blender): same centre, y and z flipped."""
    T = np.array(T_world_cv, dtype=np.float64, copy=True)
    T[..., :3, :3] = T[..., :3, :3] @ CV_TO_GL
    return T


def gl_to_cv_pose(T_world_gl: np.ndarray) -> np.ndarray:
    return cv_to_gl_pose(T_world_gl)  # the axis flip is an involution


def cv_pose_to_tartanair(T_world_cv: np.ndarray) -> np.ndarray:
    """visynth pose(s) -> TartanAir rows ``tx ty tz qx qy qz qw`` (NED world, x-forward body), (N,7)."""
    T = np.asarray(T_world_cv, dtype=np.float64).reshape(-1, 4, 4)
    R_ned_body = WORLD_TO_NED @ T[:, :3, :3] @ NED_BODY_TO_CV
    t_ned = T[:, :3, 3] @ WORLD_TO_NED.T
    return np.concatenate([t_ned, Rotation.from_matrix(R_ned_body).as_quat()], axis=1)


def tartanair_to_cv_pose(rows: np.ndarray) -> np.ndarray:
    """TartanAir rows ``tx ty tz qx qy qz qw`` (N,7) -> visynth poses T_world_cam (N,4,4)."""
    rows = np.asarray(rows, dtype=np.float64).reshape(-1, 7)
    R_ned_body = Rotation.from_quat(rows[:, 3:]).as_matrix()
    R_world_cv = WORLD_TO_NED.T @ R_ned_body @ NED_BODY_TO_CV.T
    return make_pose(R_world_cv, rows[:, :3] @ WORLD_TO_NED)  # WORLD_TO_NED is symmetric and orthogonal


def quat_xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def quat_wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """R_world_cam (OpenCV) of a camera at ``eye`` looking at ``target``, image 'up' towards ``up``."""
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    z /= np.linalg.norm(z, axis=-1, keepdims=True)
    x = np.cross(z, np.broadcast_to(np.asarray(up, dtype=np.float64), z.shape))  # right = forward x up
    norm = np.linalg.norm(x, axis=-1, keepdims=True)
    if np.any(norm < 1e-9):
        raise ValueError("look_at: viewing direction is parallel to 'up'")
    x /= norm
    y = np.cross(z, x)  # down
    return np.stack([x, y, z], axis=-1)
