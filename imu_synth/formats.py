"""IMU files, written and read here only: EuRoC imu0 csv, EuRoC ground-truth csv, Kalibr imu.yaml.

- ``imu0.csv`` — EuRoC/ASL ``mav0/imu0/data.csv``: int64 nanosecond stamps (IMU clock), gyro (rad/s) and
  accelerometer specific force (m/s²) in IMU axes (EuRoC's sensor frame S); header (one line in the file)::

    #timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],
    a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]

- ``imu0_gt.csv`` — EuRoC ``state_groundtruth_estimate0/data.csv`` columns: the IMU's true state at each
  sample's true instant (IMU clock), in the world frame of docs/design.md §3 (EuRoC's R): IMU-origin position
  (m), orientation IMU->world as a quaternion **w first** (EuRoC's order; in code quaternions are scipy's
  x, y, z, w), IMU-origin velocity (m/s), gyro bias (rad/s) and accelerometer bias (m/s²); header (one line)::

    #timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [],
    v_RS_R_x [m s^-1], ...

- ``imu0.yaml`` — the Kalibr imu.yaml of the parameters used (:mod:`imu_synth.params` owns that format;
  its reader and writer are re-exported here).

Seconds <-> nanoseconds conversion lives here (:func:`seconds_to_ns`): stamps are rounded to the nearest
nanosecond. Numbers are written with 17 significant digits, so a file reads back bit-exactly. Writes are
atomic (temporary name in the same folder, then rename).
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from visynth.base.io import atomic_write
from visynth.imu_synth.errors import ImuInputError
from visynth.imu_synth.params import read_imu_yaml, write_imu_yaml

__all__ = [
    "EUROC_IMU_HEADER",
    "EUROC_GROUNDTRUTH_HEADER",
    "EurocImu",
    "EurocGroundTruth",
    "seconds_to_ns",
    "ns_to_seconds",
    "write_euroc_imu_csv",
    "read_euroc_imu_csv",
    "write_euroc_groundtruth_csv",
    "read_euroc_groundtruth_csv",
    "write_recording",
    "read_imu_yaml",
    "write_imu_yaml",
]

EUROC_IMU_HEADER = (
    "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
    "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]"
)
EUROC_GROUNDTRUTH_HEADER = (
    "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], "
    "v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], "
    "b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], "
    "b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]"
)
_FLOAT = "%.17g"


def seconds_to_ns(t_s) -> np.ndarray:
    """Seconds (float64) to int64 nanoseconds, rounded to the nearest nanosecond."""
    return np.round(np.asarray(t_s, dtype=np.float64) * 1e9).astype(np.int64)


def ns_to_seconds(t_ns) -> np.ndarray:
    return np.asarray(t_ns, dtype=np.int64) / 1e9


@dataclass(frozen=True)
class EurocImu:
    timestamps_ns: np.ndarray  # (N,) int64, IMU clock
    gyro: np.ndarray  # (N,3) rad/s, IMU axes
    accel: np.ndarray  # (N,3) m/s^2, IMU axes

    @property
    def timestamps_s(self) -> np.ndarray:
        return ns_to_seconds(self.timestamps_ns)


@dataclass(frozen=True)
class EurocGroundTruth:
    timestamps_ns: np.ndarray  # (N,) int64
    p_world_imu: np.ndarray  # (N,3) m
    q_world_imu_xyzw: np.ndarray  # (N,4) scipy order, unit norm
    v_world_imu: np.ndarray  # (N,3) m/s
    gyro_bias: np.ndarray  # (N,3) rad/s
    accel_bias: np.ndarray  # (N,3) m/s^2

    @property
    def timestamps_s(self) -> np.ndarray:
        return ns_to_seconds(self.timestamps_ns)


def _write_table(path: Path, header: str, stamps_ns: np.ndarray, columns: np.ndarray) -> None:
    row_format = "%d" + ("," + _FLOAT) * columns.shape[1]
    buffer = io.StringIO()
    buffer.write(header + "\n")
    rows = zip(stamps_ns.tolist(), *columns.T.tolist())
    buffer.write("\n".join(row_format % row for row in rows))
    buffer.write("\n")
    atomic_write(path, buffer.getvalue())


def _columns(name: str, n: int, *arrays) -> np.ndarray:
    out = []
    for array in arrays:
        array = np.asarray(array, dtype=np.float64)
        if array.ndim != 2 or array.shape[0] != n:
            raise ValueError(f"{name}: every column block needs {n} rows, got shape {array.shape}")
        out.append(array)
    return np.hstack(out)


def write_euroc_imu_csv(path: str | os.PathLike, timestamps_s, gyro, accel) -> None:
    """EuRoC imu0 data.csv from stamps in seconds (IMU clock) and (N,3) gyro / accel."""
    stamps = seconds_to_ns(timestamps_s)
    _write_table(Path(path), EUROC_IMU_HEADER, stamps, _columns("imu csv", len(stamps), gyro, accel))


def write_euroc_groundtruth_csv(
    path: str | os.PathLike, timestamps_s, p_world_imu, q_world_imu_xyzw, v_world_imu, gyro_bias, accel_bias
) -> None:
    """EuRoC state_groundtruth_estimate0 data.csv; quaternions given x,y,z,w are written w first."""
    stamps = seconds_to_ns(timestamps_s)
    q = np.asarray(q_world_imu_xyzw, dtype=np.float64)
    q_wxyz = q[:, [3, 0, 1, 2]] if q.ndim == 2 and q.shape[1] == 4 else q
    columns = _columns("ground-truth csv", len(stamps), p_world_imu, q_wxyz, v_world_imu, gyro_bias, accel_bias)
    _write_table(Path(path), EUROC_GROUNDTRUTH_HEADER, stamps, columns)


def _read_table(path: str | os.PathLike, n_columns: int, what: str) -> tuple[np.ndarray, np.ndarray]:
    path = Path(path)
    try:
        with open(path, newline="") as handle:
            header = handle.readline()
            body = handle.read()
    except OSError as err:
        raise ImuInputError(f"{path}: cannot read the {what} ({err.strerror})") from None
    except UnicodeDecodeError:
        raise ImuInputError(f"{path}: not a text file; expected a {what}") from None
    header_fields = header.strip().split(",")
    if not header.startswith("#") or len(header_fields) != n_columns:
        raise ImuInputError(
            f"{path}: expected a {what} whose first line is a '#' header with {n_columns} columns, "
            f"got {header.strip()[:120]!r}"
        )
    lines = [line for line in body.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise ImuInputError(f"{path}: the {what} has a header but no data rows")
    if any(line.count(",") != n_columns - 1 for line in lines):
        bad = next(i for i, line in enumerate(lines) if line.count(",") != n_columns - 1)
        raise ImuInputError(
            f"{path}: corrupt {what}: data row {bad + 1} has {lines[bad].count(',') + 1} columns, expected {n_columns}"
        )
    try:
        # Stamps as integers from their text: through float64 a 1.4e18 ns stamp would lose its last digits.
        stamps = np.array([line.split(",", 1)[0].strip() for line in lines]).astype(np.int64)
        values = np.loadtxt(lines, delimiter=",", usecols=range(1, n_columns), dtype=np.float64, ndmin=2)
    except ValueError as err:
        raise ImuInputError(
            f"{path}: corrupt {what} ({err}); expected {n_columns} comma-separated numbers per row, "
            "an integer nanosecond timestamp first"
        ) from None
    if not np.all(np.isfinite(values)):
        raise ImuInputError(f"{path}: the {what} holds non-finite values (nan/inf)")
    # A stream's clock only moves forward: every reader (check, allan, export, vio) relies on it.
    steps = np.diff(stamps)
    if np.any(steps <= 0):
        row = int(np.argmax(steps <= 0)) + 2
        raise ImuInputError(
            f"{path}: the {what}'s timestamps must be strictly increasing; data row {row} "
            f"({stamps[row - 1]} ns) does not follow row {row - 1} ({stamps[row - 2]} ns)"
        )
    return stamps, values


def read_euroc_imu_csv(path: str | os.PathLike) -> EurocImu:
    stamps, values = _read_table(path, 7, "EuRoC imu0 csv")
    return EurocImu(stamps, values[:, 0:3].copy(), values[:, 3:6].copy())


def read_euroc_groundtruth_csv(path: str | os.PathLike) -> EurocGroundTruth:
    stamps, values = _read_table(path, 17, "EuRoC ground-truth csv")
    q_wxyz = values[:, 3:7]
    norms = np.linalg.norm(q_wxyz, axis=1)
    if np.any(np.abs(norms - 1.0) > 1e-3):
        row = int(np.argmax(np.abs(norms - 1.0)))
        raise ImuInputError(f"{path}: quaternion of data row {row + 1} has norm {norms[row]:.6g}, expected 1")
    q_xyzw = (q_wxyz / norms[:, None])[:, [1, 2, 3, 0]]
    return EurocGroundTruth(
        stamps, values[:, 0:3].copy(), q_xyzw, values[:, 7:10].copy(), values[:, 10:13].copy(), values[:, 13:16].copy()
    )


def write_recording(folder: str | os.PathLike, recording, stem: str = "imu0") -> dict[str, Path]:
    """``<stem>.csv``, ``<stem>_gt.csv`` and ``<stem>.yaml`` of an :class:`imu_synth.simulate.ImuRecording`.

    Measurements carry the recorded stamps; ground truth the true sampling instants (both IMU clock; they
    differ only under timestamp jitter).
    """
    folder = Path(folder)
    paths = {
        "imu": folder / f"{stem}.csv",
        "groundtruth": folder / f"{stem}_gt.csv",
        "params": folder / f"{stem}.yaml",
    }
    truth = recording.truth
    write_euroc_imu_csv(paths["imu"], recording.timestamps, recording.gyro, recording.accel)
    write_euroc_groundtruth_csv(
        paths["groundtruth"],
        truth.t_imu,
        truth.p_world_imu,
        truth.q_world_imu_xyzw,
        truth.v_world_imu,
        truth.gyro_bias,
        truth.accel_bias,
    )
    write_imu_yaml(paths["params"], recording.params)
    return paths
