"""ROS bag reader: small ROS 2 (sqlite3 and mcap) and ROS 1 bags written with rosbags."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import Writer as Writer2
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import Stores, get_typestore

from orchardnav.errors import UserError
from orchardnav.io.detect import detect_format, read_log
from orchardnav.io.rosbag import (
    navsat_fix_type,
    quaternion_yaw,
    read_bag,
    read_rosbag,
    read_rosbag_encoders,
)
from orchardnav.sensors.fix import FixType

T0 = 1_714_564_800  # 2024-05-01 12:00:00 UTC
FIX_CASES = [  # (status, per-axis sigma [m] or None = covariance unknown, expected)
    (-1, None, FixType.NONE),
    (0, 2.0, FixType.SINGLE),
    (1, 0.6, FixType.DGPS),
    (2, 0.01, FixType.RTK_FIXED),
    (2, 0.3, FixType.RTK_FLOAT),
    (2, None, FixType.RTK_FIXED),
]
YAWS = [0.3, -2.9, 1.2, 3.0, -0.5, 2.2]
LEFT, RIGHT = "left_sprocket_joint", "right_sprocket_joint"


class Bag:
    """Writes the same content as ROS 1 (.bag) or ROS 2 (sqlite3 / mcap) bags."""

    def __init__(self, kind: str, path: Path):
        self.kind = kind
        self.ts = get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)
        if kind == "ros1":
            self.path = path / "run.bag"
            self.writer = Writer1(self.path)
        else:
            self.path = path / f"run_{kind}"
            plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
            self.writer = Writer2(self.path, version=9, storage_plugin=plugin)
        self.conns = {}

    def __enter__(self):
        self.writer.open()
        return self

    def __exit__(self, *exc):
        self.writer.close()

    def header(self, t: float):
        hdr = self.ts.types["std_msgs/msg/Header"]
        tm = self.ts.types["builtin_interfaces/msg/Time"]
        stamp = tm(sec=math.floor(t), nanosec=round((t % 1) * 1e9))
        if self.kind == "ros1":
            return hdr(seq=0, stamp=stamp, frame_id="gnss")
        return hdr(stamp=stamp, frame_id="gnss")

    def write(self, topic: str, msgtype: str, msg, t: float):
        if topic not in self.conns:
            self.conns[topic] = self.writer.add_connection(topic, msgtype, typestore=self.ts)
        if self.kind == "ros1":
            raw = self.ts.serialize_ros1(msg, msgtype)
        else:
            raw = self.ts.serialize_cdr(msg, msgtype)
        self.writer.write(self.conns[topic], round(t * 1e9), raw)

    def navsatfix(self, topic, t, status, sigma, lat=48.77, lon=8.91, alt=466.7):
        T = self.ts.types
        cov = np.zeros(9)
        cov_type = 0
        if sigma is not None:
            cov[[0, 4, 8]] = [sigma**2, (0.8 * sigma) ** 2, (2 * sigma) ** 2]
            cov_type = 2
        msg = T["sensor_msgs/msg/NavSatFix"](
            header=self.header(t),
            status=T["sensor_msgs/msg/NavSatStatus"](status=status, service=1),
            latitude=lat,
            longitude=lon,
            altitude=alt,
            position_covariance=cov,
            position_covariance_type=cov_type,
        )
        self.write(topic, "sensor_msgs/msg/NavSatFix", msg, t)

    def quat(self, yaw):
        q = self.ts.types["geometry_msgs/msg/Quaternion"]
        return q(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    def heading_q(self, topic, t, yaw):
        T = self.ts.types
        msg = T["geometry_msgs/msg/QuaternionStamped"](
            header=self.header(t), quaternion=self.quat(yaw)
        )
        self.write(topic, "geometry_msgs/msg/QuaternionStamped", msg, t)

    def imu(self, topic, t, yaw, yaw_sigma=0.01, no_orientation=False):
        T = self.ts.types
        v3 = T["geometry_msgs/msg/Vector3"]
        ocov = np.zeros(9)
        ocov[8] = yaw_sigma**2
        if no_orientation:
            ocov[0] = -1.0
        msg = T["sensor_msgs/msg/Imu"](
            header=self.header(t),
            orientation=self.quat(yaw),
            orientation_covariance=ocov,
            angular_velocity=v3(x=0.0, y=0.0, z=0.0),
            angular_velocity_covariance=np.zeros(9),
            linear_acceleration=v3(x=0.0, y=0.0, z=9.81),
            linear_acceleration_covariance=np.zeros(9),
        )
        self.write(topic, "sensor_msgs/msg/Imu", msg, t)

    def joints(self, topic, t, names, vel):
        T = self.ts.types
        msg = T["sensor_msgs/msg/JointState"](
            header=self.header(t),
            name=list(names),
            position=np.zeros(len(names)),
            velocity=np.asarray(vel, dtype=float),
            effort=np.zeros(0),
        )
        self.write(topic, "sensor_msgs/msg/JointState", msg, t)


def write_standard(kind: str, tmp_path: Path) -> Path:
    with Bag(kind, tmp_path) as b:
        for k, (status, sigma, _) in enumerate(FIX_CASES):
            t = T0 + 0.1 * k
            b.navsatfix("/gnss/fix", t, status, sigma, lat=48.77 + 1e-6 * k)
            b.heading_q("/gnss/heading", t + 0.004, YAWS[k])  # stamped 4 ms after the fix
        b.heading_q("/gnss/heading", T0 + 5.0, 1.0)  # no fix near: a heading-only row
        for k in range(30):
            t = T0 + 0.02 * k
            b.joints("/joint_states", t, ["front_caster", LEFT, RIGHT], [9.0, 1.0 + k, -2.0 - k])
    return b.path


KINDS = ["sqlite3", "mcap", "ros1"]


@pytest.mark.parametrize("kind", KINDS)
def test_bag_round_trip(kind, tmp_path):
    path = write_standard(kind, tmp_path)
    contents = read_bag(path)
    log = contents.gnss
    assert log is not None
    assert len(log) == len(FIX_CASES) + 1
    assert log.fix.tolist() == [int(c[2]) for c in FIX_CASES] + [int(FixType.NONE)]
    np.testing.assert_allclose(log.t[:6], T0 + 0.1 * np.arange(6), atol=1e-6)
    np.testing.assert_allclose(log.lat[:6], 48.77 + 1e-6 * np.arange(6), atol=1e-12)
    assert np.isnan(log.lat[6]) and log.t[6] == pytest.approx(T0 + 5.0)
    np.testing.assert_allclose(log.height[:6], 466.7)
    np.testing.assert_allclose(log.heading, [*YAWS, 1.0], atol=1e-9)
    assert np.isnan(log.heading_acc).all()  # QuaternionStamped carries no covariance
    sig = np.array([np.nan if c[1] is None else c[1] for c in FIX_CASES])
    np.testing.assert_allclose(log.h_acc[:6], sig * math.hypot(1.0, 0.8), atol=1e-12)
    assert log.summary()["heading_epochs"] == 7
    enc = contents.encoders
    assert enc is not None
    assert (enc.left_joint, enc.right_joint) == (LEFT, RIGHT)
    assert len(enc) == 30
    np.testing.assert_allclose(enc.omega_left, 1.0 + np.arange(30))
    np.testing.assert_allclose(enc.omega_right, -2.0 - np.arange(30))
    np.testing.assert_allclose(enc.t, T0 + 0.02 * np.arange(30), atol=1e-6)
    # the same through read_log, format detected
    assert detect_format(path) == "rosbag"
    assert len(read_log(path)) == 7
    assert len(read_rosbag_encoders(path)) == 30


def test_bare_storage_files(tmp_path):
    for kind, ext in (("mcap", ".mcap"), ("sqlite3", ".db3")):
        bagdir = write_standard(kind, tmp_path)
        files = list(bagdir.glob(f"*{ext}"))
        assert len(files) == 1
        assert detect_format(files[0]) == "rosbag"
        assert read_log(files[0]).fix.tolist()[:6] == [int(c[2]) for c in FIX_CASES]


def test_imu_heading_with_covariance(tmp_path):
    with Bag("mcap", tmp_path) as b:
        for k in range(4):
            t = T0 + 0.1 * k
            b.navsatfix("/fix", t, 2, 0.01)
            b.imu("/imu/heading", t, 0.5 * k, yaw_sigma=0.02, no_orientation=(k == 2))
    log = read_rosbag(b.path, heading_offset=0.1)
    np.testing.assert_allclose(log.heading[[0, 1, 3]], [0.1, 0.6, 1.6], atol=1e-9)
    assert np.isnan(log.heading[2])
    np.testing.assert_allclose(log.heading_acc[[0, 1, 3]], 0.02, atol=1e-12)
    assert log.skipped["no_orientation"] == 1


def test_float_threshold_option():
    cov = [0.04**2, 0, 0, 0, 0.04**2, 0, 0, 0, 0.01]
    assert navsat_fix_type(2, cov, 2) == FixType.RTK_FIXED
    assert navsat_fix_type(2, cov, 2, float_sigma_threshold=0.03) == FixType.RTK_FLOAT
    assert navsat_fix_type(2, cov, 0, float_sigma_threshold=0.03) == FixType.RTK_FIXED


def test_quaternion_yaw():
    for yaw in (-3.0, -1.0, 0.0, 0.7, 3.1):
        assert quaternion_yaw(0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)) == pytest.approx(yaw)
    # non-unit quaternions are fine, zero ones are not
    assert quaternion_yaw(0.0, 0.0, 2 * math.sin(0.4), 2 * math.cos(0.4)) == pytest.approx(0.8)
    assert math.isnan(quaternion_yaw(0.0, 0.0, 0.0, 0.0))


def test_topic_selection(tmp_path):
    with Bag("sqlite3", tmp_path) as b:
        for k in range(3):
            t = T0 + k
            b.navsatfix("/rover/fix", t, 2, 0.01, lat=10.0)
            b.navsatfix("/base/fix", t, 0, 2.0, lat=20.0)
            b.imu("/imu/data", t, 0.1)
            b.imu("/imu/data_raw", t, 0.2)
            b.joints("/joint_states", t, ["l", "r"], [1.0, 2.0])
    with pytest.raises(UserError, match=r"several NavSatFix topics \(/base/fix, /rover/fix\)"):
        read_rosbag(b.path)
    log = read_rosbag(b.path, fix_topic="/rover/fix")
    assert (log.lat == 10.0).all()
    # two Imu topics, none chosen: no heading, noted
    assert np.isnan(log.heading).all()
    assert log.skipped["heading_topic_ambiguous"] == 1
    log = read_rosbag(b.path, fix_topic="/base/fix", heading_topic="/imu/data_raw")
    assert (log.fix == FixType.SINGLE).all()
    np.testing.assert_allclose(log.heading, 0.2)
    with pytest.raises(UserError, match="no topic '/nope'"):
        read_rosbag(b.path, fix_topic="/nope")
    with pytest.raises(UserError, match="is sensor_msgs/msg/Imu, expected"):
        read_rosbag(b.path, fix_topic="/imu/data")
    with pytest.raises(UserError, match="cannot tell the left joint"):
        read_rosbag_encoders(b.path)
    enc = read_rosbag_encoders(b.path, left_joint="l", right_joint="r")
    np.testing.assert_allclose(enc.omega_right, 2.0)
    with pytest.raises(UserError, match="no joint 'x'"):
        read_rosbag_encoders(b.path, left_joint="x", right_joint="r")


def test_bag_without_fix_topic(tmp_path):
    with Bag("mcap", tmp_path) as b:
        b.joints("/joint_states", T0, [LEFT, RIGHT], [1.0, 2.0])
    with pytest.raises(UserError, match="no sensor_msgs/msg/NavSatFix topic"):
        read_rosbag(b.path)
    with pytest.raises(UserError, match="no sensor_msgs/msg/NavSatFix topic"):
        read_log(b.path)


def test_bag_with_only_no_fix(tmp_path):
    with Bag("ros1", tmp_path) as b:
        for k in range(3):
            b.navsatfix("/fix", T0 + k, -1, None)
    with pytest.raises(UserError, match=r"run\.bag: no position fix"):
        read_log(b.path)


def test_broken_bags_are_user_errors(tmp_path):
    junk = bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8))
    for name in ("broken.bag", "broken.mcap", "broken.db3"):
        p = tmp_path / name
        p.write_bytes(junk)
        with pytest.raises(UserError, match=name.replace(".", r"\.")):
            read_log(p)
    (tmp_path / "not_a_bag").mkdir()
    with pytest.raises(UserError, match="is a directory"):
        read_log(tmp_path / "not_a_bag")
    with pytest.raises(UserError, match="no such file"):
        read_bag(tmp_path / "missing.bag")
