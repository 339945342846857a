"""A sequence as a ROS 2 bag (``visynth export --format ros2``), written with rosbags' rosbag2 writer.

Storage ``mcap`` (the default of ROS 2 since Iron) or ``sqlite3``; bag format version 8 with ROS 2 Jazzy's
message definitions (the ones every ROS 2 release since Humble shares for these types). The bag is the folder
``<out>/<sequence name>/`` (``metadata.yaml`` and one ``.mcap`` or ``.db3``). Topics:

==========================  ==========================  ======================================================
topic                       type                        content
==========================  ==========================  ======================================================
``/cam0/image_raw``         sensor_msgs/Image           rgb8, one per frame
``/cam0/depth``             sensor_msgs/Image           32FC1 planar depth in metres; no surface (sky) is +inf,
                                                        REP 118's "too far" (the sequence's 0)
``/cam0/camera_info``       sensor_msgs/CameraInfo      K, P = [K | 0], R = I, plumb_bob with zero distortion
``/imu0``                   sensor_msgs/Imu             gyro and accelerometer; orientation_covariance[0] = -1
                                                        (REP 145: no orientation)
``/tf_static``              tf2_msgs/TFMessage          ``imu0`` -> ``cam0`` (T_imu_cam), transient-local QoS
``/tf``                     tf2_msgs/TFMessage          ``world`` -> ``imu0`` at every frame, so that
                                                        world -> imu0 -> cam0 is the true camera pose at the
                                                        image's stamp
``/ground_truth/odometry``  nav_msgs/Odometry           the IMU's true state at every IMU sample (IMU clock):
                                                        pose in ``world``, twist in ``imu0`` (velocity from the
                                                        ground truth, angular rate from its orientations)
``/sparse/<name>``          sensor_msgs/PointCloud2     one per frame and sparse set: x, y, z (m, ``cam0``)
                                                        and the pixel u, v, all float32
==========================  ==========================  ======================================================

``cam0`` is an optical frame (OpenCV axes: x right, y down, z forward); ``world`` is visynth's z-up world.
Stamps come from ``sim.formats.stamps`` with the same ``--time-offset-ns`` as every other export: images,
camera info, depth, sparse clouds and ``/tf`` on the camera clock, ``/imu0`` and the odometry on the IMU clock
(t_imu = t_cam + timeshift_cam_imu). A message's bag time is its header stamp.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation
from tqdm import tqdm

from visynth.base.errors import InputError
from visynth.imu_synth.formats import read_euroc_groundtruth_csv, read_euroc_imu_csv
from visynth.sim.formats.stamps import stamps_ns
from visynth.sim.sequence.reader import Sequence
from visynth.sim.sparse.store import read_sparse

STORAGES = ("mcap", "sqlite3")
BAG_VERSION = 8
TOPICS = {
    "image": "/cam0/image_raw",
    "depth": "/cam0/depth",
    "camera_info": "/cam0/camera_info",
    "imu": "/imu0",
    "tf_static": "/tf_static",
    "tf": "/tf",
    "odometry": "/ground_truth/odometry",
}
SPARSE_TOPIC = "/sparse/{}"
WORLD, IMU, CAM = "world", "imu0", "cam0"
CLOUD_FIELDS = ("x", "y", "z", "u", "v")  # float32 each, in this order


def typestore():
    return get_typestore(Stores.ROS2_JAZZY)


def sparse_points(depth_m: np.ndarray, valid: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(N, 5) float32 x, y, z, u, v of a frame's sparse points: each pixel's ray at its depth (pixel centres at
    integer coordinates, docs/design.md §3), in the camera's optical frame."""
    v, u = np.nonzero(valid)
    z = depth_m[v, u].astype(np.float64)
    x = (u - K[0, 2]) * z / K[0, 0]
    y = (v - K[1, 2]) * z / K[1, 1]
    return np.stack([x, y, z, u, v], axis=1).astype(np.float32)


def _angular_rates(times_s: np.ndarray, q_xyzw: np.ndarray) -> np.ndarray:
    """Body angular velocity (rad/s) from a sampled orientation: central differences of log(R_a^T R_b)."""
    R = Rotation.from_quat(q_xyzw)
    n = len(times_s)
    if n < 2:
        return np.zeros((n, 3))
    a = np.r_[0, np.arange(n - 2), n - 2]
    b = np.r_[1, np.arange(2, n), n - 1]
    return (R[a].inv() * R[b]).as_rotvec() / (times_s[b] - times_s[a])[:, None]


class _Messages:
    """The message constructors of one typestore, with the stamp helper."""

    def __init__(self, ts):
        self.ts = ts
        t = ts.types
        self.Header, self.Time = t["std_msgs/msg/Header"], t["builtin_interfaces/msg/Time"]
        self.Image, self.CameraInfo, self.Imu = (
            t["sensor_msgs/msg/Image"],
            t["sensor_msgs/msg/CameraInfo"],
            t["sensor_msgs/msg/Imu"],
        )
        self.ROI, self.PointCloud2, self.PointField = (
            t["sensor_msgs/msg/RegionOfInterest"],
            t["sensor_msgs/msg/PointCloud2"],
            t["sensor_msgs/msg/PointField"],
        )
        self.Vector3, self.Quaternion = t["geometry_msgs/msg/Vector3"], t["geometry_msgs/msg/Quaternion"]
        self.Point, self.Pose, self.Twist = (
            t["geometry_msgs/msg/Point"],
            t["geometry_msgs/msg/Pose"],
            t["geometry_msgs/msg/Twist"],
        )
        self.Transform, self.TransformStamped = (
            t["geometry_msgs/msg/Transform"],
            t["geometry_msgs/msg/TransformStamped"],
        )
        self.PoseCov, self.TwistCov = (
            t["geometry_msgs/msg/PoseWithCovariance"],
            t["geometry_msgs/msg/TwistWithCovariance"],
        )
        self.TFMessage, self.Odometry = t["tf2_msgs/msg/TFMessage"], t["nav_msgs/msg/Odometry"]

    def header(self, ns: int, frame: str):
        return self.Header(stamp=self.Time(sec=int(ns // 10**9), nanosec=int(ns % 10**9)), frame_id=frame)

    def vec(self, v):
        return self.Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def quat(self, q_xyzw):
        return self.Quaternion(x=float(q_xyzw[0]), y=float(q_xyzw[1]), z=float(q_xyzw[2]), w=float(q_xyzw[3]))

    def transform(self, ns: int, parent: str, child: str, T: np.ndarray):
        q = Rotation.from_matrix(T[:3, :3]).as_quat()
        return self.TransformStamped(
            header=self.header(ns, parent),
            child_frame_id=child,
            transform=self.Transform(translation=self.vec(T[:3, 3]), rotation=self.quat(q)),
        )

    def image(self, ns: int, array: np.ndarray, encoding: str):
        data = np.ascontiguousarray(array)
        return self.Image(
            header=self.header(ns, CAM),
            height=data.shape[0],
            width=data.shape[1],
            encoding=encoding,
            is_bigendian=0,  # little-endian floats (numpy's native order on every machine we run)
            step=data.shape[1] * data.itemsize * (data.shape[2] if data.ndim == 3 else 1),
            data=data.view(np.uint8).ravel(),
        )

    def cloud(self, ns: int, points: np.ndarray):
        fields = [
            self.PointField(name=n, offset=4 * k, datatype=self.PointField.FLOAT32, count=1)
            for k, n in enumerate(CLOUD_FIELDS)
        ]
        step = 4 * len(CLOUD_FIELDS)
        return self.PointCloud2(
            header=self.header(ns, CAM),
            height=1,
            width=len(points),
            fields=fields,
            is_bigendian=False,
            point_step=step,
            row_step=step * len(points),
            data=np.ascontiguousarray(points, dtype="<f4").view(np.uint8).ravel(),
            is_dense=True,
        )


def export_ros2(seq: Sequence, out: Path, time_offset_ns: int, storage: str = "mcap") -> Path:
    """Write the bag folder ``out/<sequence name>`` (replacing an earlier one whole); returns it."""
    if storage not in STORAGES:
        raise InputError(f"--storage {storage!r} is unknown; expected one of {', '.join(STORAGES)}")
    recorded = seq.require_imu("--format ros2")
    imu = read_euroc_imu_csv(recorded.measurements)
    gt = read_euroc_groundtruth_csv(recorded.ground_truth)
    sparse_names = sorted(seq.meta.get("sparse", {}))
    m = _Messages(typestore())
    ts = m.ts
    T_cam_imu = recorded.T_cam_imu
    T_imu_cam = np.linalg.inv(T_cam_imu)
    cam_ns = stamps_ns(seq.times, time_offset_ns)
    imu_ns = imu.timestamps_ns + np.int64(time_offset_ns)
    gt_ns = gt.timestamps_ns + np.int64(time_offset_ns)
    c, K = seq.camera, seq.K
    P = np.hstack([K, np.zeros((3, 1))])
    latched = Qos(
        QosHistory.KEEP_LAST,
        1,
        QosReliability.RELIABLE,
        QosDurability.TRANSIENT_LOCAL,  # a late subscriber (tf2's buffer in `ros2 bag play`) still gets it
        QosTime(0, 0),
        QosTime(0, 0),
        QosLiveliness.AUTOMATIC,
        QosTime(0, 0),
        False,
    )
    rates = _angular_rates(gt.timestamps_s, gt.q_world_imu_xyzw)
    final = out / seq.root.name
    with tempfile.TemporaryDirectory(dir=out, prefix=".ros2-") as stage:
        bag = Path(stage) / seq.root.name
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        with Writer(bag, version=BAG_VERSION, storage_plugin=plugin) as w:

            def add(topic, msgtype, **kw):
                return w.add_connection(topic, msgtype, typestore=ts, **kw)

            conn = {
                "image": add(TOPICS["image"], m.Image.__msgtype__),
                "depth": add(TOPICS["depth"], m.Image.__msgtype__),
                "camera_info": add(TOPICS["camera_info"], m.CameraInfo.__msgtype__),
                "imu": add(TOPICS["imu"], m.Imu.__msgtype__),
                "tf_static": add(TOPICS["tf_static"], m.TFMessage.__msgtype__, offered_qos_profiles=[latched]),
                "tf": add(TOPICS["tf"], m.TFMessage.__msgtype__),
                "odometry": add(TOPICS["odometry"], m.Odometry.__msgtype__),
            }
            sparse_conn = {n: add(SPARSE_TOPIC.format(n), m.PointCloud2.__msgtype__) for n in sparse_names}

            def write(key, ns, msg, connection=None):
                w.write(connection or conn[key], int(ns), ts.serialize_cdr(msg, msg.__msgtype__))

            first = int(min(cam_ns[0], imu_ns[0], gt_ns[0]))
            write("tf_static", first, m.TFMessage(transforms=[m.transform(first, IMU, CAM, T_imu_cam)]))
            # Messages go in time order (a bag need not be, but players and some readers assume it).
            events = sorted(
                [(int(n), 0, i) for i, n in enumerate(cam_ns)]
                + [(int(n), 1, i) for i, n in enumerate(imu_ns)]
                + [(int(n), 2, i) for i, n in enumerate(gt_ns)]
            )
            unknown, no_orientation = np.zeros(9), np.array([-1.0] + [0.0] * 8)
            for ns, kind, i in tqdm(events, desc="ros2 export", unit="msg", disable=None):
                if kind == 0:
                    frame = seq[i]
                    write("image", ns, m.image(ns, frame.rgb, "rgb8"))
                    depth = np.where(frame.depth > 0, frame.depth, np.inf).astype("<f4")
                    write("depth", ns, m.image(ns, depth, "32FC1"))
                    info = m.CameraInfo(
                        header=m.header(ns, CAM),
                        height=c.height,
                        width=c.width,
                        distortion_model="plumb_bob",
                        d=np.zeros(5),
                        k=K.ravel().astype(np.float64),
                        r=np.eye(3).ravel(),
                        p=P.ravel(),
                        binning_x=0,
                        binning_y=0,
                        roi=m.ROI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
                    )
                    write("camera_info", ns, info)
                    write("tf", ns, m.TFMessage(transforms=[m.transform(ns, WORLD, IMU, seq.poses[i] @ T_cam_imu)]))
                    for n in sparse_names:
                        write(None, ns, m.cloud(ns, sparse_points(*read_sparse(seq.root, n, i), K)), sparse_conn[n])
                elif kind == 1:
                    msg = m.Imu(
                        header=m.header(ns, IMU),
                        orientation=m.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
                        orientation_covariance=no_orientation,
                        angular_velocity=m.vec(imu.gyro[i]),
                        angular_velocity_covariance=unknown,
                        linear_acceleration=m.vec(imu.accel[i]),
                        linear_acceleration_covariance=unknown,
                    )
                    write("imu", ns, msg)
                else:
                    R = Rotation.from_quat(gt.q_world_imu_xyzw[i])
                    pose = m.Pose(
                        position=m.Point(
                            x=float(gt.p_world_imu[i, 0]), y=float(gt.p_world_imu[i, 1]), z=float(gt.p_world_imu[i, 2])
                        ),
                        orientation=m.quat(gt.q_world_imu_xyzw[i]),
                    )
                    twist = m.Twist(linear=m.vec(R.inv().apply(gt.v_world_imu[i])), angular=m.vec(rates[i]))
                    msg = m.Odometry(
                        header=m.header(ns, WORLD),
                        child_frame_id=IMU,
                        pose=m.PoseCov(pose=pose, covariance=np.zeros(36)),
                        twist=m.TwistCov(twist=twist, covariance=np.zeros(36)),
                    )
                    write("odometry", ns, msg)
        if final.exists():
            shutil.rmtree(final)
        os.replace(bag, final)
    return final
