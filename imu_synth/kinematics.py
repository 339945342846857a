"""The ideal IMU: what a perfect gyroscope and accelerometer rigidly attached to the camera measure.

Frames (docs/design.md §3)
---------------------
- World ``w``: right-handed, z up; gravity ``g_w = (0, 0, -9.80665)`` m/s² unless the parameters say
  otherwise.
- Body ``c``: the CAMERA, OpenCV axes (x right, y down, z forward). The motion source describes it.
- IMU ``i``: the sensor's own axes. ``T_cam_imu`` (4x4) maps IMU-frame points into the camera frame,
  ``x_c = R_ci x_i + r`` (Kalibr's ``T_cam_imu``), so ``r`` = the IMU origin in camera coordinates (the
  lever arm) and ``R_ci`` rotates IMU axes into camera axes.

Kinematics of the IMU origin (rigid body, ω and α in body coordinates, R_wc' = R_wc [ω]x)::

    R_wi = R_wc R_ci
    p_wi = p_wc + R_wc r
    v_wi = v_wc + R_wc (ω × r)
    a_wi = a_wc + R_wc (α × r + ω × (ω × r))

Measurements, in IMU axes::

    gyro  ω_i = R_ciᵀ ω                  (angular velocity is the same for every point of a rigid body)
    accel f_i = R_wiᵀ (a_wi − g_w)       (specific force; at rest and level it reads +9.81 along world up)

Clocks
------
The motion source runs on the camera (trajectory) clock. A camera–IMU time offset follows Kalibr's
``timeshift_cam_imu`` convention, ``t_imu = t_cam + shift``: an event the camera stamps ``t_cam`` is
stamped ``t_cam + shift`` by the IMU. So an IMU sample stamped ``τ`` (IMU clock) measures the motion at
camera-clock time ``τ − shift``. IMU sample k is the instantaneous value at its instant (no averaging
over the sample period), as docs/design.md §3 says.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from visynth.imu_synth.errors import ImuInputError


@dataclass(frozen=True)
class MotionSample:
    """The camera's motion at N instants (camera clock). Shapes: N = len(t).

    A plain container: any object with these attributes will do (``sim.trajectory.TrajectorySample`` is
    one), and tests build their analytic motions with it.

    ``R_world_body`` (N,3,3) rotates camera axes into world axes; ``p_world``, ``v_world``, ``a_world``
    (N,3) are the world-frame position, velocity and acceleration of the camera origin; ``omega_body`` and
    ``alpha_body`` (N,3) are the angular velocity (rad/s) and angular acceleration (rad/s²) in camera axes.
    """

    t: np.ndarray
    R_world_body: np.ndarray
    p_world: np.ndarray
    v_world: np.ndarray
    a_world: np.ndarray
    omega_body: np.ndarray
    alpha_body: np.ndarray


@runtime_checkable
class MotionSource(Protocol):
    """A continuous camera trajectory on the camera clock, defined on [t_start, t_end] seconds."""

    t_start: float
    t_end: float

    def evaluate(self, t: np.ndarray) -> MotionSample: ...


@dataclass(frozen=True)
class CameraImuExtrinsics:
    """``T_cam_imu`` split into ``R_cam_imu`` (3x3) and the lever arm ``r`` (IMU origin in camera axes)."""

    R_cam_imu: np.ndarray
    lever_arm_cam: np.ndarray

    @classmethod
    def from_matrix(cls, T_cam_imu) -> "CameraImuExtrinsics":
        T = np.asarray(T_cam_imu, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ImuInputError(f"T_cam_imu must be a finite 4x4 matrix, got shape {T.shape}")
        if not np.allclose(T[3], [0, 0, 0, 1], atol=1e-12):
            raise ImuInputError(f"T_cam_imu's last row must be [0, 0, 0, 1], got {T[3].tolist()}")
        R = T[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise ImuInputError("T_cam_imu's rotation block must be orthonormal with determinant +1")
        return cls(R_cam_imu=R.copy(), lever_arm_cam=T[:3, 3].copy())

    def matrix(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = self.R_cam_imu
        T[:3, 3] = self.lever_arm_cam
        return T


@dataclass(frozen=True)
class ImuKinematics:
    """The ideal IMU at N instants. World-frame state of the IMU origin, measurements in IMU axes."""

    R_world_imu: np.ndarray  # (N,3,3) IMU axes -> world axes
    p_world_imu: np.ndarray  # (N,3) m
    v_world_imu: np.ndarray  # (N,3) m/s
    omega_imu: np.ndarray  # (N,3) rad/s, ideal gyro
    specific_force_imu: np.ndarray  # (N,3) m/s^2, ideal accelerometer


def _skew(v: np.ndarray) -> np.ndarray:
    """[v]x, so that rows w of an (N,3) array give w × v = w @ [v]x."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def check_sample(sample: MotionSample, n: int) -> None:
    """Shapes and finiteness of a motion sample, so a bad trajectory fails with a clear message."""
    expected = {
        "t": (n,),
        "R_world_body": (n, 3, 3),
        "p_world": (n, 3),
        "v_world": (n, 3),
        "a_world": (n, 3),
        "omega_body": (n, 3),
        "alpha_body": (n, 3),
    }
    for name, shape in expected.items():
        value = getattr(sample, name, None)
        if value is None:
            raise ImuInputError(f"motion sample has no attribute {name!r} (see imu_synth.kinematics.MotionSample)")
        array = np.asarray(value)
        if array.shape != shape:
            raise ImuInputError(f"motion sample {name} has shape {array.shape}, expected {shape}")
        if not np.all(np.isfinite(array)):
            raise ImuInputError(f"motion sample {name} has non-finite values")


def imu_kinematics(sample: MotionSample, extrinsics: CameraImuExtrinsics, gravity_world: np.ndarray) -> ImuKinematics:
    """Ideal IMU measurements and IMU-origin state from the camera's motion (formulas in the module doc).

    The specific force is evaluated as R_ciᵀ (R_wcᵀ (a_wc − g) + α × r + ω × (ω × r)), the same quantity
    as R_wiᵀ (a_wi − g) with the lever-arm terms kept in camera axes (one rotation per sample less).
    """
    R_wc = np.asarray(sample.R_world_body, dtype=float)
    omega = np.asarray(sample.omega_body, dtype=float)
    alpha = np.asarray(sample.alpha_body, dtype=float)
    r, R_ci = extrinsics.lever_arm_cam, extrinsics.R_cam_imu
    n = len(R_wc)
    stacked_rows = R_wc.reshape(3 * n, 3)  # one BLAS product applies R_wc to a constant vector / matrix

    R_wi = (stacked_rows @ R_ci).reshape(n, 3, 3)
    p_wi = np.asarray(sample.p_world, dtype=float) + (stacked_rows @ r).reshape(n, 3)
    force_cam = np.einsum("nji,nj->ni", R_wc, np.asarray(sample.a_world, dtype=float) - gravity_world)
    if np.any(r):
        omega_cross_r = omega @ _skew(r)
        v_wi = np.asarray(sample.v_world, dtype=float) + np.einsum("nij,nj->ni", R_wc, omega_cross_r)
        force_cam += alpha @ _skew(r) + np.cross(omega, omega_cross_r)
    else:
        v_wi = np.array(sample.v_world, dtype=float)
    return ImuKinematics(R_wi, p_wi, v_wi, omega @ R_ci, force_cam @ R_ci)
