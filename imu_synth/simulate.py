"""``simulate_imu``: an IMU recording (measurements + ground truth) from a camera trajectory.

Frames and clocks are those of :mod:`imu_synth.kinematics`: world z-up, the motion source describes the
CAMERA (OpenCV axes) on the camera clock, ``T_cam_imu`` maps IMU-frame points into the camera frame
(Kalibr), and ``t_imu = t_cam + time_shift_s`` (Kalibr's ``timeshift_cam_imu``).

The IMU samples on its own clock at ``t_imu,k = k / rate`` (integer k, so nanosecond stamps are exact),
for every k whose camera-clock instant ``t_imu,k − shift`` lies in ``[t_start, t_end]``. Sample k is the
value at that instant. Noise follows :mod:`imu_synth.noise`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from visynth.imu_synth.errors import ImuInputError
from visynth.imu_synth.kinematics import CameraImuExtrinsics, MotionSource, check_sample, imu_kinematics
from visynth.imu_synth.noise import NoiseProcess, NoiseStreams
from visynth.imu_synth.params import ImuParams, load_imu_params

CHUNK = 1 << 14  # samples per block: temporaries stay cache-sized (measured faster than 2^16 and up)


@dataclass(frozen=True)
class ImuTruth:
    """The IMU's true state at each sample's true instant: IMU origin and axes, in the world frame.

    ``t_imu`` is the true sampling instant on the IMU clock, ``t_cam = t_imu − shift`` the same instant on
    the camera/trajectory clock. ``omega_imu`` / ``specific_force_imu`` are the noise-free measurements.
    Biases are those inside sample k (``measured = ... + bias_k + noise``).
    """

    t_imu: np.ndarray  # (N,) s
    t_cam: np.ndarray  # (N,) s
    R_world_imu: np.ndarray  # (N,3,3)
    p_world_imu: np.ndarray  # (N,3) m
    v_world_imu: np.ndarray  # (N,3) m/s
    gyro_bias: np.ndarray  # (N,3) rad/s
    accel_bias: np.ndarray  # (N,3) m/s^2
    omega_imu: np.ndarray  # (N,3) rad/s
    specific_force_imu: np.ndarray  # (N,3) m/s^2

    @property
    def q_world_imu_xyzw(self) -> np.ndarray:
        """Orientation as scipy quaternions (x, y, z, w), w >= 0."""
        q = Rotation.from_matrix(self.R_world_imu).as_quat()
        q[q[:, 3] < 0] *= -1
        return q


@dataclass(frozen=True)
class ImuRecording:
    """One simulated IMU stream.

    ``timestamps`` are the recorded stamps on the IMU clock (the true instants plus timestamp jitter, if
    any). ``gyro`` (rad/s) and ``accel`` (m/s², specific force) are in IMU axes.
    """

    timestamps: np.ndarray  # (N,) s
    gyro: np.ndarray  # (N,3)
    accel: np.ndarray  # (N,3)
    truth: ImuTruth
    params: ImuParams
    rate_hz: float
    T_cam_imu: np.ndarray  # (4,4)
    time_shift_s: float

    def __len__(self) -> int:
        return len(self.timestamps)


def sample_indices(t_start: float, t_end: float, rate_hz: float, time_shift_s: float) -> np.ndarray:
    """Integers k with camera-clock instant k/rate − shift in [t_start, t_end] (1e-9-sample tolerance)."""
    first = math.ceil((t_start + time_shift_s) * rate_hz - 1e-9)
    last = math.floor((t_end + time_shift_s) * rate_hz + 1e-9)
    return np.arange(first, last + 1, dtype=np.int64)


def _validate_motion(motion: MotionSource, t_start, t_end) -> tuple[float, float]:
    for name in ("t_start", "t_end", "evaluate"):
        if not hasattr(motion, name):
            raise ImuInputError(f"motion source has no {name!r} (see imu_synth.kinematics.MotionSource)")
    lo, hi = float(motion.t_start), float(motion.t_end)
    t0 = lo if t_start is None else float(t_start)
    t1 = hi if t_end is None else float(t_end)
    if not (math.isfinite(t0) and math.isfinite(t1) and t0 < t1):
        raise ImuInputError(f"IMU time span must have t_start < t_end, got [{t0}, {t1}]")
    if t0 < lo or t1 > hi:
        raise ImuInputError(f"IMU time span [{t0}, {t1}] s lies outside the trajectory's [{lo}, {hi}] s")
    return t0, t1


def simulate_imu(
    motion: MotionSource,
    t_cam_imu=None,
    rate_hz: float | None = None,
    params: "ImuParams | str" = "ideal",
    seed: "int | np.random.SeedSequence | NoiseStreams" = 0,
    time_shift_s: float = 0.0,
    t_start: float | None = None,
    t_end: float | None = None,
) -> ImuRecording:
    """Simulate an IMU rigidly attached to the camera that ``motion`` describes.

    motion: camera trajectory (:class:`imu_synth.kinematics.MotionSource`), camera clock.
    t_cam_imu: 4x4 mapping IMU-frame points into the camera frame (default identity).
    rate_hz: IMU rate (default: the parameters' ``update_rate``); noise is discretised at this rate.
    params: :class:`ImuParams`, a preset name or a path to a Kalibr imu.yaml.
    seed: int, numpy SeedSequence, or :class:`NoiseStreams`; the same seed gives the same recording.
    time_shift_s: Kalibr's timeshift_cam_imu (t_imu = t_cam + shift).
    t_start, t_end: camera-clock span to cover (default: the whole trajectory).
    """
    if not isinstance(params, ImuParams):
        params = load_imu_params(params)
    rate = params.update_rate if rate_hz is None else rate_hz
    if (
        isinstance(rate, bool)
        or not isinstance(rate, (int, float, np.floating, np.integer))
        or not (math.isfinite(rate) and rate > 0)
    ):
        raise ImuInputError(f"IMU rate must be a positive number of Hz, got {rate!r}")
    rate = float(rate)
    shift = float(time_shift_s)
    if not math.isfinite(shift):
        raise ImuInputError(f"IMU time shift must be finite, got {time_shift_s!r}")
    extrinsics = CameraImuExtrinsics.from_matrix(np.eye(4) if t_cam_imu is None else t_cam_imu)
    t0, t1 = _validate_motion(motion, t_start, t_end)
    streams = NoiseStreams.from_seed(seed)

    k = sample_indices(t0, t1, rate, shift)
    if len(k) == 0:
        raise ImuInputError(f"no IMU sample at {rate} Hz falls inside [{t0}, {t1}] s (shift {shift} s)")
    t_imu = k / rate
    # Rounding can put an end sample a hair outside the span; the motion is defined on it.
    t_cam = np.clip(t_imu - shift, t0, t1)

    n = len(k)
    gravity = np.array([0.0, 0.0, -params.extras.gravity])
    noise = NoiseProcess(params, 1.0 / rate, streams)
    R_wi, p_wi, v_wi = np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, 3))
    omega, force, gyro, accel = (np.empty((n, 3)) for _ in range(4))
    gyro_bias, accel_bias, stamps = np.empty((n, 3)), np.empty((n, 3)), np.empty(n)
    # Block by block, so the temporaries stay small; the draws do not depend on the block size.
    for lo in range(0, n, CHUNK):
        hi = min(lo + CHUNK, n)
        sample = motion.evaluate(t_cam[lo:hi])
        check_sample(sample, hi - lo)
        kin = imu_kinematics(sample, extrinsics, gravity)
        R_wi[lo:hi], p_wi[lo:hi], v_wi[lo:hi] = kin.R_world_imu, kin.p_world_imu, kin.v_world_imu
        omega[lo:hi], force[lo:hi] = kin.omega_imu, kin.specific_force_imu
        noisy = noise.apply(kin.omega_imu, kin.specific_force_imu)
        gyro[lo:hi], accel[lo:hi] = noisy.gyro, noisy.accel
        gyro_bias[lo:hi], accel_bias[lo:hi] = noisy.gyro_bias, noisy.accel_bias
        stamps[lo:hi] = t_imu[lo:hi] + noisy.stamp_offsets

    truth = ImuTruth(t_imu, t_cam, R_wi, p_wi, v_wi, gyro_bias, accel_bias, omega, force)
    return ImuRecording(
        timestamps=stamps,
        gyro=gyro,
        accel=accel,
        truth=truth,
        params=params,
        rate_hz=rate,
        T_cam_imu=extrinsics.matrix(),
        time_shift_s=shift,
    )
