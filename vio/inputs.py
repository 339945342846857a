"""What the VIO reads from a sequence: the IMU stream and its noise, the camera-IMU rig and clock, the
intrinsics and frame times (and, for ``--init gt`` and the report only, the ground truth).

Clocks follow Kalibr (``t_imu = t_cam + timeshift_cam_imu``); ``T_cam_imu`` maps IMU points into the camera.
The VIO's body frame is the IMU, its world z-up with gravity along -z.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import gtsam
import numpy as np
from scipy.spatial.transform import Rotation

from visynth.base.errors import InputError
from visynth.imu_synth.formats import read_euroc_groundtruth_csv, read_euroc_imu_csv, read_imu_yaml
from visynth.imu_synth.params import ImuParams
from visynth.sim.frames import invert_pose, make_pose
from visynth.sim.sequence.meta import read_meta
from visynth.sim.sequence.reader import SequenceImu
from visynth.vio.params import VioParams


@dataclass(frozen=True)
class ImuStream:
    """IMU samples on the IMU clock: t (N,) s, accel (N,3) m/s^2, gyro (N,3) rad/s, IMU axes."""

    t: np.ndarray
    accel: np.ndarray
    gyro: np.ndarray
    params: ImuParams

    def integrate(self, pim, t0: float, t1: float) -> None:
        """Add the motion over [t0, t1] (IMU clock) to ``pim`` (a GTSAM preintegration).

        GTSAM holds each measurement constant over its dt, so feeding raw samples gives an error of order dt on
        non-constant motion. Here the interval is cut at every sample and each piece gets the mean of the
        linearly interpolated measurements at its ends (the trapezoid rule, as VINS-Mono's midpoint
        integration), so the error falls to order dt^2 and the interval may start and end between samples.
        """
        if t1 <= t0:
            return
        inside = self.t[(self.t > t0) & (self.t < t1)]
        cuts = np.concatenate([[t0], inside, [t1]])
        acc = np.column_stack([np.interp(cuts, self.t, self.accel[:, i]) for i in range(3)])
        gyr = np.column_stack([np.interp(cuts, self.t, self.gyro[:, i]) for i in range(3)])
        acc_mid = 0.5 * (acc[1:] + acc[:-1])
        gyr_mid = 0.5 * (gyr[1:] + gyr[:-1])
        dts = np.diff(cuts)
        # GTSAM applies a step's acceleration in the attitude at the step's start; turning it by half the step's
        # rotation applies it in the attitude at the step's middle, which makes the velocity update second order
        # too (without it, the error on a turning, gravity-loaded IMU grows by about |f| |w| dt / 2 per second).
        acc_mid = Rotation.from_rotvec(gyr_mid * (0.5 * dts)[:, None]).apply(acc_mid)
        for a, w, dt in zip(acc_mid, gyr_mid, dts):
            if dt > 0:
                pim.integrateMeasurement(a, w, float(dt))

    def preintegration_params(self, p: VioParams) -> gtsam.PreintegrationCombinedParams:
        ip = self.params
        k = p.imu_noise_inflation
        acc = max(ip.accelerometer_noise_density * k, p.accel_noise_floor)
        gyr = max(ip.gyroscope_noise_density * k, p.gyro_noise_floor)
        acc_walk = max(ip.accelerometer_random_walk * k, p.accel_walk_floor)
        gyr_walk = max(ip.gyroscope_random_walk * k, p.gyro_walk_floor)
        params = gtsam.PreintegrationCombinedParams.MakeSharedU(ip.extras.gravity)  # z-up world
        # GTSAM takes continuous-time densities squared (Kalibr units squared).
        params.setAccelerometerCovariance(np.eye(3) * acc**2)
        params.setGyroscopeCovariance(np.eye(3) * gyr**2)
        params.setBiasAccCovariance(np.eye(3) * acc_walk**2)
        params.setBiasOmegaCovariance(np.eye(3) * gyr_walk**2)
        params.setIntegrationCovariance(np.eye(3) * 1e-8)
        return params


@dataclass(frozen=True)
class GroundTruth:
    """The true IMU state at the IMU samples (imu0_gt.csv) and the true camera poses at the frames."""

    t: np.ndarray  # IMU clock
    R_world_imu: np.ndarray
    p_world_imu: np.ndarray
    v_world_imu: np.ndarray
    gyro_bias: np.ndarray
    accel_bias: np.ndarray
    poses: np.ndarray  # T_world_cam at the frames

    def at(self, t_imu: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(T_world_imu, velocity, accel bias, gyro bias) at an IMU-clock time (nearest sample for rotation,
        linear interpolation for position and velocity)."""
        i = int(np.clip(np.searchsorted(self.t, t_imu), 1, len(self.t) - 1))
        a = (t_imu - self.t[i - 1]) / (self.t[i] - self.t[i - 1])
        j = i if a >= 0.5 else i - 1
        p = (1 - a) * self.p_world_imu[i - 1] + a * self.p_world_imu[i]
        v = (1 - a) * self.v_world_imu[i - 1] + a * self.v_world_imu[i]
        return make_pose(self.R_world_imu[j], p), v, self.accel_bias[j], self.gyro_bias[j]


@dataclass(frozen=True)
class VioInputs:
    root: Path
    K: np.ndarray
    size: tuple[int, int]  # (width, height)
    times: np.ndarray  # frame times, camera clock
    T_cam_imu: np.ndarray
    time_shift_s: float  # t_imu = t_cam + shift
    imu: ImuStream
    truth: GroundTruth | None

    @property
    def T_imu_cam(self) -> np.ndarray:
        return invert_pose(self.T_cam_imu)

    def imu_time(self, frame: int) -> float:
        return float(self.times[frame] + self.time_shift_s)


def load_inputs(
    seq_dir: str | Path, K: np.ndarray, times: np.ndarray, poses: np.ndarray | None, size: tuple[int, int]
) -> VioInputs:
    """The VIO's inputs from a sequence folder; bad or missing IMU data ends in one ``InputError``."""
    root = Path(seq_dir)
    meta = read_meta(root)
    if meta is None:
        raise InputError(f"{root}: no meta.json, so not a visynth sequence")
    if "imu" not in meta or not (root / "imu" / "imu0.csv").is_file():
        raise InputError(
            f"{root}: the sequence has no IMU (imu/imu0.csv); the vio source needs one: run "
            f"`visynth imu synth {root} --preset d435i` or generate with --imu"
        )
    raw = read_euroc_imu_csv(root / "imu" / "imu0.csv")
    params = read_imu_yaml(root / "imu" / "imu0.yaml")
    t = raw.timestamps_s
    if len(t) < 2 or np.any(np.diff(t) <= 0):
        raise InputError(
            f"{root / 'imu' / 'imu0.csv'}: IMU timestamps must be strictly increasing (at least 2 samples)"
        )
    fps = float(meta.get("fps", 1.0 / np.median(np.diff(times)) if len(times) > 1 else 1.0))
    imu_rate = (len(t) - 1) / (t[-1] - t[0])
    if imu_rate < fps * (1 - 1e-6):
        raise InputError(
            f"{root / 'imu' / 'imu0.csv'}: the IMU runs at {imu_rate:.4g} Hz, slower than the {fps:.4g} Hz "
            "frames; a VIO needs IMU samples between frames"
        )
    recorded = SequenceImu.from_meta(root, meta["imu"])  # the one place the rig is stored
    T_cam_imu, shift = recorded.T_cam_imu, recorded.timeshift_cam_imu
    t_imu = np.asarray(times, dtype=np.float64) + shift
    if t_imu[0] < t[0] - 1e-9 or t_imu[-1] > t[-1] + 1e-9:
        raise InputError(
            f"{root / 'imu' / 'imu0.csv'}: the IMU covers [{t[0]:.6f}, {t[-1]:.6f}] s but the frames need "
            f"[{t_imu[0]:.6f}, {t_imu[-1]:.6f}] s (IMU clock)"
        )
    truth = None
    gt_path = root / "imu" / "imu0_gt.csv"
    if gt_path.is_file() and poses is not None:
        gt = read_euroc_groundtruth_csv(gt_path)
        truth = GroundTruth(
            gt.timestamps_s,
            Rotation.from_quat(gt.q_world_imu_xyzw).as_matrix(),
            gt.p_world_imu,
            gt.v_world_imu,
            gt.gyro_bias,
            gt.accel_bias,
            np.asarray(poses),
        )
    return VioInputs(
        root,
        np.asarray(K, dtype=np.float64),
        size,
        np.asarray(times, dtype=np.float64),
        T_cam_imu,
        shift,
        ImuStream(t, raw.accel, raw.gyro, params),
        truth,
    )
