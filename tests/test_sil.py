"""Software in the loop: ``orchardnav sil`` = ``sim-vehicle`` + ``node``, two processes on
loopback DDS (127.0.0.1, multicast off), and an independent ROS 2 peer beside them.

The peer is plain cyclonedds with hand-written IDL types under the ROS 2 wire names
(``rt/<topic>``, ``<pkg>::msg::dds_::<Type>_``) — neither rosbags nor orchardnav's type
builder — so what it decodes is what a ROS 2 node on the domain would see.
"""

# no "from __future__ import annotations": cyclonedds resolves the IDL field types

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np
import pytest

pytest.importorskip("cyclonedds", reason="cyclonedds (orchardnav[ros2]) not installed")

import cyclonedds.idl.types as t
from cyclonedds.idl import IdlStruct

from node_support import loopback_env, wait_for

DOMAIN = 100 + os.getpid() % 100  # apart from other test runs on this machine


# --- ROS 2 Humble message types, written out by hand ------------------------------------
@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: t.int32
    nanosec: t.uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: t.float64
    y: t.float64
    z: t.float64


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: t.float64
    y: t.float64
    z: t.float64
    w: t.float64


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point
    orientation: Quaternion


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose
    covariance: t.array[t.float64, 36]


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: t.float64
    y: t.float64
    z: t.float64


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3
    angular: Vector3


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist
    covariance: t.array[t.float64, 36]


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header
    child_frame_id: str
    pose: PoseWithCovariance
    twist: TwistWithCovariance


@dataclass
class MultiArrayDimension(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayDimension_"):
    label: str
    size: t.uint32
    stride: t.uint32


@dataclass
class MultiArrayLayout(IdlStruct, typename="std_msgs::msg::dds_::MultiArrayLayout_"):
    dim: t.sequence[MultiArrayDimension]
    data_offset: t.uint32


@dataclass
class Float64MultiArray(IdlStruct, typename="std_msgs::msg::dds_::Float64MultiArray_"):
    layout: MultiArrayLayout
    data: t.sequence[t.float64]


class RosPeer:
    """A plain cyclonedds participant reading ``odometry/filtered`` and
    ``track_controller/commands`` (reliable, as a ROS 2 subscriber with default QoS)."""

    def __init__(self, domain: int) -> None:
        from cyclonedds.domain import DomainParticipant
        from cyclonedds.qos import Policy, Qos
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic

        os.environ["CYCLONEDDS_URI"] = loopback_env()["CYCLONEDDS_URI"]
        self.dp = DomainParticipant(domain)
        qos = Qos(Policy.Reliability.Reliable(100_000_000), Policy.History.KeepLast(10))
        self.readers = {
            "odometry/filtered": DataReader(
                self.dp, Topic(self.dp, "rt/odometry/filtered", Odometry), qos
            ),
            "track_controller/commands": DataReader(
                self.dp, Topic(self.dp, "rt/track_controller/commands", Float64MultiArray), qos
            ),
        }
        self.got: dict[str, list] = {k: [] for k in self.readers}
        self._stop = threading.Event()
        self.th = threading.Thread(target=self._run, daemon=True)
        self.th.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            for k, r in self.readers.items():
                typ = Odometry if k == "odometry/filtered" else Float64MultiArray
                for s in r.take(64):
                    if isinstance(s, typ):  # not a writer's dispose/unregister
                        self.got[k].append(s)
            time.sleep(0.01)

    def close(self) -> None:
        self._stop.set()
        self.th.join(2.0)
        self.readers.clear()
        self.dp = None


def _sil(args: list[str], **kw):
    return [sys.executable, "-m", "orchardnav", "sil", *args, "--domain-id", str(DOMAIN)]


def _in_process(
    name: str, seeds: list[int], duration: float | None = None, method: str = "proposed"
) -> dict:
    import dataclasses

    from orchardnav.evaluation.summary import build_summary
    from orchardnav.sim.loop import run_closed_loop
    from orchardnav.sim.methods import get_methods
    from orchardnav.sim.scenario import load_scenario

    sc = load_scenario(name)
    if duration is not None:
        sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=duration))
    return build_summary(run_closed_loop(sc, get_methods([method]), seeds), seeds[0])


def _straight(tmp_path, duration: float = 70.0) -> str:
    """The built-in straight scenario cut to ``duration`` [s] (past its wet patch at
    50-65 m): the same trial's first part, a shorter test."""
    from orchardnav.sim.scenario import builtin_text

    text = builtin_text("straight")
    assert "duration = 120.0" in text
    f = tmp_path / "straight.toml"
    f.write_text(text.replace("duration = 120.0", f"duration = {duration}"))
    return str(f)


@pytest.mark.slow
def test_sil_straight_lockstep_equals_the_in_process_run_and_a_ros_peer_listens(tmp_path):
    peer = RosPeer(DOMAIN)
    sc = _straight(tmp_path)
    try:
        p = subprocess.run(
            _sil([sc, "--seed", "0", "--json", "--out", str(tmp_path / "sil")]),
            capture_output=True, text=True, timeout=400, env=loopback_env(),
        )  # fmt: skip
    finally:
        peer.close()
    assert p.returncode == 0, p.stderr
    sil = json.loads(p.stdout)
    ref = _in_process(sc, [0])
    a, b = sil["methods"]["proposed"]["trials"][0], ref["methods"]["proposed"]["trials"][0]
    assert a["lateral"]["rmse"] == pytest.approx(b["lateral"]["rmse"], abs=1e-6)
    assert a["lateral"]["max"] == pytest.approx(b["lateral"]["max"], abs=1e-6)
    assert a["heading"]["max"] == pytest.approx(b["heading"]["max"], abs=1e-6)
    for key in ("finished", "time_s", "gnss", "safety", "rejected", "seed"):
        assert a[key] == b[key], key
    assert set(sil) - {"sil"} == set(ref) | {"wall_time_s", "outputs"}
    t = sil["sil"]
    assert t["mode"] == "lockstep" and t["periods"] == round(a["time_s"] / 0.05) + 1
    assert t["commands_received"] == t["periods"]
    # an order of magnitude only: the measurement itself (1.2-1.6 ms on an idle machine) is
    # benchmarks/sil_realtime.py's; a loaded machine must not fail this test
    assert 0 < t["overhead_ms"]["median"] < 50.0, t["overhead_ms"]
    assert 0 < t["node_input_to_command_ms"]["median"] < t["exchange_ms"]["median"]
    # the independent peer: well-formed odometry and commands while the SIL ran
    odo, cmd = peer.got["odometry/filtered"], peer.got["track_controller/commands"]
    assert len(odo) > 1000 and len(cmd) > 1000
    for m in odo[::100]:
        assert m.header.frame_id == "map" and m.child_frame_id == "base_link"
        q = m.pose.pose.orientation
        assert math.isclose(q.x**2 + q.y**2 + q.z**2 + q.w**2, 1.0, abs_tol=1e-9)
        c = np.array(m.pose.covariance).reshape(6, 6)
        assert c[0, 0] > 0 and c[1, 1] > 0 and np.allclose(c, c.T)
        assert -1.0 <= m.pose.pose.position.x <= 131.0 and abs(m.pose.pose.position.y) < 1.0
    assert all(len(m.data) == 2 and all(math.isfinite(v) for v in m.data) for m in cmd)
    assert sum(1 for m in cmd if min(m.data) > 1.0) > 1000  # driving forward
    assert list(cmd[-1].data) == [0.0, 0.0]  # the node's final command


@pytest.mark.slow
def test_sil_lockstep_with_the_gyro_equals_the_in_process_run(tmp_path):
    """proposed+imu: the vehicle publishes imu/data, the node fuses it (one pipeline)."""
    sc = _straight(tmp_path)
    p = subprocess.run(
        _sil([sc, "--seed", "100000", "--json", "--method", "proposed+imu",
              "--out", str(tmp_path / "sil")]),
        capture_output=True, text=True, timeout=400, env=loopback_env(),
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    sil = json.loads(p.stdout)
    ref = _in_process(sc, [100000], method="proposed+imu")
    a = sil["methods"]["proposed+imu"]["trials"][0]
    b = ref["methods"]["proposed+imu"]["trials"][0]
    assert a["lateral"]["rmse"] == pytest.approx(b["lateral"]["rmse"], abs=1e-6)
    assert a["heading"]["max"] == pytest.approx(b["heading"]["max"], abs=1e-6)
    for key in ("finished", "time_s", "gnss", "safety", "rejected"):
        assert a[key] == b[key], key
    # (a node that dropped imu/data would not give the in-process trial: the gyro moves
    # the estimate, tests/test_gyro.py)


def _pids(proc: subprocess.Popen, lines: list[str]) -> tuple[int, int]:
    def reader() -> None:
        for ln in proc.stderr:
            lines.append(ln)

    threading.Thread(target=reader, daemon=True).start()
    assert wait_for(lambda: any("pid" in ln for ln in lines), 60), lines
    words = next(ln for ln in lines if "pid" in ln).replace(",", " ").split()
    return int(words[words.index("sim-vehicle") + 2]), int(words[words.index("node") + 2])


@pytest.mark.parametrize(
    ("victim", "sig"), [("sim-vehicle", signal.SIGKILL), ("node", signal.SIGTERM)]
)
@pytest.mark.slow
def test_killing_either_process_stops_the_other_and_the_tracks(tmp_path, victim, sig):
    peer = RosPeer(DOMAIN)
    proc = subprocess.Popen(
        _sil(["straight", "--out", str(tmp_path / "k")]),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=loopback_env(),
    )  # fmt: skip
    lines: list[str] = []
    try:
        sim_pid, node_pid = _pids(proc, lines)
        moving = lambda: sum(1 for m in peer.got["track_controller/commands"] if min(m.data) > 1)  # noqa: E731
        assert wait_for(lambda: moving() > 40, 90), "the vehicle never drove"
        os.kill(sim_pid if victim == "sim-vehicle" else node_pid, sig)
        rc = proc.wait(30)
        time.sleep(0.5)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        peer.close()
    err = [ln.strip() for ln in lines if ln.strip()]
    assert rc == 1, err
    assert err[-1].startswith(f"error: sil: the {victim} (pid ") and "died mid-run" in err[-1]
    assert "Traceback" not in "".join(lines)
    other = node_pid if victim == "sim-vehicle" else sim_pid
    with pytest.raises(ProcessLookupError):
        os.kill(other, 0)  # stopped (and reaped) by sil
    assert list(peer.got["track_controller/commands"][-1].data) == [0.0, 0.0]


def test_enu_to_latlon_round_trips_through_the_nodes_conversion():
    from orchardnav.io.bagwriter import SIM_DATUM
    from orchardnav.io.route_io import to_enu
    from orchardnav.node.sim_vehicle import enu_to_latlon

    for x, y in [(0.0, 0.0), (130.0, 2.0), (100.0, 13.1), (-20.0, -7.5)]:
        lat, lon = enu_to_latlon(x, y, SIM_DATUM)
        e, n = to_enu(lat, lon, SIM_DATUM)
        assert abs(float(e) - x) < 3e-9 and abs(float(n) - y) < 3e-9


def test_nmea_epoch_parses_back_with_the_receiver_parser():
    from orchardnav.io.bagwriter import SIM_DATUM
    from orchardnav.io.nmea import parse_nmea_bytes
    from orchardnav.io.route_io import to_enu
    from orchardnav.node.sim_vehicle import enu_to_latlon, nmea_epoch

    lat, lon = enu_to_latlon(12.5, -3.25, SIM_DATUM)
    raw = nmea_epoch(0.1, lat, lon, 4, 0.012, 0.3) + nmea_epoch(0.2, lat, lon, 3, 0.2, math.nan)
    log = parse_nmea_bytes(raw)
    e, n = to_enu(np.asarray(log.lat), np.asarray(log.lon), SIM_DATUM)
    np.testing.assert_allclose(e, 12.5, atol=5e-5)  # 1e-8 arc minutes
    np.testing.assert_allclose(n, -3.25, atol=5e-5)
    assert list(log.fix) == [4, 3]
    np.testing.assert_allclose(log.h_acc, [0.012 * math.sqrt(2), 0.2 * math.sqrt(2)], rtol=1e-3)
    assert abs(log.heading[0] - 0.3) < 1e-6 and math.isnan(log.heading[1])


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["sil", "no-such-scenario"], "no-such-scenario"),
        (["sil", "straight", "--transport", "nmea"], "--realtime"),
        (["sim-vehicle", "straight", "--lockstep", "--nmea-port", "0"], "--lockstep"),
    ],
)
def test_bad_sil_arguments_are_one_line_errors(args, needle):
    p = subprocess.run(
        [sys.executable, "-m", "orchardnav", *args, "--domain-id", str(DOMAIN)],
        capture_output=True, text=True, timeout=60, env=loopback_env(),
    )  # fmt: skip
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1 and needle in lines[0], p.stderr
    assert lines[0].startswith("error: ")
