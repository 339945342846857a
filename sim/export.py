"""``visynth export SEQ --format F --out DIR``: a sequence in the layouts other tools read.

* ``euroc``  — the EuRoC/ASL folder ORB-SLAM3 reads: ``mav0/cam0/data/<ns>.png`` (8-bit grey, as EuRoC),
  ``cam0/data.csv``, ``cam0/sensor.yaml`` (T_BS = T_imu_cam: EuRoC's body frame is the IMU), ``imu0/data.csv``,
  ``imu0/sensor.yaml`` and ``state_groundtruth_estimate0/data.csv`` (IMU state, world z up).
* ``rosbag`` — a ROS1 bag (rosbags, ROS1 Noetic message definitions, so md5sums are the standard ones) with
  ``/cam0/image_raw`` (sensor_msgs/Image mono8) and ``/imu0`` (sensor_msgs/Imu): VINS-Mono and OpenVINS.
* ``kalibr`` — ``camchain-imucam.yaml`` (T_cam_imu, timeshift_cam_imu, pinhole intrinsics, zero radtan
  distortion, resolution, rostopic) and ``imu.yaml`` (the four noise values and update_rate).
* ``tum``    — the camera trajectory at the frame times, ``timestamp tx ty tz qx qy qz qw`` (T_world_cam).
* ``void``   — the VOID release layout with one sparse-depth set (``sim.sparse.void_export``).

Clocks: images carry camera-clock stamps and the IMU its own clock (t_imu = t_cam + timeshift_cam_imu), as
a real rig records them; a VIO system that estimates the time offset sees the one in meta.json. Stamps are
integer nanoseconds: round(t * 1e9) + ``time_offset_ns`` (default 0; some ROS tools want stamps > 0).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import yaml

from base.errors import InputError
from base.io import atomic_path
from sim.sequence import Sequence, image_path, load_sequence

FORMATS = ("euroc", "rosbag", "kalibr", "tum", "void")


def _ns(t_s: np.ndarray, offset_ns: int) -> np.ndarray:
    return np.rint(np.asarray(t_s, dtype=np.float64) * 1e9).astype(np.int64) + int(offset_ns)


def _needs_imu(seq: Sequence, fmt: str) -> dict:
    if "imu" not in seq.meta:
        raise InputError(f"{seq.root}: --format {fmt} needs an IMU stream; run `visynth imu synth {seq.root} --preset P`")
    return seq.meta["imu"]


def _grey(seq: Sequence, i: int) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(image_path(seq.root, i)), cv2.IMREAD_COLOR), cv2.COLOR_BGR2GRAY)


def _dump_yaml(path: Path, data: dict, header: str = "") -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(header + yaml.safe_dump(data, sort_keys=False, default_flow_style=None))


def _imu_table(seq: Sequence):
    from imu_synth.formats import read_euroc_imu_csv

    return read_euroc_imu_csv(seq.root / "imu" / "imu0.csv")


def _imu_params(seq: Sequence) -> dict:
    return yaml.safe_load((seq.root / "imu" / "imu0.yaml").read_text())


def export_euroc(seq: Sequence, out: Path, time_offset_ns: int = 0) -> None:
    imu = _needs_imu(seq, "euroc")
    mav = out / "mav0"
    cam = mav / "cam0"
    (cam / "data").mkdir(parents=True, exist_ok=True)
    stamps = _ns(seq.times, time_offset_ns)
    rows = ["#timestamp [ns],filename"]
    for i, ns in enumerate(stamps):
        cv2.imwrite(str(cam / "data" / f"{ns}.png"), _grey(seq, i))
        rows.append(f"{ns},{ns}.png")
    (cam / "data.csv").write_text("\n".join(rows) + "\n")
    c = seq.camera
    T_imu_cam = np.linalg.inv(np.asarray(imu["T_cam_imu"]))
    _dump_yaml(cam / "sensor.yaml", {
        "sensor_type": "camera", "comment": "visynth synthetic camera (T_BS: camera in the IMU body frame)",
        "T_BS": {"cols": 4, "rows": 4, "data": T_imu_cam.ravel().tolist()},
        "rate_hz": float(seq.fps), "resolution": [c.width, c.height], "camera_model": "pinhole",
        "intrinsics": [c.fx, c.fy, c.cx, c.cy], "distortion_model": "radial-tangential",
        "distortion_coefficients": [0.0, 0.0, 0.0, 0.0],
    }, "%YAML:1.0\n")
    (mav / "imu0").mkdir(parents=True, exist_ok=True)
    _shift_csv(seq.root / "imu" / "imu0.csv", mav / "imu0" / "data.csv", time_offset_ns)
    p = _imu_params(seq)
    _dump_yaml(mav / "imu0" / "sensor.yaml", {
        "sensor_type": "imu", "comment": f"visynth synthetic IMU, preset {imu['preset']}",
        "T_BS": {"cols": 4, "rows": 4, "data": np.eye(4).ravel().tolist()}, "rate_hz": float(imu["rate_hz"]),
        "gyroscope_noise_density": p["gyroscope_noise_density"], "gyroscope_random_walk": p["gyroscope_random_walk"],
        "accelerometer_noise_density": p["accelerometer_noise_density"],
        "accelerometer_random_walk": p["accelerometer_random_walk"],
    }, "%YAML:1.0\n")
    (mav / "state_groundtruth_estimate0").mkdir(parents=True, exist_ok=True)
    _shift_csv(seq.root / "imu" / "imu0_gt.csv", mav / "state_groundtruth_estimate0" / "data.csv", time_offset_ns)


def _shift_csv(src: Path, dst: Path, offset_ns: int) -> None:
    """Copy a EuRoC csv, adding offset_ns to its integer first column (exactly, as text -> int)."""
    if offset_ns == 0:
        shutil.copyfile(src, dst)
        return
    lines = src.read_text().splitlines()
    out = [lines[0]] + [f"{int(l.split(',', 1)[0]) + offset_ns},{l.split(',', 1)[1]}" for l in lines[1:] if l]
    dst.write_text("\n".join(out) + "\n")


def export_rosbag(seq: Sequence, out: Path, time_offset_ns: int = 0) -> Path:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    _needs_imu(seq, "rosbag")
    ts = get_typestore(Stores.ROS1_NOETIC)
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    Image, Imu = ts.types["sensor_msgs/msg/Image"], ts.types["sensor_msgs/msg/Imu"]
    Vector3, Quaternion = ts.types["geometry_msgs/msg/Vector3"], ts.types["geometry_msgs/msg/Quaternion"]
    out.mkdir(parents=True, exist_ok=True)
    bag = out / f"{seq.root.name}.bag"
    if bag.exists():
        bag.unlink()  # rosbag1.Writer refuses an existing file
    imu = _imu_table(seq)
    imu_ns = imu.timestamps_ns + int(time_offset_ns)
    cam_ns = _ns(seq.times, time_offset_ns)

    def stamp(ns: int):
        return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))

    unknown = np.zeros(9)
    no_orientation = np.array([-1.0] + [0.0] * 8)  # REP 145: orientation not estimated
    with atomic_path(bag) as tmp, Writer(tmp) as w:
        c_img = w.add_connection("/cam0/image_raw", Image.__msgtype__, typestore=ts)
        c_imu = w.add_connection("/imu0", Imu.__msgtype__, typestore=ts)
        events = sorted([(int(n), 0, i) for i, n in enumerate(cam_ns)] + [(int(n), 1, i) for i, n in enumerate(imu_ns)])
        for ns, kind, i in events:
            if kind == 0:
                g = _grey(seq, i)
                msg = Image(header=Header(seq=i, stamp=stamp(ns), frame_id="cam0"), height=g.shape[0], width=g.shape[1],
                            encoding="mono8", is_bigendian=0, step=g.shape[1], data=g.ravel())
                w.write(c_img, ns, ts.serialize_ros1(msg, Image.__msgtype__))
            else:
                msg = Imu(header=Header(seq=i, stamp=stamp(ns), frame_id="imu0"),
                          orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=no_orientation,
                          angular_velocity=Vector3(x=float(imu.gyro[i, 0]), y=float(imu.gyro[i, 1]), z=float(imu.gyro[i, 2])),
                          angular_velocity_covariance=unknown,
                          linear_acceleration=Vector3(x=float(imu.accel[i, 0]), y=float(imu.accel[i, 1]), z=float(imu.accel[i, 2])),
                          linear_acceleration_covariance=unknown)
                w.write(c_imu, ns, ts.serialize_ros1(msg, Imu.__msgtype__))
    return bag


def export_kalibr(seq: Sequence, out: Path) -> None:
    imu = _needs_imu(seq, "kalibr")
    c = seq.camera
    _dump_yaml(out / "camchain-imucam.yaml", {"cam0": {
        "T_cam_imu": np.asarray(imu["T_cam_imu"]).tolist(), "cam_overlaps": [], "camera_model": "pinhole",
        "distortion_coeffs": [0.0, 0.0, 0.0, 0.0], "distortion_model": "radtan",
        "intrinsics": [c.fx, c.fy, c.cx, c.cy], "resolution": [c.width, c.height], "rostopic": "/cam0/image_raw",
        "timeshift_cam_imu": float(imu["timeshift_cam_imu"]),
    }})
    p = _imu_params(seq)
    keys = ("accelerometer_noise_density", "accelerometer_random_walk", "gyroscope_noise_density", "gyroscope_random_walk")
    _dump_yaml(out / "imu.yaml", {**{k: p[k] for k in keys}, "rostopic": "/imu0", "update_rate": float(imu["rate_hz"])})


def export_tum(seq: Sequence, out: Path, time_offset_ns: int = 0) -> Path:
    from sim.formats.tum import write_tum

    out.mkdir(parents=True, exist_ok=True)
    path = out / "trajectory.tum"
    write_tum(path, seq.times + time_offset_ns * 1e-9, seq.poses)
    return path


def export(seq_dir: str | Path, fmt: str, out: str | Path, sparse: str | None = None, time_offset_ns: int = 0) -> Path:
    if fmt not in FORMATS:
        raise InputError(f"--format {fmt!r} is unknown; expected one of {', '.join(FORMATS)}")
    if time_offset_ns < 0:
        raise InputError("--time-offset-ns must be non-negative")
    seq = load_sequence(seq_dir)
    # Check what the format needs before anything is written, so bad input leaves no folder behind.
    if fmt in ("euroc", "rosbag", "kalibr"):
        _needs_imu(seq, fmt)
    if fmt == "void":
        if not sparse:
            raise InputError("--format void needs --sparse NAME (a sparse set made by `visynth sparsify`)")
        if sparse not in seq.meta.get("sparse", {}):
            raise InputError(f"{seq.root}: no sparse set {sparse!r}; known: {sorted(seq.meta.get('sparse', {}))}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if fmt == "euroc":
        export_euroc(seq, out, time_offset_ns)
    elif fmt == "rosbag":
        return export_rosbag(seq, out, time_offset_ns)
    elif fmt == "kalibr":
        export_kalibr(seq, out)
    elif fmt == "tum":
        return export_tum(seq, out, time_offset_ns)
    else:
        from sim.sparse.void_export import export_void

        export_void(seq, sparse, out)
    return out
