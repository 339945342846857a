"""EuRoC imu0 / ground-truth csv files: exact headers, round trips, corrupt files."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from visynth.imu_synth import ImuInputError, simulate_imu
from visynth.imu_synth.formats import (
    EUROC_GROUNDTRUTH_HEADER,
    EUROC_IMU_HEADER,
    read_euroc_groundtruth_csv,
    read_euroc_imu_csv,
    read_imu_yaml,
    seconds_to_ns,
    write_euroc_groundtruth_csv,
    write_euroc_imu_csv,
    write_recording,
)
from visynth.imu_synth.kinematics import MotionSample as Sample

# The headers of EuRoC's own files (mav0/imu0/data.csv, mav0/state_groundtruth_estimate0/data.csv).
IMU_HEADER = (
    "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
    "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]"
)
GT_HEADER = (
    "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], "
    "v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], b_w_RS_S_x [rad s^-1], "
    "b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], "
    "b_a_RS_S_z [m s^-2]"
)


def _stream(n=50, seed=0):
    rng = np.random.default_rng(seed)
    t = 1403636579.763555584 - 1403636579 + np.arange(n) / 200.0  # a sub-second start, 200 Hz
    return t, rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) * 9.8


def test_headers_are_euroc_exactly():
    assert EUROC_IMU_HEADER == IMU_HEADER
    assert EUROC_GROUNDTRUTH_HEADER == GT_HEADER


def test_imu_csv_round_trip_is_exact(tmp_path):
    t, gyro, accel = _stream()
    path = tmp_path / "imu0.csv"
    write_euroc_imu_csv(path, t, gyro, accel)
    lines = path.read_text().splitlines()
    assert lines[0] == IMU_HEADER and len(lines) == len(t) + 1
    first = lines[1].split(",")
    assert first[0] == str(seconds_to_ns(t[0])) and first[0].isdigit()  # int64 ns, no decimal point
    back = read_euroc_imu_csv(path)
    assert back.timestamps_ns.dtype == np.int64
    np.testing.assert_array_equal(back.timestamps_ns, seconds_to_ns(t))
    np.testing.assert_array_equal(back.gyro, gyro)
    np.testing.assert_array_equal(back.accel, accel)
    assert not list(tmp_path.glob(".*tmp"))  # atomic write left no temporary behind


def test_ns_conversion_is_exact_for_large_stamps(tmp_path):
    # EuRoC stamps are ~1.4e18 ns: they must survive as integers, not float64.
    path = tmp_path / "imu0.csv"
    path.write_text(IMU_HEADER + "\n1403636579763555584,0.1,0.2,0.3,1,2,3\n1403636579768555520,0.1,0.2,0.3,1,2,3\n")
    back = read_euroc_imu_csv(path)
    assert back.timestamps_ns.tolist() == [1403636579763555584, 1403636579768555520]


def test_groundtruth_csv_round_trip_and_w_first(tmp_path):
    n = 20
    rng = np.random.default_rng(1)
    t = np.arange(n) / 400.0
    q = Rotation.random(n, random_state=2).as_quat()
    p, v, bg, ba = (rng.normal(size=(n, 3)) for _ in range(4))
    path = tmp_path / "gt.csv"
    write_euroc_groundtruth_csv(path, t, p, q, v, bg, ba)
    lines = path.read_text().splitlines()
    assert lines[0] == GT_HEADER
    row = np.array(lines[1].split(",")[1:], dtype=float)
    np.testing.assert_array_equal(row[3:7], q[0, [3, 0, 1, 2]])  # w first in the file
    back = read_euroc_groundtruth_csv(path)
    np.testing.assert_array_equal(back.timestamps_ns, seconds_to_ns(t))
    np.testing.assert_allclose(back.q_world_imu_xyzw, q, rtol=0, atol=1e-15)
    for got, want in ((back.p_world_imu, p), (back.v_world_imu, v), (back.gyro_bias, bg), (back.accel_bias, ba)):
        np.testing.assert_array_equal(got, want)


def test_write_recording_files_match_the_recording(tmp_path):
    class Spin:
        t_start, t_end = 0.0, 0.5

        def evaluate(self, t):
            n = len(t)
            R = Rotation.from_rotvec(np.outer(t, [0.0, 0.0, 0.5])).as_matrix()
            zeros = np.zeros((n, 3))
            return Sample(t, R, zeros, zeros, zeros, np.tile([0.0, 0.0, 0.5], (n, 1)), zeros)

    rec = simulate_imu(Spin(), rate_hz=200.0, params="euroc", seed=4)
    paths = write_recording(tmp_path / "imu", rec)
    imu = read_euroc_imu_csv(paths["imu"])
    gt = read_euroc_groundtruth_csv(paths["groundtruth"])
    params = read_imu_yaml(paths["params"])
    np.testing.assert_array_equal(imu.gyro, rec.gyro)
    np.testing.assert_array_equal(imu.timestamps_ns, seconds_to_ns(rec.timestamps))
    np.testing.assert_array_equal(gt.gyro_bias, rec.truth.gyro_bias)
    np.testing.assert_allclose(Rotation.from_quat(gt.q_world_imu_xyzw).as_matrix(), rec.truth.R_world_imu, atol=1e-15)
    assert params.to_mapping() == rec.params.to_mapping()


@pytest.mark.parametrize(
    "content, match",
    [
        ("", "header"),
        (IMU_HEADER + "\n", "no data rows"),
        ("1403636579763555584,0.1,0.2,0.3,1,2,3\n", "header"),  # header missing
        (GT_HEADER + "\n", "header"),  # a ground-truth file passed as imu0.csv
        (IMU_HEADER + "\n1,0.1,0.2,0.3,1,2,3\n2,0.1,0.2\n", "row 2 has 3 columns"),  # truncated write
        (IMU_HEADER + "\n1,0.1,0.2,0.3,1,2,3\n2,0.1,abc,0.3,1,2,3\n", "corrupt"),
        (IMU_HEADER + "\n1.5,0.1,0.2,0.3,1,2,3\n", "corrupt"),  # stamps must be integer ns
        (IMU_HEADER + "\n1,0.1,nan,0.3,1,2,3\n", "non-finite"),
    ],
)
def test_corrupt_imu_csv_is_a_clear_error(tmp_path, content, match):
    path = tmp_path / "imu0.csv"
    path.write_text(content)
    with pytest.raises(ImuInputError, match=match) as err:
        read_euroc_imu_csv(path)
    assert str(path) in str(err.value)


def test_missing_binary_and_bad_quaternion_files(tmp_path):
    with pytest.raises(ImuInputError, match="cannot read"):
        read_euroc_imu_csv(tmp_path / "absent.csv")
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00")
    with pytest.raises(ImuInputError):
        read_euroc_imu_csv(binary)
    gt = tmp_path / "gt.csv"
    gt.write_text(GT_HEADER + "\n1," + ",".join(["0"] * 3 + ["2", "0", "0", "0"] + ["0"] * 9) + "\n")
    with pytest.raises(ImuInputError, match="norm"):
        read_euroc_groundtruth_csv(gt)
