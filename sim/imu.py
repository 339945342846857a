"""The IMU inside a sequence: ``imu/imu0.csv``, ``imu/imu0_gt.csv``, ``imu/imu0.yaml`` and meta.json's
``imu`` entry, simulated by ``imu_synth`` from the sequence's own trajectory (so it can be re-simulated at
any rate or noise without rendering again).

Extrinsics follow Kalibr: ``T_cam_imu`` maps IMU-frame points into the camera frame, and the IMU clock is
``t_imu = t_cam + time_shift``. The default extrinsics are an illustrative rig (the IMU 3 cm to the
camera's left and 1 cm behind it, axes rotated 90 degrees about the optical axis, like many boards), so that
lever-arm and rotation handling are always exercised; set ``t_cam_imu`` for a real rig.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from visynth.base.errors import InputError
from visynth.base.io import remove_temp_files
from visynth.base.seeding import seed_sequence
from visynth.imu_synth.check import ImuStates, preintegration_errors
from visynth.imu_synth.errors import ImuInputError
from visynth.imu_synth.formats import read_euroc_groundtruth_csv, read_euroc_imu_csv, write_recording
from visynth.imu_synth.params import load_imu_params
from visynth.imu_synth.simulate import simulate_imu
from visynth.sim.frames import make_pose
from visynth.sim.sequence.meta import check_meta, read_meta, update_meta
from visynth.sim.sequence.reader import load_sequence
from visynth.sim.trajectory import SplineTrajectory

DEFAULT_T_CAM_IMU = make_pose(Rotation.from_euler("z", 90, degrees=True).as_matrix(), np.array([-0.03, 0.0, -0.01]))


def parse_t_cam_imu(value) -> np.ndarray:
    """A 4x4 (or 16 numbers), or 7 numbers ``tx ty tz qx qy qz qw``; None -> the default rig."""
    if value is None:
        return DEFAULT_T_CAM_IMU.copy()
    a = np.asarray(value, dtype=np.float64).ravel()
    if a.size == 7:
        return make_pose(Rotation.from_quat(a[3:]).as_matrix(), a[:3])
    if a.size == 16:
        T = a.reshape(4, 4)
        R = T[:3, :3]
        if not (
            np.allclose(R @ R.T, np.eye(3), atol=1e-6)
            and np.isclose(np.linalg.det(R), 1.0, atol=1e-6)
            and np.allclose(T[3], [0, 0, 0, 1])
        ):
            raise InputError("t_cam_imu must be a rigid transform (orthonormal rotation, last row 0 0 0 1)")
        return T
    raise InputError(f"t_cam_imu must be 16 numbers (4x4) or 7 (tx ty tz qx qy qz qw), got {a.size}")


def synthesize(
    seq_dir: str | Path,
    preset: str,
    rate_hz: float | None = None,
    seed: int | None = None,
    t_cam_imu=None,
    time_shift_s: float = 0.0,
) -> dict:
    """(Re)write the IMU files of a sequence from its trajectory; returns the meta entry it recorded."""
    seq_dir = Path(seq_dir)
    if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool) or seed < 0):
        raise ImuInputError(f"--seed must be a non-negative integer, got {seed!r}")
    meta = read_meta(seq_dir)
    if meta is None:
        raise InputError(f"{seq_dir}: no meta.json, so not a visynth sequence")
    check_meta({k: v for k, v in meta.items() if k != "imu"}, seq_dir)  # (the IMU entry is what is made now)
    traj_path = seq_dir / "trajectory.json"
    if not traj_path.is_file():
        raise InputError(f"{seq_dir}: the sequence has no trajectory.json, so its IMU cannot be simulated")
    traj = SplineTrajectory.load(traj_path)
    params = load_imu_params(preset)
    rate = float(rate_hz) if rate_hz is not None else float(params.update_rate)
    fps = float(meta["fps"])
    if not rate >= fps:
        raise ImuInputError(
            f"IMU rate {rate:g} Hz is below the frame rate {fps:g} Hz; an IMU samples faster than the camera"
        )
    T = parse_t_cam_imu(t_cam_imu)
    root_seed = int(meta["config"]["seed"]) if seed is None else int(seed)
    recording = simulate_imu(traj, T, rate, params, seed_sequence(root_seed, "imu"), float(time_shift_s))
    (seq_dir / "imu").mkdir(exist_ok=True)
    remove_temp_files(seq_dir / "imu")  # an interrupted synthesis's
    write_recording(seq_dir / "imu", recording)
    entry = {
        "preset": str(preset),
        "rate_hz": rate,
        "samples": len(recording),
        "seed": root_seed,
        "T_cam_imu": T.tolist(),
        "timeshift_cam_imu": float(time_shift_s),
        "files": {"measurements": "imu/imu0.csv", "ground_truth": "imu/imu0_gt.csv", "parameters": "imu/imu0.yaml"},
        "frames": (
            "IMU axes; ground truth: IMU origin and orientation in the z-up world; IMU clock t_imu = t_cam + shift"
        ),
    }
    # T_cam_imu and the time shift live in the imu entry only (Sequence.imu reads them); earlier sequences also
    # kept copies at the top level, which a re-synthesis drops so that no stale copy survives.
    update_meta(seq_dir, _drop_top_level_rig, imu=entry)
    return entry


def _drop_top_level_rig(meta: dict) -> None:
    for key in ("T_cam_imu", "timeshift_cam_imu"):
        meta.pop(key, None)


def check(seq_dir: str | Path):
    """Preintegrate the recorded IMU between consecutive frames with GTSAM; errors against ground truth."""
    seq = load_sequence(seq_dir)
    recorded = seq.require_imu("`visynth imu check`")
    imu = read_euroc_imu_csv(recorded.measurements)
    gt = read_euroc_groundtruth_csv(recorded.ground_truth)
    params = recorded.params()
    states = ImuStates.from_quaternions(
        gt.q_world_imu_xyzw, gt.p_world_imu, gt.v_world_imu, gt.gyro_bias, gt.accel_bias
    )
    shift = recorded.timeshift_cam_imu
    t = seq.times + shift
    t = t[(t >= gt.timestamps_s[0]) & (t <= gt.timestamps_s[-1])]
    return preintegration_errors(
        gt.timestamps_s, imu.gyro, imu.accel, states, t[:-1], t[1:], gravity=params.extras.gravity
    )
