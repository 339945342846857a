"""The ROS 2 bag export read back as its users read it: rosbags' AnyReader (both storages) and the mcap
library's own reader. Counts, rates, encodings and one decoded message of each type are checked against the
sequence."""

from pathlib import Path

import numpy as np
import pytest
from helpers import generated, run_cli, run_in_process
from scipy.spatial.transform import Rotation

from visynth.imu_synth.formats import read_euroc_groundtruth_csv, read_euroc_imu_csv
from visynth.sim.export import export
from visynth.sim.formats.ros2 import CLOUD_FIELDS, SPARSE_TOPIC, TOPICS, typestore
from visynth.sim.formats.stamps import EPOCH_OFFSET_NS
from visynth.sim.sequence.reader import load_sequence
from visynth.sim.sparse.store import read_sparse

FRAMES, FPS, IMU_RATE = 6, 5.0, 50.0


@pytest.fixture(scope="module")
def seq_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("ros2") / "room"
    return generated(
        d,
        frames=FRAMES,
        fps=FPS,
        width=32,
        height=24,
        seed=2,
        imu="euroc",
        imu_rate=IMU_RATE,
        sparse=("uniform:12:gt",),
    )


def pose_of(translation, rotation) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([rotation.x, rotation.y, rotation.z, rotation.w]).as_matrix()
    T[:3, 3] = [translation.x, translation.y, translation.z]
    return T


def read_all(bag: Path) -> dict[str, list]:
    from rosbags.highlevel import AnyReader

    out: dict[str, list] = {}
    with AnyReader([bag], default_typestore=typestore()) as reader:
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    out["qos"] = qos
    return out


def stamp(msg) -> int:
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_ros2_bag_reads_back_in_anyreader(seq_dir, tmp_path, storage):
    from rosbags.interfaces import QosDurability

    bag = export(seq_dir, "ros2", tmp_path / "b", storage=storage)
    suffix = ".mcap" if storage == "mcap" else ".db3"
    assert bag == tmp_path / "b" / "room" and len(list(bag.glob(f"*{suffix}"))) == 1
    assert not [p for p in (tmp_path / "b").iterdir() if p.name.startswith(".")]  # no staging folder left
    seq = load_sequence(seq_dir)
    imu = read_euroc_imu_csv(seq_dir / "imu" / "imu0.csv")
    gt = read_euroc_groundtruth_csv(seq_dir / "imu" / "imu0_gt.csv")
    msgs = read_all(bag)
    sparse_topic = SPARSE_TOPIC.format("uniform_12_gt")
    counts = {k: len(v) for k, v in msgs.items() if k != "qos"}
    assert counts == {
        TOPICS["image"]: FRAMES,
        TOPICS["depth"]: FRAMES,
        TOPICS["camera_info"]: FRAMES,
        TOPICS["tf"]: FRAMES,
        TOPICS["tf_static"]: 1,
        TOPICS["imu"]: len(imu.timestamps_ns),
        TOPICS["odometry"]: len(gt.timestamps_ns),
        sparse_topic: FRAMES,
    }
    for topic, v in msgs.items():  # bag time = header stamp, the exports' clock
        if topic != "qos" and topic != TOPICS["tf_static"]:
            assert [t for t, _ in v] == [stamp(m) if hasattr(m, "header") else stamp(m.transforms[0]) for _, m in v]
    cam_ns = np.rint(seq.times * 1e9).astype(np.int64) + EPOCH_OFFSET_NS
    assert [t for t, _ in msgs[TOPICS["image"]]] == cam_ns.tolist()
    imu_t = np.array([t for t, _ in msgs[TOPICS["imu"]]])
    assert np.allclose(np.diff(imu_t), 1e9 / IMU_RATE, atol=1) and np.allclose(np.diff(cam_ns), 1e9 / FPS, atol=1)
    assert msgs["qos"][TOPICS["tf_static"]][0].durability == QosDurability.TRANSIENT_LOCAL

    k = 3
    frame = seq[k]
    image = msgs[TOPICS["image"]][k][1]
    assert (image.encoding, image.height, image.width, image.step) == ("rgb8", 24, 32, 96)
    assert np.array_equal(image.data.reshape(24, 32, 3), frame.rgb)
    depth = msgs[TOPICS["depth"]][k][1]
    assert depth.encoding == "32FC1" and not depth.is_bigendian and depth.step == 128
    d = np.frombuffer(depth.data.tobytes(), "<f4").reshape(24, 32)
    assert np.array_equal(d, np.where(frame.depth > 0, frame.depth, np.inf).astype(np.float32))
    info = msgs[TOPICS["camera_info"]][k][1]
    assert np.array_equal(info.k.reshape(3, 3), seq.K) and (info.width, info.height) == (32, 24)
    assert np.array_equal(info.p.reshape(3, 4)[:, :3], seq.K) and info.header.frame_id == "cam0"
    # world -> imu0 (/tf) then imu0 -> cam0 (/tf_static) is the camera's true pose
    (static,) = msgs[TOPICS["tf_static"]][0][1].transforms
    (moving,) = msgs[TOPICS["tf"]][k][1].transforms
    assert (static.header.frame_id, static.child_frame_id, moving.header.frame_id, moving.child_frame_id) == (
        "imu0",
        "cam0",
        "world",
        "imu0",
    )
    T = pose_of(moving.transform.translation, moving.transform.rotation) @ pose_of(
        static.transform.translation, static.transform.rotation
    )
    assert np.allclose(T, seq.poses[k], atol=1e-9)
    j = 17
    m = msgs[TOPICS["imu"]][j][1]
    av, la = m.angular_velocity, m.linear_acceleration
    assert np.allclose([av.x, av.y, av.z, la.x, la.y, la.z], np.r_[imu.gyro[j], imu.accel[j]], rtol=0, atol=1e-12)
    assert m.orientation_covariance[0] == -1.0 and m.header.frame_id == "imu0"
    odom = msgs[TOPICS["odometry"]][j][1]
    p, q = odom.pose.pose.position, odom.pose.pose.orientation
    assert np.allclose([p.x, p.y, p.z], gt.p_world_imu[j]) and np.allclose([q.x, q.y, q.z, q.w], gt.q_world_imu_xyzw[j])
    v = odom.twist.twist.linear  # in the child (IMU) frame
    assert np.allclose(Rotation.from_quat(gt.q_world_imu_xyzw[j]).apply([v.x, v.y, v.z]), gt.v_world_imu[j])
    # the sparse cloud: each point on its pixel's ray at the stored depth
    cloud = msgs[sparse_topic][k][1]
    assert [f.name for f in cloud.fields] == list(CLOUD_FIELDS) and cloud.point_step == 20
    pts = np.frombuffer(cloud.data.tobytes(), "<f4").reshape(-1, 5)
    sparse, valid = read_sparse(seq_dir, "uniform_12_gt", k)
    assert cloud.width == len(pts) == valid.sum() > 0
    u, v_ = pts[:, 3].astype(int), pts[:, 4].astype(int)
    assert valid[v_, u].all() and np.allclose(pts[:, 2], sparse[v_, u])
    K = seq.K
    assert np.allclose(pts[:, 0], (u - K[0, 2]) * pts[:, 2] / K[0, 0], atol=1e-6)
    assert np.allclose(pts[:, 1], (v_ - K[1, 2]) * pts[:, 2] / K[1, 1], atol=1e-6)


def test_ros2_mcap_reads_in_the_mcap_library(seq_dir, tmp_path):
    from mcap.reader import make_reader

    bag = export(seq_dir, "ros2", tmp_path / "b", time_offset_ns=10**9)
    (path,) = bag.glob("*.mcap")
    ts = typestore()
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        seen: dict[str, list] = {}
        for schema, channel, message in reader.iter_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            seen.setdefault(channel.topic, []).append((schema.name, message.log_time, message.data))
    stats = summary.statistics
    seq = load_sequence(seq_dir)
    assert stats.message_count == sum(len(v) for v in seen.values())
    assert {t: v[0][0] for t, v in seen.items()} == {
        TOPICS["image"]: "sensor_msgs/msg/Image",
        TOPICS["depth"]: "sensor_msgs/msg/Image",
        TOPICS["camera_info"]: "sensor_msgs/msg/CameraInfo",
        TOPICS["imu"]: "sensor_msgs/msg/Imu",
        TOPICS["tf_static"]: "tf2_msgs/msg/TFMessage",
        TOPICS["tf"]: "tf2_msgs/msg/TFMessage",
        TOPICS["odometry"]: "nav_msgs/msg/Odometry",
        SPARSE_TOPIC.format("uniform_12_gt"): "sensor_msgs/msg/PointCloud2",
    }
    images = seen[TOPICS["image"]]
    assert [t for _, t, _ in images] == (np.rint(seq.times * 1e9).astype(np.int64) + 10**9).tolist()
    assert stats.message_start_time >= 10**9
    last = ts.deserialize_cdr(images[-1][2], "sensor_msgs/msg/Image")
    assert np.array_equal(last.data.reshape(24, 32, 3), seq[FRAMES - 1].rgb)


def test_ros2_export_refuses_bad_input(seq_dir, tmp_path, capsys):
    r = run_cli("export", seq_dir, "--format", "ros2", "--storage", "zip", "--out", tmp_path / "x")
    assert r.returncode == 2 and "--storage 'zip'" in r.stderr and "Traceback" not in r.stderr
    # the first case ran in a real process; the rest in this one (the same main, without a new interpreter)
    r = run_in_process(capsys, "export", seq_dir, "--format", "ros3", "--out", tmp_path / "x")
    assert r.returncode == 2 and "unknown export format 'ros3'" in r.stderr and "ros2" in r.stderr
    r = run_in_process(capsys, "export", tmp_path, "--format", "ros2", "--out", tmp_path / "x")
    assert r.returncode == 2 and "Traceback" not in r.stderr and r.stderr.count("\n") == 1
    assert not (tmp_path / "x").exists()
