"""The IMU inside sequences: files, ground truth vs camera poses, GTSAM preintegration on generated
trajectories, exports (EuRoC, ROS bag, Kalibr, TUM) and bad input."""

import numpy as np
import pytest
import yaml
from helpers import generated, run_cli, run_in_process
from scipy.spatial.transform import Rotation

from visynth.imu_synth.check import check_recording
from visynth.imu_synth.formats import read_euroc_groundtruth_csv, read_euroc_imu_csv
from visynth.imu_synth.simulate import simulate_imu
from visynth.scenes.families import make_scene
from visynth.sim.export import export
from visynth.sim.frames import make_pose
from visynth.sim.generate import GenerateConfig, generate
from visynth.sim.imu import DEFAULT_T_CAM_IMU
from visynth.sim.motion import MotionSettings, generate_trajectory
from visynth.sim.sequence.reader import load_sequence

T_CAM_IMU = make_pose(
    Rotation.from_euler("xyz", [10, -20, 95], degrees=True).as_matrix(), np.array([0.05, -0.03, 0.08])
)


@pytest.fixture(scope="module")
def seq_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("imuseq") / "seq"
    return generated(d, frames=12, fps=10.0, width=48, height=36, seed=2, imu="euroc", imu_time_shift=0.0)


def test_ground_truth_composed_with_extrinsics_gives_camera_poses(seq_dir):
    seq = load_sequence(seq_dir)
    gt = read_euroc_groundtruth_csv(seq_dir / "imu" / "imu0_gt.csv")
    T_cam_imu = seq.imu.T_cam_imu
    assert np.allclose(T_cam_imu, DEFAULT_T_CAM_IMU) and seq.imu.preset and seq.imu.rate_hz > seq.fps
    assert "T_cam_imu" not in seq.meta and "timeshift_cam_imu" not in seq.meta  # stored once, in meta["imu"]
    k = np.searchsorted(gt.timestamps_ns, np.rint(seq.times * 1e9).astype(np.int64))
    assert np.array_equal(gt.timestamps_ns[k], np.rint(seq.times * 1e9).astype(np.int64))
    T_world_imu = make_pose(Rotation.from_quat(gt.q_world_imu_xyzw[k]).as_matrix(), gt.p_world_imu[k])
    T_world_cam = T_world_imu @ np.linalg.inv(T_cam_imu)
    # seq.poses come from pose_left.txt (TartanAir NED) through the one conversion in sim.frames
    assert np.abs(T_world_cam - seq.poses).max() < 1e-9


@pytest.mark.parametrize("kind", ["handheld", "drone"])
def test_gtsam_preintegration_converges_as_one_over_rate(kind):
    traj = generate_trajectory(make_scene("indoor", 3), MotionSettings(kind, 3.0), 3)
    starts = np.arange(0.2, 2.6, 0.1)
    errs = {}
    for rate in (200, 400, 800, 1600):
        rec = simulate_imu(traj, T_CAM_IMU, rate, "ideal", seed=0)
        e = check_recording(rec, starts, starts + 0.1)
        errs[rate] = (np.max(e.rotation_rad), np.max(e.position_m))
    assert errs[400][0] < 1e-3 and errs[400][1] < 1e-3
    for lo, hi in ((200, 400), (400, 800), (800, 1600)):
        for j in range(2):
            ratio = errs[lo][j] / errs[hi][j]
            assert 1.6 < ratio < 2.5, (kind, lo, j, ratio)  # first order: halves when the rate doubles


def test_imu_files_and_resynthesis(seq_dir, tmp_path):
    import shutil

    d = tmp_path / "copy"
    shutil.copytree(seq_dir, d)
    header = (d / "imu" / "imu0.csv").read_text().splitlines()[0]
    assert header == (
        "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
        "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]"
    )
    params = yaml.safe_load((d / "imu" / "imu0.yaml").read_text())
    assert params["gyroscope_noise_density"] == pytest.approx(1.6968e-4)
    r = run_cli("imu", "synth", d, "--preset", "d455", "--rate", "400")
    assert r.returncode == 0, r.stderr
    meta = load_sequence(d).meta
    assert meta["imu"]["preset"] == "d455" and meta["imu"]["rate_hz"] == 400.0
    n = len((d / "imu" / "imu0.csv").read_text().splitlines()) - 1
    assert n == int(round(1.2 * 400)) + 1  # the trajectory spans frames / fps = 1.2 s, ends included
    r = run_cli("imu", "check", d)
    assert r.returncode == 0 and "rotation error" in r.stdout


def test_euroc_export(seq_dir, tmp_path):
    export(seq_dir, "euroc", tmp_path / "e")
    mav = tmp_path / "e" / "mav0"
    assert (mav / "cam0" / "data.csv").read_text().splitlines()[0] == "#timestamp [ns],filename"
    rows = (mav / "cam0" / "data.csv").read_text().splitlines()[1:]
    assert len(rows) == 12 and rows[3] == "1700000000300000000,1700000000300000000.png"  # the default epoch offset
    assert (mav / "cam0" / "data" / "1700000000300000000.png").is_file()
    assert (mav / "imu0" / "data.csv").read_text().splitlines()[0].startswith("#timestamp [ns],w_RS_S_x [rad s^-1]")
    gt_header = (mav / "state_groundtruth_estimate0" / "data.csv").read_text().splitlines()[0]
    assert gt_header.split(",")[:8] == [
        "#timestamp",
        " p_RS_R_x [m]",
        " p_RS_R_y [m]",
        " p_RS_R_z [m]",
        " q_RS_w []",
        " q_RS_x []",
        " q_RS_y []",
        " q_RS_z []",
    ]
    cam_yaml = yaml.safe_load((mav / "cam0" / "sensor.yaml").read_text().replace("%YAML:1.0\n", ""))
    T_BS = np.asarray(cam_yaml["T_BS"]["data"]).reshape(4, 4)
    assert np.allclose(T_BS, np.linalg.inv(DEFAULT_T_CAM_IMU))
    assert cam_yaml["intrinsics"] == [24.0, 24.0, 24.0, 18.0] and cam_yaml["resolution"] == [48, 36]


def test_rosbag_reads_back(seq_dir, tmp_path):
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_typestore

    bag = export(seq_dir, "rosbag", tmp_path / "b", time_offset_ns=10**9)
    ts = get_typestore(Stores.ROS1_NOETIC)
    imu_n = len((seq_dir / "imu" / "imu0.csv").read_text().splitlines()) - 1
    with Reader(bag) as r:
        topics = {c.topic: c for c in r.connections}
        assert topics["/cam0/image_raw"].msgtype == "sensor_msgs/msg/Image"
        assert topics["/imu0"].msgtype == "sensor_msgs/msg/Imu"
        assert topics["/imu0"].digest == "6a62c6daae103f4ff57a132d6f95cec2"  # the standard sensor_msgs/Imu md5
        assert topics["/cam0/image_raw"].digest == "060021388200f6f0f447d0fcd9c64743"  # sensor_msgs/Image
        imgs = [(t, ts.deserialize_ros1(raw, c.msgtype)) for c, t, raw in r.messages([topics["/cam0/image_raw"]])]
        imus = [(t, ts.deserialize_ros1(raw, c.msgtype)) for c, t, raw in r.messages([topics["/imu0"]])]
    assert len(imgs) == 12 and len(imus) == imu_n
    t, m = imgs[2]
    assert t == 10**9 + 200_000_000 and m.header.stamp.sec == 1 and m.header.stamp.nanosec == 200_000_000
    assert m.encoding == "mono8" and (m.height, m.width) == (36, 48)

    csv = read_euroc_imu_csv(seq_dir / "imu" / "imu0.csv")
    assert imus[5][1].angular_velocity.x == csv.gyro[5, 0] and imus[5][1].linear_acceleration.z == csv.accel[5, 2]


def test_kalibr_and_tum_exports(seq_dir, tmp_path):
    export(seq_dir, "kalibr", tmp_path / "k")
    chain = yaml.safe_load((tmp_path / "k" / "camchain-imucam.yaml").read_text())["cam0"]
    assert np.allclose(chain["T_cam_imu"], DEFAULT_T_CAM_IMU) and chain["timeshift_cam_imu"] == 0.0
    assert chain["intrinsics"] == [24.0, 24.0, 24.0, 18.0]
    imu = yaml.safe_load((tmp_path / "k" / "imu.yaml").read_text())
    assert set(imu) >= {
        "accelerometer_noise_density",
        "accelerometer_random_walk",
        "gyroscope_noise_density",
        "gyroscope_random_walk",
        "update_rate",
    }
    path = export(seq_dir, "tum", tmp_path / "t")
    # a reader written from the TUM description: 'timestamp tx ty tz qx qy qz qw', '#' comments
    rows = np.array(
        [[float(x) for x in line.split()] for line in path.read_text().splitlines() if not line.startswith("#")]
    )
    seq = load_sequence(seq_dir)
    assert np.allclose(rows[:, 0] - 1.7e9, seq.times, atol=1e-6)  # the default epoch offset, in seconds
    stamps = [line.split()[0] for line in path.read_text().splitlines() if not line.startswith("#")]
    assert stamps[1] == "1700000000.100000000"  # exact to the ns, from the integer stamp (float64 cannot hold it)
    assert np.allclose(rows[:, 1:4], seq.poses[:, :3, 3])
    assert np.allclose(Rotation.from_quat(rows[:, 4:]).as_matrix(), seq.poses[:, :3, :3])


def test_bad_imu_input(seq_dir, tmp_path, capsys):
    r = run_cli(
        "generate",
        "--frames",
        "2",
        "--width",
        "32",
        "--height",
        "24",
        "--fps",
        "30",
        "--imu",
        "euroc",
        "--imu-rate",
        "20",
        "--quiet",
        "--out",
        tmp_path / "x",
    )
    assert r.returncode == 2 and "below the frame rate" in r.stderr and "Traceback" not in r.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("gyroscope_noise_density: -1\n")
    r = run_cli("imu", "synth", seq_dir, "--preset", bad)
    assert r.returncode == 2 and "bad.yaml" in r.stderr and "Traceback" not in r.stderr
    import shutil

    d = tmp_path / "notraj"
    shutil.copytree(seq_dir, d)
    (d / "trajectory.json").unlink()
    # the other cases in this process (run_in_process: the same main, without a new interpreter's imports)
    r = run_in_process(capsys, "imu", "synth", d, "--preset", "euroc")
    assert r.returncode == 2 and "trajectory" in r.stderr
    r = run_in_process(capsys, "export", seq_dir, "--format", "vhs", "--out", tmp_path / "v")
    assert r.returncode == 2 and "format" in r.stderr


def test_export_refusals_leave_nothing_behind(tmp_path, capsys):
    d = tmp_path / "noimu"
    generate(GenerateConfig(preset="indoor", frames=2, width=32, height=24, quality="fast"), d, progress=False)
    cases = (("euroc", []), ("rosbag", []), ("kalibr", []), ("void", []), ("void", ["--sparse", "nope"]))
    for i, (fmt, extra) in enumerate(cases):
        out = tmp_path / f"out_{fmt}_{len(extra)}"
        args = ("export", d, "--format", fmt, *extra, "--out", out)
        r = run_cli(*args) if i == 0 else run_in_process(capsys, *args)  # one real process, the rest in this one
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert not out.exists()
