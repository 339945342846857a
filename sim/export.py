"""``visynth export SEQ --format F --out DIR``: a sequence in the layouts other tools read.

* ``euroc``  — the EuRoC/ASL folder ORB-SLAM3 reads: ``mav0/cam0/data/<ns>.png`` (8-bit grey, as EuRoC),
  ``cam0/data.csv``, ``cam0/sensor.yaml`` (T_BS = T_imu_cam: EuRoC's body frame is the IMU), ``imu0/data.csv``,
  ``imu0/sensor.yaml`` and ``state_groundtruth_estimate0/data.csv`` (IMU state, world z up).
* ``rosbag`` — a ROS1 bag (rosbags, ROS1 Noetic message definitions, so md5sums are the standard ones) with
  ``/cam0/image_raw`` (sensor_msgs/Image mono8) and ``/imu0`` (sensor_msgs/Imu): VINS-Mono and OpenVINS.
* ``kalibr``  — ``camchain-imucam.yaml`` (T_cam_imu, timeshift_cam_imu, pinhole intrinsics, zero radtan
  distortion, resolution, rostopic) and ``imu.yaml`` (the four noise values and update_rate), as Kalibr's
  ``kalibr_calibrate_imu_camera`` reads them (PyYAML).
* ``openvins`` — ``kalibr_imucam_chain.yaml`` and ``kalibr_imu_chain.yaml``, the two files OpenVINS's
  ``estimator_config.yaml`` names (``relative_config_imucam`` / ``relative_config_imu``), written for
  ``cv::FileStorage``, which OpenVINS reads them with: a ``%YAML:1.0`` first line, block style with indented
  sequences, ``cam0: T_imu_cam`` (camera to IMU) and the noise under ``imu0:`` with the IMU intrinsics
  OpenVINS requires (identity Tw, Ta, R_IMUtoACC, R_IMUtoGYRO; zero Tg).
* ``tum``    — the camera trajectory at the frame times, ``timestamp tx ty tz qx qy qz qw`` (T_world_cam),
  and beside it every VIO run's estimate (``vio/<name>/trajectory.tum`` -> ``vio_<name>.tum``), so
  ``evo_ape tum trajectory.tum vio_<name>.tum -a`` compares them.
* ``void``   — the VOID release layout with one sparse-depth set (``sim.sparse.void_export``); SEQ may be a
  dataset build's folder, which exports every complete sequence in its build split.

Clocks: images carry camera-clock stamps and the IMU its own clock (t_imu = t_cam + timeshift_cam_imu), as
a real rig records them; a VIO system that estimates the time offset sees the one in meta.json. Stamps are
integer nanoseconds: round(t * 1e9) + ``time_offset_ns``, by default a fixed epoch
(:data:`sim.formats.stamps.EPOCH_OFFSET_NS`) so no stamp is ROS's "unset" zero and image names have one
width of 19 digits (``sim.formats.stamps`` owns the names).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml
from tqdm import tqdm

from visynth.base.errors import InputError
from visynth.base.io import atomic_entries, atomic_path, atomic_write, claim_output
from visynth.base.registry import Registry
from visynth.imu_synth.formats import read_euroc_imu_csv
from visynth.imu_synth.params import read_imu_yaml
from visynth.sim.dataset.manifest import manifest_path
from visynth.sim.formats.ros2 import export_ros2
from visynth.sim.formats.stamps import EPOCH_OFFSET_NS, check_offset, euroc_name, stamps_ns
from visynth.sim.formats.tartanair import export_tartanair
from visynth.sim.formats.tum import read_tum, write_tum
from visynth.sim.sequence.codec import read_image_file, write_png
from visynth.sim.sequence.layout import image_path
from visynth.sim.sequence.reader import Sequence, SequenceImu, load_sequence
from visynth.sim.sparse.void_export import ListRule, export_void, export_void_dataset

IMU_NOISE_KEYS = (
    "accelerometer_noise_density",
    "accelerometer_random_walk",
    "gyroscope_noise_density",
    "gyroscope_random_walk",
)


def _needs_imu(seq: Sequence, fmt: str) -> SequenceImu:
    return seq.require_imu(f"--format {fmt}")


def _grey(seq: Sequence, i: int) -> np.ndarray:
    image = read_image_file(image_path(seq.root, i), "an 8-bit RGB PNG frame")
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise InputError(f"{image_path(seq.root, i)}: expected an 8-bit RGB PNG frame, got {image.dtype} {image.shape}")
    return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)


class _BlockDumper(yaml.SafeDumper):
    """Block mappings with *indented* block sequences, lists of numbers in flow style: PyYAML's default puts a
    sequence's "- " at its key's column and writes repeated values as &anchors, both of which OpenCV's
    FileStorage (OpenVINS, ORB-SLAM3) rejects."""

    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)

    def ignore_aliases(self, data):
        return True


def _dump_yaml(path: Path, data: dict, header: str = "") -> None:
    atomic_write(path, header + yaml.dump(data, Dumper=_BlockDumper, sort_keys=False, default_flow_style=None))


def _imu_table(seq: Sequence):
    return read_euroc_imu_csv(seq.root / "imu" / "imu0.csv")


def _imu_params(seq: Sequence) -> dict:
    return read_imu_yaml(seq.root / "imu" / "imu0.yaml").to_mapping()  # checked: every noise key is there


def export_euroc(seq: Sequence, out: Path, time_offset_ns: int = EPOCH_OFFSET_NS) -> None:
    imu = _needs_imu(seq, "euroc")
    mav = out / "mav0"
    cam = mav / "cam0"
    (cam / "data").mkdir(parents=True, exist_ok=True)
    stamps = stamps_ns(seq.times, time_offset_ns)
    rows = ["#timestamp [ns],filename"]
    for i, ns in enumerate(tqdm(stamps, desc="euroc export", unit="frame", disable=None)):  # None: a terminal only
        # The stamp column is the file's stem, padded alike: a loader that builds data/<stamp>.png finds it
        # whatever --time-offset-ns is (int() reads the leading zeros back).
        name = euroc_name(ns)
        write_png(cam / "data" / f"{name}.png", _grey(seq, i))
        rows.append(f"{name},{name}.png")
    atomic_write(cam / "data.csv", "\n".join(rows) + "\n")
    c = seq.camera
    T_imu_cam = np.linalg.inv(imu.T_cam_imu)
    _dump_yaml(
        cam / "sensor.yaml",
        {
            "sensor_type": "camera",
            "comment": "visynth synthetic camera (T_BS: camera in the IMU body frame)",
            "T_BS": {"cols": 4, "rows": 4, "data": T_imu_cam.ravel().tolist()},
            "rate_hz": float(seq.fps),
            "resolution": [c.width, c.height],
            "camera_model": "pinhole",
            "intrinsics": [c.fx, c.fy, c.cx, c.cy],
            "distortion_model": "radial-tangential",
            "distortion_coefficients": [0.0, 0.0, 0.0, 0.0],
        },
        "%YAML:1.0\n",
    )
    _shift_csv(seq.root / "imu" / "imu0.csv", mav / "imu0" / "data.csv", time_offset_ns)
    # kalibr_bagcreater --folder DIR/mav0 takes IMU rows only from files named imu*.csv (its os.walk matches
    # the name, so imu0/data.csv is never read); the same rows under that name give it /imu0.
    _shift_csv(seq.root / "imu" / "imu0.csv", mav / "imu0.csv", time_offset_ns)
    p = _imu_params(seq)
    _dump_yaml(
        mav / "imu0" / "sensor.yaml",
        {
            "sensor_type": "imu",
            "comment": f"visynth synthetic IMU, preset {imu.preset}",
            "T_BS": {"cols": 4, "rows": 4, "data": np.eye(4).ravel().tolist()},
            "rate_hz": imu.rate_hz,
            **{
                k: p[k]
                for k in (
                    "gyroscope_noise_density",
                    "gyroscope_random_walk",
                    "accelerometer_noise_density",
                    "accelerometer_random_walk",
                )
            },
        },
        "%YAML:1.0\n",
    )
    _shift_csv(seq.root / "imu" / "imu0_gt.csv", mav / "state_groundtruth_estimate0" / "data.csv", time_offset_ns)


def _shift_csv(src: Path, dst: Path, offset_ns: int) -> None:
    """Copy a EuRoC csv, adding offset_ns to its integer first column (exactly, as text -> int), written in the
    image names' fixed width so every stamp column of the export sorts as a string too."""
    lines = src.read_text().splitlines()
    rows = [line.split(",", 1) for line in lines[1:] if line]
    out = [lines[0]] + [f"{euroc_name(int(stamp) + offset_ns)},{rest}" for stamp, rest in rows]
    atomic_write(dst, "\n".join(out) + "\n")


def export_rosbag(seq: Sequence, out: Path, time_offset_ns: int = EPOCH_OFFSET_NS) -> Path:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    _needs_imu(seq, "rosbag")
    ts = get_typestore(Stores.ROS1_NOETIC)
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    Image, Imu = ts.types["sensor_msgs/msg/Image"], ts.types["sensor_msgs/msg/Imu"]
    Vector3, Quaternion = ts.types["geometry_msgs/msg/Vector3"], ts.types["geometry_msgs/msg/Quaternion"]
    out.mkdir(parents=True, exist_ok=True)
    bag = out / f"{seq.root.name}.bag"
    imu = _imu_table(seq)
    imu_ns = imu.timestamps_ns + int(time_offset_ns)
    cam_ns = stamps_ns(seq.times, time_offset_ns)

    def stamp(ns: int):
        return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))

    unknown = np.zeros(9)
    no_orientation = np.array([-1.0] + [0.0] * 8)  # REP 145: orientation not estimated
    with atomic_path(bag) as tmp, Writer(tmp) as w:
        c_img = w.add_connection("/cam0/image_raw", Image.__msgtype__, typestore=ts)
        c_imu = w.add_connection("/imu0", Imu.__msgtype__, typestore=ts)
        events = sorted([(int(n), 0, i) for i, n in enumerate(cam_ns)] + [(int(n), 1, i) for i, n in enumerate(imu_ns)])
        for ns, kind, i in tqdm(events, desc="rosbag export", unit="msg", disable=None):
            if kind == 0:
                g = _grey(seq, i)
                msg = Image(
                    header=Header(seq=i, stamp=stamp(ns), frame_id="cam0"),
                    height=g.shape[0],
                    width=g.shape[1],
                    encoding="mono8",
                    is_bigendian=0,
                    step=g.shape[1],
                    data=g.ravel(),
                )
                w.write(c_img, ns, ts.serialize_ros1(msg, Image.__msgtype__))
            else:
                gyro, accel = imu.gyro[i].tolist(), imu.accel[i].tolist()
                msg = Imu(
                    header=Header(seq=i, stamp=stamp(ns), frame_id="imu0"),
                    orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
                    orientation_covariance=no_orientation,
                    angular_velocity=Vector3(x=gyro[0], y=gyro[1], z=gyro[2]),
                    angular_velocity_covariance=unknown,
                    linear_acceleration=Vector3(x=accel[0], y=accel[1], z=accel[2]),
                    linear_acceleration_covariance=unknown,
                )
                w.write(c_imu, ns, ts.serialize_ros1(msg, Imu.__msgtype__))
    return bag


def _cam0(seq: Sequence, imu: SequenceImu, transform: dict) -> dict:
    """Kalibr's ``cam0`` entry of a camera-IMU chain; ``transform`` names the extrinsic the reader wants."""
    c = seq.camera
    return {
        **transform,
        "cam_overlaps": [],
        "camera_model": "pinhole",
        "distortion_coeffs": [0.0, 0.0, 0.0, 0.0],
        "distortion_model": "radtan",
        "intrinsics": [c.fx, c.fy, c.cx, c.cy],
        "resolution": [c.width, c.height],
        "rostopic": "/cam0/image_raw",
        "timeshift_cam_imu": imu.timeshift_cam_imu,
    }


def export_kalibr(seq: Sequence, out: Path) -> None:
    imu = _needs_imu(seq, "kalibr")
    _dump_yaml(
        out / "camchain-imucam.yaml",
        {"cam0": _cam0(seq, imu, {"T_cam_imu": imu.T_cam_imu.tolist()})},
    )
    p = _imu_params(seq)
    _dump_yaml(
        out / "imu.yaml",
        {**{k: p[k] for k in IMU_NOISE_KEYS}, "rostopic": "/imu0", "update_rate": imu.rate_hz},
    )


def export_openvins(seq: Sequence, out: Path) -> None:
    """The Kalibr chain files in the form OpenVINS parses (VioManagerOptions: ``cam0/T_imu_cam``,
    ``cam0/timeshift_cam_imu``, ``imu0/<noise>``, ``imu0/{Tw,Ta,R_IMUtoACC,R_IMUtoGYRO,Tg}``)."""
    imu = _needs_imu(seq, "openvins")
    eye3 = np.eye(3).tolist()
    T_imu_cam = np.linalg.inv(imu.T_cam_imu).tolist()  # camera -> IMU, what OpenVINS reads
    _dump_yaml(out / "kalibr_imucam_chain.yaml", {"cam0": _cam0(seq, imu, {"T_imu_cam": T_imu_cam})}, "%YAML:1.0\n")
    p = _imu_params(seq)
    _dump_yaml(
        out / "kalibr_imu_chain.yaml",
        {
            "imu0": {
                "T_i_b": np.eye(4).tolist(),
                **{k: float(p[k]) for k in IMU_NOISE_KEYS},
                "rostopic": "/imu0",
                "time_offset": 0.0,
                "update_rate": imu.rate_hz,
                "model": "kalibr",
                "Tw": eye3,
                "R_IMUtoGYRO": eye3,
                "Ta": eye3,
                "R_IMUtoACC": eye3,
                "Tg": np.zeros((3, 3)).tolist(),
            }
        },
        "%YAML:1.0\n",
    )


def export_tum(seq: Sequence, out: Path, time_offset_ns: int = EPOCH_OFFSET_NS) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    path = out / "trajectory.tum"
    write_tum(path, seq.times, seq.poses, stamps_ns=stamps_ns(seq.times, time_offset_ns))
    for estimate in sorted((seq.root / "vio").glob("*/trajectory.tum")):  # the VIO runs, on the same clock
        times, poses = read_tum(estimate)
        write_tum(out / f"vio_{estimate.parent.name}.tum", times, poses, stamps_ns=stamps_ns(times, time_offset_ns))
    return path


def _check_stamps(seq: Sequence, fmt: ExportFormat, time_offset_ns: int) -> None:
    first = int(stamps_ns(seq.times[:1], time_offset_ns)[0])
    if fmt.imu_clock:  # these carry the IMU clock too, which may start before the camera's
        first = min(first, int(_imu_table(seq).timestamps_ns[0]) + time_offset_ns)
    check_offset(first, time_offset_ns)


@dataclass(frozen=True)
class ExportOptions:
    """What the command line gives every writer (each reads the fields its format uses)."""

    sparse: str | None = None
    time_offset_ns: int = EPOCH_OFFSET_NS
    split: str | None = None
    void_rule: ListRule = ListRule()
    storage: str = "mcap"  # ros2


@dataclass(frozen=True)
class ExportFormat:
    """One ``--format``: ``write(seq, out, options)`` returns the main file or folder written."""

    write: Callable[[Sequence, Path, ExportOptions], Path]
    needs_imu: bool = False
    stamped: bool = True  # its files carry exported stamps (checked against the 1 s floor first)
    imu_clock: bool = False  # ... including the IMU's, which may start before the camera's
    needs_sparse: bool = False


def _write_euroc(seq: Sequence, out: Path, o: ExportOptions) -> Path:
    export_euroc(seq, out, o.time_offset_ns)
    return out


def _write_kalibr(seq: Sequence, out: Path, o: ExportOptions) -> Path:
    export_kalibr(seq, out)
    return out


def _write_openvins(seq: Sequence, out: Path, o: ExportOptions) -> Path:
    export_openvins(seq, out)
    return out


def _write_void(seq: Sequence, out: Path, o: ExportOptions) -> Path:
    return export_void(seq, o.sparse, out, o.split, o.time_offset_ns, o.void_rule)


def _write_ros2(seq: Sequence, out: Path, o: ExportOptions) -> Path:
    return export_ros2(seq, out, o.time_offset_ns, o.storage)


def _write_tartanair(seq: Sequence, out: Path, o: ExportOptions) -> Path:
    return export_tartanair(seq, out)


FORMATS: Registry[ExportFormat] = Registry(
    "export format",
    {
        "euroc": ExportFormat(_write_euroc, needs_imu=True, imu_clock=True),
        "rosbag": ExportFormat(lambda s, out, o: export_rosbag(s, out, o.time_offset_ns), True, imu_clock=True),
        "ros2": ExportFormat(_write_ros2, needs_imu=True, imu_clock=True),
        "kalibr": ExportFormat(_write_kalibr, needs_imu=True, stamped=False),
        "openvins": ExportFormat(_write_openvins, needs_imu=True, stamped=False),
        "tum": ExportFormat(lambda s, out, o: export_tum(s, out, o.time_offset_ns)),
        "void": ExportFormat(_write_void, needs_sparse=True),
        "tartanair": ExportFormat(_write_tartanair, stamped=False),
    },
)
ROS2_STORAGES = ("mcap", "sqlite3")


def export(
    seq_dir: str | Path,
    fmt: str,
    out: str | Path,
    sparse: str | None = None,
    time_offset_ns: int = EPOCH_OFFSET_NS,
    split: str | None = None,
    void_rule: ListRule = ListRule(),
    storage: str = "mcap",
) -> Path:
    """Write SEQ (for ``void`` also a dataset build's folder) in format ``fmt`` under ``out``; returns the
    main file or folder written."""
    spec = FORMATS.get(fmt)
    if split is not None and fmt != "void":
        raise InputError(f"--split is for --format void only (got --format {fmt})")
    if split is not None and not re.fullmatch(r"[A-Za-z0-9_]+", split):
        raise InputError(f"--split {split!r}: expected a name of letters, digits and '_' (it prefixes list files)")
    if spec.needs_sparse and not sparse:
        raise InputError(f"--format {fmt} needs --sparse NAME (a sparse set made by `visynth sparsify`)")
    if storage not in ROS2_STORAGES:
        raise InputError(f"--storage {storage!r} is unknown; expected one of {', '.join(ROS2_STORAGES)}")

    if manifest_path(Path(seq_dir)).is_file():
        if fmt != "void":
            raise InputError(
                f"{seq_dir} is a dataset build; --format {fmt} exports one sequence "
                "(DIR/<split>/<scene>/<sequence>); only --format void takes a whole dataset"
            )
        if split is not None:
            raise InputError("--split does not apply to a dataset build: each sequence keeps its build split")

        return export_void_dataset(seq_dir, sparse, claim_output(out, "--out"), time_offset_ns, void_rule)
    seq = load_sequence(seq_dir)
    # Check what the format needs before anything is written, so bad input leaves no folder behind.
    if spec.needs_imu:
        _needs_imu(seq, fmt)
    if spec.needs_sparse and sparse not in seq.meta.get("sparse", {}):
        raise InputError(f"{seq.root}: no sparse set {sparse!r}; known: {sorted(seq.meta.get('sparse', {}))}")
    if spec.stamped:
        _check_stamps(seq, spec, time_offset_ns)
    out = claim_output(out, "--out")
    options = ExportOptions(sparse, time_offset_ns, split, void_rule, storage)
    if fmt == "void":  # (each sequence folder and list file is written atomically; the lists merge with out's)
        return spec.write(seq, out, options)
    # Everything is written beside out and moved in when complete: a failed export leaves no file under
    # its final name (a truncated frame is found after the frames before it were written).
    with atomic_entries(out) as tmp:
        written = spec.write(seq, tmp, options)
    return out / written.relative_to(tmp)
