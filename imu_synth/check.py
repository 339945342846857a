"""Independent check of an IMU stream: GTSAM preintegration between given times vs ground truth.

For each interval [t_a, t_b] (IMU clock) GTSAM's ``PreintegratedImuMeasurements`` integrates the samples
a..b−1 (sample k held constant over [t_k, t_{k+1}], as GTSAM does), from the true IMU state at t_a, with
the true biases at t_a, and predicts the IMU's state at t_b. It is compared with the true state at t_b:

- rotation error  ‖Log(R_predᵀ R_true)‖ (rad)
- position error  ‖p_pred − p_true‖ (m), IMU origin, world frame
- velocity error  ‖v_pred − v_true‖ (m/s)

Frames: world z-up with gravity −g·z (``PreintegrationParams.MakeSharedU``); states are those of the IMU
(its origin and axes), as in ``imu0_gt.csv``. Because of the zero-order hold, exact samples of a
non-constant motion give errors of order Δt, falling in proportion to 1/rate, not zero.

Interval ends are snapped to the nearest IMU sample; the ground truth must be given at the IMU samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from visynth.imu_synth.errors import ImuInputError
from visynth.imu_synth.params import STANDARD_GRAVITY


@dataclass(frozen=True)
class ImuStates:
    """True IMU states at the IMU samples: orientation IMU->world, origin position and velocity, biases."""

    R_world_imu: np.ndarray  # (N,3,3)
    p_world_imu: np.ndarray  # (N,3)
    v_world_imu: np.ndarray  # (N,3)
    gyro_bias: np.ndarray  # (N,3)
    accel_bias: np.ndarray  # (N,3)

    @classmethod
    def from_quaternions(cls, q_world_imu_xyzw, p_world_imu, v_world_imu, gyro_bias, accel_bias) -> "ImuStates":
        """From scipy-order quaternions, e.g. ``imu_synth.formats.read_euroc_groundtruth_csv``'s fields."""
        R = Rotation.from_quat(np.asarray(q_world_imu_xyzw, dtype=float)).as_matrix()
        arrays = (np.asarray(a, dtype=float) for a in (p_world_imu, v_world_imu, gyro_bias, accel_bias))
        return cls(R, *arrays)


@dataclass(frozen=True)
class PreintegrationErrors:
    """Per interval: the snapped interval ends (s, IMU clock) and the errors at its end."""

    t_start: np.ndarray
    t_end: np.ndarray
    rotation_rad: np.ndarray
    position_m: np.ndarray
    velocity_m_s: np.ndarray


def _nearest_sample(timestamps: np.ndarray, t: np.ndarray) -> np.ndarray:
    t = np.atleast_1d(t)
    index = np.clip(np.searchsorted(timestamps, t), 1, len(timestamps) - 1)
    left_closer = (t - timestamps[index - 1]) <= (timestamps[index] - t)
    nearest = np.where(left_closer, index - 1, index)
    period = np.max(np.diff(timestamps))
    outside = np.abs(timestamps[nearest] - t) > period
    if np.any(outside):
        raise ImuInputError(
            f"IMU check: interval time {t[outside][0]:.9g} s lies outside the IMU stream "
            f"[{timestamps[0]:.9g}, {timestamps[-1]:.9g}] s"
        )
    return nearest


def preintegration_errors(
    timestamps: np.ndarray,
    gyro: np.ndarray,
    accel: np.ndarray,
    truth: ImuStates,
    interval_starts,
    interval_ends,
    gravity: float = STANDARD_GRAVITY,
) -> PreintegrationErrors:
    """Preintegrate (``timestamps`` s, IMU clock; gyro rad/s, accel m/s², IMU axes) over each interval."""
    import gtsam

    t = np.asarray(timestamps, dtype=float)
    if t.ndim != 1 or len(t) < 2 or np.any(np.diff(t) <= 0):
        raise ImuInputError("IMU check needs at least 2 samples with strictly increasing timestamps")
    gyro, accel = np.asarray(gyro, dtype=float), np.asarray(accel, dtype=float)
    if gyro.shape != (len(t), 3) or accel.shape != (len(t), 3) or len(truth.p_world_imu) != len(t):
        raise ImuInputError("IMU check: timestamps, gyro, accel and ground truth must have one row per sample")
    starts = _nearest_sample(t, np.asarray(interval_starts, dtype=float))
    ends = _nearest_sample(t, np.asarray(interval_ends, dtype=float))
    if np.any(ends <= starts):
        raise ImuInputError("IMU check: every interval must span at least one IMU sample")

    params = gtsam.PreintegrationParams.MakeSharedU(gravity)
    # The covariances only shape the factor's noise model, not the predicted state; GTSAM wants them set.
    params.setAccelerometerCovariance(np.eye(3) * 1e-6)
    params.setGyroscopeCovariance(np.eye(3) * 1e-6)
    params.setIntegrationCovariance(np.eye(3) * 1e-8)
    dts = np.diff(t)
    rotation, position, velocity = [], [], []
    for a, b in zip(starts, ends):
        # ConstantBias takes the accelerometer bias first.
        bias = gtsam.imuBias.ConstantBias(truth.accel_bias[a], truth.gyro_bias[a])
        pim = gtsam.PreintegratedImuMeasurements(params, bias)
        for k in range(a, b):
            pim.integrateMeasurement(accel[k], gyro[k], dts[k])
        start = gtsam.NavState(gtsam.Rot3(truth.R_world_imu[a]), truth.p_world_imu[a], truth.v_world_imu[a])
        predicted = pim.predict(start, bias)
        R_err = predicted.attitude().matrix().T @ truth.R_world_imu[b]
        rotation.append(np.linalg.norm(gtsam.Rot3.Logmap(gtsam.Rot3(R_err))))
        position.append(np.linalg.norm(predicted.position() - truth.p_world_imu[b]))
        velocity.append(np.linalg.norm(predicted.velocity() - truth.v_world_imu[b]))
    return PreintegrationErrors(t[starts], t[ends], np.array(rotation), np.array(position), np.array(velocity))


def check_recording(recording, interval_starts, interval_ends) -> PreintegrationErrors:
    """:func:`preintegration_errors` on a :class:`imu_synth.simulate.ImuRecording` (true instants)."""
    truth = recording.truth
    states = ImuStates(truth.R_world_imu, truth.p_world_imu, truth.v_world_imu, truth.gyro_bias, truth.accel_bias)
    return preintegration_errors(
        truth.t_imu,
        recording.gyro,
        recording.accel,
        states,
        interval_starts,
        interval_ends,
        gravity=recording.params.extras.gravity,
    )
