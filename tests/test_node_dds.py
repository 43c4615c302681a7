"""Two DDS processes on loopback: a test peer and ``orchardnav node --transport dds``.

Cyclone is pinned to 127.0.0.1 with multicast off in both (specification §11). The peer
publishes ``gnss/fix``, ``gnss/heading``, ``joint_states`` and the enable; it receives
``odometry/filtered``, ``track_controller/commands`` and ``diagnostics`` and decodes them
with rosbags' types.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

pytest.importorskip("cyclonedds", reason="cyclonedds (orchardnav[ros2]) not installed")

from node_support import (
    DATUM,
    TcpStream,
    diag_values,
    enu_to_latlon,
    read_bag,
    start_node,
    static_epochs,
    stop,
    wait_for,
)
from orchardnav.node.transports.dds import DdsBus, loopback_xml


class Peer:
    """The test's DDS participant: publishes sensors at 10/20 Hz in a thread."""

    def __init__(self, gnss: bool = True, domain: int = 0) -> None:
        self.bus = DdsBus("humble", domain, "", loopback_xml())
        b = self.bus
        for name, typ in [
            ("gnss/fix", "sensor_msgs/msg/NavSatFix"),
            ("gnss/heading", "sensor_msgs/msg/Imu"),
            ("joint_states", "sensor_msgs/msg/JointState"),
            ("orchardnav/enable", "std_msgs/msg/Bool"),
        ]:
            b.add_writer(name, typ, "reliable")
        self.enable_guid = str(b._writers["orchardnav/enable"][0].guid)
        b.add_reader("odometry/filtered", "nav_msgs/msg/Odometry", "reliable")
        b.add_reader("track_controller/commands", "std_msgs/msg/Float64MultiArray", "reliable")
        b.add_reader("diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "reliable")
        self.got: dict[str, list[tuple[float, object]]] = {}
        self.lock = threading.Lock()
        b.start(self._on)
        self.T = b.ts.types
        self.enable = False
        self.send_gnss = gnss
        self.nan_fix = 0
        self.bad_joints = 0
        self._stop = threading.Event()
        self.th = threading.Thread(target=self._run, daemon=True)
        self.th.start()

    def _on(self, s) -> None:
        msg = self.bus.decode(s.msgtype, s.raw)
        with self.lock:
            self.got.setdefault(s.topic, []).append((time.monotonic(), msg))

    def msgs(self, topic: str) -> list[tuple[float, object]]:
        with self.lock:
            return list(self.got.get(topic, []))

    def _hdr(self, frame: str):
        T = self.T
        ns = time.time_ns()
        return T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
            frame_id=frame,
        )

    def _run(self) -> None:
        T = self.T
        lat, lon = enu_to_latlon(1.0, 0.0)
        k = 0
        while not self._stop.is_set():
            names = ["left_sprocket_joint", "right_sprocket_joint"]
            if self.bad_joints:
                names, self.bad_joints = ["a", "b"], self.bad_joints - 1
            self.bus.publish(
                "joint_states",
                T["sensor_msgs/msg/JointState"](
                    header=self._hdr("base_link"), name=names, position=np.zeros(0),
                    velocity=np.zeros(2), effort=np.zeros(0),
                ),
            )  # fmt: skip
            if k % 2 == 0 and self.send_gnss:
                oc = np.zeros(9)
                oc[8] = 1e-4
                q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
                v3 = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
                self.bus.publish(
                    "gnss/heading",
                    T["sensor_msgs/msg/Imu"](
                        header=self._hdr("gnss"), orientation=q, orientation_covariance=oc,
                        angular_velocity=v3, angular_velocity_covariance=np.zeros(9),
                        linear_acceleration=v3, linear_acceleration_covariance=np.zeros(9),
                    ),
                )  # fmt: skip
                S = T["sensor_msgs/msg/NavSatStatus"]
                la = lat
                if self.nan_fix:
                    la, self.nan_fix = math.nan, self.nan_fix - 1
                self.bus.publish(
                    "gnss/fix",
                    T["sensor_msgs/msg/NavSatFix"](
                        header=self._hdr("gnss"), status=S(status=2, service=1), latitude=la,
                        longitude=lon, altitude=DATUM[2],
                        position_covariance=np.array([1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 4e-4]),
                        position_covariance_type=2,
                    ),
                )  # fmt: skip
            self.bus.publish("orchardnav/enable", T["std_msgs/msg/Bool"](data=self.enable))
            k += 1
            self._stop.wait(0.05)

    def close(self) -> None:
        self._stop.set()
        self.th.join(2.0)
        self.bus.close()


def _line(tmp_path):
    p = tmp_path / "line.csv"
    p.write_text("x,y\n0,0\n25,0\n50,0\n")
    return p


def _nonzero(msgs, since: float = 0.0) -> list[float]:
    return [t for t, m in msgs if t >= since and any(abs(v) > 1e-6 for v in m.data)]


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    """One node and one peer for the tests of this module (the node starts in ~3 s)."""
    tmp = tmp_path_factory.mktemp("dds")
    peer = Peer()
    bag = tmp / "dds.mcap"
    node = start_node(
        [
            "--transport", "dds", "--path", str(_line(tmp)), "--record", str(bag),
            "--set", f"node.datum=[{DATUM[0]}, {DATUM[1]}, {DATUM[2]}]",
            "--enable-topic", "orchardnav/enable",
            "--set", f'enable.writers=["{peer.enable_guid}"]',
        ],
        tmp,
    )  # fmt: skip
    try:
        ok = wait_for(
            lambda: len(peer.msgs("odometry/filtered")) > 5 or node.poll() is not None, 40
        )
        assert ok and node.poll() is None, stop(node)[2]
        yield peer, node, bag
    finally:
        rc, _out, err = stop(node)
        peer.close()
        live_rc[:] = [rc, err]


live_rc: list = []


def test_peer_receives_odometry_and_commands_decoded_with_rosbags(live) -> None:
    peer, _node, _ = live
    odo = peer.msgs("odometry/filtered")
    x, y = odo[-1][1].pose.pose.position.x, odo[-1][1].pose.pose.position.y
    assert abs(x - 1.0) < 0.05 and abs(y) < 0.05
    assert odo[-1][1].header.frame_id == "map" and odo[-1][1].child_frame_id == "base_link"
    # disarmed: zero commands, published at the control rate
    assert wait_for(lambda: len(peer.msgs("track_controller/commands")) > 10, 5)
    assert not _nonzero(peer.msgs("track_controller/commands"))
    t0 = time.monotonic()
    peer.enable = True  # false -> true: an explicit enable
    assert wait_for(lambda: _nonzero(peer.msgs("track_controller/commands"), t0), 5)
    cmd = _nonzero(peer.msgs("track_controller/commands"), t0)
    last = peer.msgs("track_controller/commands")[-1][1]
    assert len(last.data) == 2 and last.data[0] > 1.0 and last.data[1] > 1.0  # forward
    assert cmd[0] - t0 < 1.0


def _diag(peer, key: str, at_least: int, timeout: float = 4.0) -> int:
    """The newest published value of the diagnostics ``key``, once it reaches
    ``at_least`` or after ``timeout`` [s] (a count is published as it grows)."""

    def value() -> int:
        for _, m in reversed(peer.msgs("diagnostics")):
            v = diag_values(m)
            if key in v:
                return int(v[key])
        return 0

    wait_for(lambda: value() >= at_least, timeout)
    return value()


def test_nan_fix_is_counted_no_crash(live) -> None:
    peer, node, _ = live
    peer.nan_fix = 2
    assert _diag(peer, "bad.dds.gnss_non_finite", 2) >= 2
    assert node.poll() is None


def test_joint_state_without_the_sprocket_joints_is_counted(live) -> None:
    peer, node, _ = live
    peer.bad_joints = 3
    assert _diag(peer, "bad.dds.joint_states.missing_joint", 3) >= 3
    assert node.poll() is None


def test_enable_from_a_foreign_writer_is_ignored_and_counted(live) -> None:
    peer, node, _ = live
    rogue = DdsBus("humble", 0, "", loopback_xml())  # another participant, same topic
    try:
        rogue.add_writer("orchardnav/enable", "std_msgs/msg/Bool", "reliable")
        time.sleep(0.5)
        for _ in range(5):
            rogue.publish("orchardnav/enable", rogue.ts.types["std_msgs/msg/Bool"](data=False))
            time.sleep(0.05)
    finally:
        rogue.close()
    assert _diag(peer, "bad.enable.foreign_writer", 5) >= 5
    assert node.poll() is None


def test_zz_shutdown_recording_opens(live) -> None:
    """Last in the module: SIGINT, exit 0, the recording has inputs and outputs."""
    _peer, node, bag = live
    rc, _out, err = stop(node)
    assert rc == 0 and "Traceback" not in err, err
    msgs = read_bag(bag)
    for topic in ("/gnss/fix", "/gnss/heading", "/joint_states", "/odometry/filtered",
                  "/track_controller/commands", "/diagnostics", "/orchardnav/path",
                  "/orchardnav/meta", "/orchardnav/enable"):  # fmt: skip
        assert msgs.get(topic), topic
    assert list(msgs["/track_controller/commands"][-1][1].data) == [0.0, 0.0]


@pytest.mark.slow
def test_killing_the_gnss_source_zeroes_commands_within_the_age(tmp_path) -> None:
    """GNSS from a TCP receiver stream, encoders/enable/commands over DDS. The stream
    dies: commands are zero within ``fix_max_age`` (measured from the last sentence
    sent to the first zero command received); the node runs on, reconnects when the
    receiver comes back and moves again only after a new enable."""
    age = 0.3
    srv = TcpStream()
    peer = Peer(gnss=False, domain=7)  # not the domain of the module's peer
    epochs = static_epochs(1.0, 0.0)
    stop_feed = threading.Event()
    last_sent = [0.0]

    def feed() -> None:
        while not stop_feed.is_set():
            if srv.send(next(epochs)):
                last_sent[0] = time.monotonic()
            stop_feed.wait(0.1)

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    node = start_node(
        [
            "--transport", "dds", "--domain-id", "7", "--gnss", f"tcp://127.0.0.1:{srv.port}",
            "--path", str(_line(tmp_path)), "--fix-max-age", str(age),
            "--set", f"node.datum=[{DATUM[0]}, {DATUM[1]}, {DATUM[2]}]",
            "--enable-topic", "orchardnav/enable", "--record", str(tmp_path / "k.mcap"),
        ],
        tmp_path,
    )  # fmt: skip
    try:
        assert wait_for(lambda: len(peer.msgs("odometry/filtered")) > 5, 40), "no odometry"
        peer.enable = True
        assert wait_for(lambda: _nonzero(peer.msgs("track_controller/commands")), 5)
        # kill the receiver
        stop_feed.set()
        feeder.join(1.0)
        srv.kill()
        t_kill = last_sent[0]
        cmds = lambda: peer.msgs("track_controller/commands")  # noqa: E731
        assert wait_for(lambda: any(t > t_kill and not any(m.data) for t, m in cmds()), 3)
        time.sleep(0.5 + age)
        # the tracks stopped for good: the first zero command after which every command
        # is zero while the receiver is away (a single zero the navigator itself sends,
        # e.g. while standing, does not count as the watchdog's stop)
        moving = _nonzero(cmds(), t_kill)
        t_zero = min(t for t, m in cmds() if t > max([t_kill, *moving]) and not any(m.data))
        latency = t_zero - t_kill
        print(f"stale fix -> zero command: {latency * 1000:.0f} ms (fix_max_age {age} s)")
        assert latency <= age + 0.15  # the age, one 50 ms tick, DDS and scheduling slack
        assert node.poll() is None  # the node runs on
        # the receiver comes back: the node reconnects (back-off) and estimates again,
        # but the tracks stay stopped: the deadman is still held (true), no new enable
        srv.restart()
        stop_feed.clear()
        feeder = threading.Thread(target=feed, daemon=True)
        feeder.start()
        assert wait_for(srv.accepted.is_set, 10), "node did not reconnect"
        time.sleep(1.0)
        assert not _nonzero(cmds(), t_zero)
        peer.enable = False
        time.sleep(0.3)
        t_en = time.monotonic()
        peer.enable = True
        assert wait_for(lambda: _nonzero(cmds(), t_en), 5), "no restart after re-enable"
        rc, _out, err = stop(node)
        assert rc == 0 and "Traceback" not in err, err
    finally:
        stop_feed.set()
        if node.poll() is None:
            stop(node)
        peer.close()
        srv.close()
    msgs = read_bag(tmp_path / "k.mcap")
    vals = diag_values(msgs["/diagnostics"][-1][1])
    assert int(vals["bad.gnss.disconnects"]) >= 1 and int(vals["watchdog_trips"]) >= 1
