"""Replay through the Navigator estimator; estimate.csv; ROS 2 bags (MCAP) read back."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path as FsPath

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from orchardnav.errors import UserError
from orchardnav.evaluation.replay import ESTIMATE_COLUMNS, replay_log
from orchardnav.geometry.datum import to_geodetic
from orchardnav.io import read_log
from orchardnav.io.bagwriter import (
    TOPIC_COMMANDS,
    TOPIC_FIX,
    TOPIC_FIX_TYPE,
    TOPIC_HEADING,
    TOPIC_JOINTS,
    TOPIC_ODOMETRY,
    TOPIC_REFERENCE,
    TOPIC_TRUTH,
    write_replay_bag,
    write_trial_bag,
)
from orchardnav.io.record import EncoderLog, GnssLog
from orchardnav.io.route_io import write_route_csv
from orchardnav.io.wheel_csv import read_encoder_csv
from orchardnav.paths import row_route
from orchardnav.sensors.fix import FixType
from orchardnav.vehicle.params import TrackedVehicleParams

TRIMBLE = "gpsd-trimble-nmea-rtk.nmea"
DATUM = (46.0664, 11.1211, 0.0)


def read_bag_messages(path: FsPath) -> dict[str, list]:
    """{topic: [(bag time ns, msgtype, message), ...]} read with rosbags' AnyReader."""
    out: dict[str, list] = {}
    ts = get_typestore(Stores.ROS2_HUMBLE)
    with AnyReader([path], default_typestore=ts) as reader:
        for conn, t_ns, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            out.setdefault(conn.topic, []).append((t_ns, conn.msgtype, msg))
    return out


def assert_pd(cov: np.ndarray) -> None:
    assert np.all(np.isfinite(cov))
    assert np.allclose(cov, np.swapaxes(cov, -1, -2), atol=1e-12)
    assert np.all(np.linalg.eigvalsh(cov) > 0.0)


@pytest.fixture(scope="module")
def route():
    return row_route(n_rows=2, row_length=30.0, spacing=3.75, r_min=2.5)


def synthetic(route, noise=0.01, seed=0, with_heading=False):
    """A 1 m/s drive along ``route``: RTK-fixed GNSS at 10 Hz (lat/lon about DATUM) and the
    sprocket speeds that drive it at 50 Hz (nominal slip 0.03)."""
    rng = np.random.default_rng(seed)
    s = np.arange(0.0, route.length, 0.1)
    x, y, h, _ = route.sample(s)
    xo, yo = x + rng.normal(0, noise, s.size), y + rng.normal(0, noise, s.size)
    lat, lon = to_geodetic(xo, yo, DATUM)
    t0 = 1.7e9
    log = GnssLog.from_columns(
        t0 + s,
        lat=lat,
        lon=lon,
        height=np.full(s.size, 0.0),
        fix=np.full(s.size, int(FixType.RTK_FIXED)),
        h_acc=np.full(s.size, noise * math.sqrt(2.0)),  # radial
        heading=h + rng.normal(0, 0.003, s.size) if with_heading else None,
    )
    veh = TrackedVehicleParams()
    te = np.arange(0.0, route.length, 0.02)
    _, _, _, k = route.sample(te)
    w = k * 1.0
    scale = veh.sprocket_radius * (1.0 - 0.03)
    enc = EncoderLog(
        t=t0 + te,
        omega_left=(1.0 - w * veh.track_gauge / 2) / scale,
        omega_right=(1.0 + w * veh.track_gauge / 2) / scale,
        time_base="unix",
    )
    return log, enc, (x, y, h)


@pytest.fixture(scope="module")
def trimble(gnss_file):
    log = read_log(gnss_file(TRIMBLE))
    return log, replay_log(log)


def test_replay_real_trimble_log(trimble):
    log, res = trimble
    assert len(res) == 122  # one estimate per epoch (all have a fix)
    assert np.all(np.isfinite(res.pose)) and np.all(np.isfinite(res.mode_probs))
    assert_pd(res.cov)
    assert np.allclose(res.mode_probs.sum(axis=1), 1.0)
    assert list(res.fix).count(FixType.RTK_FIXED) == 18
    assert list(res.fix).count(FixType.DGPS) == 104
    assert res.datum == pytest.approx(log.datum())
    # RTK-fixed epochs after the 630 s gap: the estimate sits on the fixes
    fixed = res.fix == FixType.RTK_FIXED
    d = np.hypot(res.pose[:, 0] - res.gnss_x, res.pose[:, 1] - res.gnss_y)
    assert np.max(d[fixed]) < 0.02
    # the 630 s gap exceeds the Navigator's max_gap: the filter restarts at the first fix
    # after it with its initial sigma (0.05 m) and tightens from there
    sig = np.sqrt(res.cov[fixed, 0, 0])
    assert sig[0] <= 0.05 + 1e-12 and np.all(sig[1:] < 0.02)
    # DGPS: metre-level fixes, filtered (not worse than the spread of the fixes)
    assert np.median(d[res.fix == FixType.DGPS]) < 1.0
    assert res.counters["time_jump"] == 1  # the 630 s gap
    assert sum(res.counters.values()) == res.counters["gated_position"] + 1


def test_replay_with_encoders_in_time_order(route):
    log, enc, (x, y, h) = synthetic(route, noise=0.01, seed=3)
    res = replay_log(log, encoders=enc, reference=route, datum=DATUM)
    assert res.encoders_used == len(enc)
    assert res.counters["out_of_order"] == 0 and res.counters["duplicate"] == 0
    assert len(res) == len(log) and np.mean(res.accepted) > 0.99
    err = np.hypot(res.pose[:, 0] - x, res.pose[:, 1] - y)
    # the motion model smooths the 1 cm fixes; without encoders it can only follow them
    gnss_only = replay_log(log, reference=route, datum=DATUM)
    err_g = np.hypot(gnss_only.pose[:, 0] - x, gnss_only.pose[:, 1] - y)
    assert np.mean(err[20:]) < 0.8 * np.mean(err_g[20:])
    assert np.mean(err_g[20:]) < 0.02  # GNSS alone: the estimate follows the fixes
    # with encoders the heading is observable: within a few mrad of the truth
    dth = np.abs(np.angle(np.exp(1j * (res.pose[:, 2] - h))))
    assert np.mean(dth[50:]) < 0.01
    assert_pd(res.cov)
    assert_pd(gnss_only.cov)
    # encoders on another clock are refused
    shifted = EncoderLog(t=enc.t - 1e6, omega_left=enc.omega_left, omega_right=enc.omega_right)
    with pytest.raises(UserError, match="overlap"):
        replay_log(log, encoders=shifted, reference=route, datum=DATUM)


def test_replay_bag_reads_back(tmp_path, route, gnss_file):
    log, enc, _ = synthetic(route, with_heading=True)
    res = replay_log(log, encoders=enc, reference=route, datum=DATUM)
    bag = write_replay_bag(res, tmp_path / "replay.mcap", reference=route)
    assert bag.is_file()  # one MCAP file
    msgs = read_bag_messages(bag)
    types = {topic: {m[1] for m in v} for topic, v in msgs.items()}
    assert types == {
        TOPIC_ODOMETRY: {"nav_msgs/msg/Odometry"},
        TOPIC_FIX: {"sensor_msgs/msg/NavSatFix"},
        TOPIC_FIX_TYPE: {"std_msgs/msg/UInt8"},
        TOPIC_HEADING: {"sensor_msgs/msg/Imu"},
        TOPIC_REFERENCE: {"nav_msgs/msg/Path"},
        TOPIC_COMMANDS: {"std_msgs/msg/Float64MultiArray"},
    }
    # with a reference the replay commands at 20 Hz, as the vehicle does
    assert res.commands is not None and len(msgs[TOPIC_COMMANDS]) == res.commands.shape[0]
    span = res.commands[-1, 0] - res.commands[0, 0]
    assert res.commands.shape[0] == round(span * 20) + 1 and np.all(np.isfinite(res.commands))
    assert len(msgs[TOPIC_ODOMETRY]) == len(res)
    assert len(msgs[TOPIC_FIX]) == len(log)
    assert len(msgs[TOPIC_HEADING]) == len(log)
    assert len(msgs[TOPIC_REFERENCE]) == 1
    # odometry: pose, yaw and the 6x6 covariance of the estimate
    t_ns, _, odo = msgs[TOPIC_ODOMETRY][10]
    assert t_ns == round(res.t[10] * 1e9)
    assert odo.header.frame_id == "map" and odo.child_frame_id == "base_link"
    p = odo.pose.pose
    assert (p.position.x, p.position.y) == pytest.approx(tuple(res.pose[10, :2]))
    yaw = 2.0 * math.atan2(p.orientation.z, p.orientation.w)
    assert math.remainder(yaw - res.pose[10, 2], 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    c6 = np.asarray(odo.pose.covariance).reshape(6, 6)
    ix = [0, 1, 5]
    assert np.allclose(c6[np.ix_(ix, ix)], res.cov[10])
    # reference path: every sample, once
    ref = msgs[TOPIC_REFERENCE][0][2]
    assert len(ref.poses) == len(route)
    assert ref.poses[-1].pose.position.x == pytest.approx(route.x[-1])
    # fixes: time order and round trip through the log reader (fix type, accuracy, heading)
    for v in msgs.values():
        times = [m[0] for m in v]
        assert times == sorted(times)
    assert msgs[TOPIC_REFERENCE][0][0] == min(m[0] for v in msgs.values() for m in v)
    back = read_log(bag)
    assert len(back) == len(log)
    assert np.array_equal(back.fix, log.fix)
    assert np.allclose(back.lat, log.lat, atol=1e-12)
    assert np.allclose(back.h_acc, log.h_acc)
    dh = np.angle(np.exp(1j * (back.heading - log.heading)))
    assert np.allclose(dh, 0.0, atol=1e-9)
    # a directory target is a ROS 2 bag directory; an existing target is refused
    d = write_replay_bag(res, tmp_path / "replay_dir")
    assert (d / "metadata.yaml").is_file() and (d / "replay_dir.mcap").is_file()
    assert len(read_bag_messages(d)[TOPIC_ODOMETRY]) == len(res)
    with pytest.raises(UserError, match="exists"):
        write_replay_bag(res, tmp_path / "replay.mcap")


def test_replay_bag_of_the_real_log(tmp_path, trimble):
    log, res = trimble
    bag = write_replay_bag(res, tmp_path / "trimble.mcap")
    msgs = read_bag_messages(bag)
    assert set(msgs) == {TOPIC_ODOMETRY, TOPIC_FIX, TOPIC_FIX_TYPE}  # no heading, no path
    assert len(msgs[TOPIC_ODOMETRY]) == 122 and len(msgs[TOPIC_FIX]) == 122
    back = read_log(bag)
    assert back.summary()["fix_types"] == log.summary()["fix_types"]
    assert np.allclose(back.t, log.t, atol=1e-9)


def test_trial_bag_from_a_simulated_run(tmp_path):
    import dataclasses

    from orchardnav.sim.loop import run_closed_loop
    from orchardnav.sim.methods import get_methods
    from orchardnav.sim.scenario import load_scenario

    sc = load_scenario("vineyard")
    sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=6.0))
    res = run_closed_loop(sc, get_methods(["proposed"]), [0], record={0})
    series = res.runs["proposed"].series[0]
    d = series.data
    bag = write_trial_bag(series, tmp_path / "trial.mcap", reference=res.path)
    msgs = read_bag_messages(bag)
    n = d["t"].size
    epochs = int(np.sum(d["fix"] >= 0))
    assert 0 < epochs < n
    assert len(msgs[TOPIC_ODOMETRY]) == n
    assert len(msgs[TOPIC_TRUTH]) == n
    assert len(msgs[TOPIC_JOINTS]) == len(msgs[TOPIC_COMMANDS]) == n
    assert len(msgs[TOPIC_FIX]) == len(msgs[TOPIC_FIX_TYPE]) == epochs
    assert len(msgs[TOPIC_HEADING]) == int(np.sum(np.isfinite(d["z_theta"])))
    assert len(msgs[TOPIC_REFERENCE]) == 1
    odo = msgs[TOPIC_ODOMETRY][-1][2]
    assert odo.pose.pose.position.x == pytest.approx(d["x_est"][-1])
    cmd = msgs[TOPIC_COMMANDS][-1][2]
    assert list(cmd.data) == [d["u_left"][-1], d["u_right"][-1]]  # full precision
    js = msgs[TOPIC_JOINTS][3][2]
    assert list(js.name) == ["left_sprocket_joint", "right_sprocket_joint"]
    assert list(js.velocity) == [d["enc_left"][3], d["enc_right"][3]]
    back = read_log(bag)
    assert len(back) == epochs
    fixes = d["fix"][d["fix"] >= 0].astype(int)
    assert np.array_equal(back.fix, fixes)  # exact, through /gnss/fix_type
    e, n_, _ = back.to_enu(*(46.0, 11.0, 200.0))  # the placeholder SIM_DATUM
    ok = fixes > 0
    assert np.allclose(e[ok], d["z_x"][d["fix"] >= 0][ok], atol=1e-3)
    assert np.allclose(n_[ok], d["z_y"][d["fix"] >= 0][ok], atol=1e-3)


def test_run_bag_replays_to_its_own_commands_and_estimates(tmp_path):
    """Replay = vehicle: a record of a simulated trial (run --bag) read back and replayed
    through a fresh Navigator gives /odometry/filtered and /track_controller/commands to
    1e-6 at every stamp (m, rad, rad/s), for a stateless and a stateful controller."""
    import dataclasses

    from orchardnav.evaluation.replay import replay_record
    from orchardnav.io.navrecord import read_nav_record
    from orchardnav.sim.loop import run_closed_loop
    from orchardnav.sim.methods import get_methods
    from orchardnav.sim.record import write_run_bags
    from orchardnav.sim.scenario import load_scenario

    sc = load_scenario("circle")  # turning all the time
    sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=30.0))
    res = run_closed_loop(sc, get_methods(["proposed", "mpc"]), [7], record={0})
    for bag in write_run_bags(res, tmp_path / "bags"):
        rec = read_nav_record(bag)
        d = res.runs[rec.meta["method"]].series[0].data
        assert rec.commands.shape[0] == d["t"].size == rec.encoders.shape[0]
        assert rec.gnss.shape[0] == int(np.sum(d["fix"] >= 0))
        np.testing.assert_array_equal(rec.gnss[:, 4], d["fix"][d["fix"] >= 0])
        np.testing.assert_allclose(rec.gnss[:, 5], d["h_acc"][d["fix"] >= 0], rtol=1e-15)
        rr = replay_record(rec)
        assert rr.path_source == "meta route" and rr.compared == d["t"].size
        assert rr.max_command_diff < 1e-6 and rr.max_pose_diff < 1e-6
        assert np.median(rr.commands[:, 1] - rr.commands[:, 0]) > 0.3  # it turned left


def test_legacy_topic_names_still_read(tmp_path):
    """Bags of earlier versions (/orchardnav/fix, /orchardnav/odometry, ...) read."""
    from orchardnav.io.bagwriter import BagWriter
    from orchardnav.io.navrecord import read_nav_record

    with BagWriter(tmp_path / "old.mcap") as bw:
        for k in range(5):
            t = 1.0 + 0.1 * k
            bw.navsatfix(t, 46.0, 11.0 + 1e-6 * k, 200.0, 4, 0.01, topic="/orchardnav/fix")
            bw.heading(t, 0.3, topic="/orchardnav/heading")
            bw.odometry(t, 0.08 * k, 0.0, 0.3, np.eye(3) * 1e-4, topic="/orchardnav/odometry")
            bw.joint_states(t, 6.0, 6.0)
    rec = read_nav_record(tmp_path / "old.mcap")
    assert rec.gnss.shape[0] == 5 and rec.odometry.shape[0] == 5
    assert np.allclose(rec.gnss[:, 3], 0.3) and np.all(rec.gnss[:, 4] == FixType.RTK_FIXED)
    assert np.allclose(np.diff(rec.gnss[:, 1]), 0.0775, rtol=0.01)  # 1e-6 deg of longitude
    back = read_log(tmp_path / "old.mcap")
    assert len(back) == 5


def test_read_encoder_csv(tmp_path):
    f = tmp_path / "enc.csv"
    f.write_text("# wheel speeds\nT;Omega_Left;omega_right\n0.0;1.0;1.1\n0.02;1.5;1.6\n")
    enc = read_encoder_csv(f)
    assert list(enc.t) == [0.0, 0.02] and list(enc.omega_right) == [1.1, 1.6]
    for text, frag in (
        ("", "empty"),
        ("t,omega_left\n0,1\n", "omega_right"),
        ("t,omega_left,omega_right\n0,1,x\n", "line 2"),
        ("t,omega_left,omega_right\n", "no samples"),
    ):
        f.write_text(text)
        with pytest.raises(UserError, match=frag):
            read_encoder_csv(f)
    with pytest.raises(UserError, match="no such file"):
        read_encoder_csv(tmp_path / "nope.csv")


# ------------------------------------------------------------------------------ CLI
def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "orchardnav", *args], capture_output=True, text=True, timeout=300
    )


def assert_one_line_error(proc: subprocess.CompletedProcess, *fragments: str) -> None:
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: ") and "Traceback" not in proc.stderr + proc.stdout
    for f in fragments:
        assert f in lines[0], lines[0]


def test_cli_replay_with_encoders_and_reference(tmp_path, route):
    log, enc, _ = synthetic(route)
    track = log.to_csv(tmp_path / "drive.csv")
    enc_csv = tmp_path / "enc.csv"
    with open(enc_csv, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "omega_left", "omega_right"])
        for row in zip(enc.t, enc.omega_left, enc.omega_right, strict=True):
            w.writerow([repr(float(v)) for v in row])
    ref = write_route_csv(route, tmp_path / "route.csv", DATUM)
    out = tmp_path / "out"
    proc = cli(
        "replay", str(track), "--encoders", str(enc_csv), "--reference", str(ref),
        "--out", str(out), "--json",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["estimates"] == len(log) and summary["encoder_samples"] == len(enc)
    assert summary["method"] == "proposed"
    with open(out / "estimate.csv") as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    assert head[: len(ESTIMATE_COLUMNS)] == list(ESTIMATE_COLUMNS)
    assert head[len(ESTIMATE_COLUMNS) :] == ["mu_firm", "mu_soft", "mu_turn-skid"]
    assert len(rows) == len(log) + 1
    data = np.array(rows[1:], dtype=float)
    assert np.all(np.isfinite(data))
    cov = data[:, [4, 5, 5, 6]].reshape(-1, 2, 2)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    msgs = read_bag_messages(out / "replay.mcap")
    assert len(msgs[TOPIC_REFERENCE]) == 1 and len(msgs[TOPIC_ODOMETRY]) == len(log)
    assert json.loads((out / "summary.json").read_text())["estimates"] == len(log)


def test_cli_replay_real_log_and_errors(tmp_path, gnss_file):
    out = tmp_path / "trimble"
    proc = cli("replay", str(gnss_file(TRIMBLE)), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "gnss-only" in proc.stdout and "122" in proc.stdout
    for name in ("estimate.csv", "replay.mcap", "summary.json"):
        assert (out / name).stat().st_size > 0
    # errors: one line, exit 2
    assert_one_line_error(cli("replay", str(tmp_path / "missing.log")), "missing.log")
    (tmp_path / "empty.nmea").write_bytes(b"")
    assert_one_line_error(cli("replay", str(tmp_path / "empty.nmea")))
    bad_enc = tmp_path / "enc.csv"
    bad_enc.write_text("time,left,right\n0,1,1\n")
    assert_one_line_error(
        cli("replay", str(gnss_file(TRIMBLE)), "--encoders", str(bad_enc), "--out", str(out)),
        "omega_left",
    )


def test_replay_feeds_per_axis_accuracy(monkeypatch, route):
    """GnssLog.h_acc is radial; the Navigator takes a per-axis sigma: h_acc / sqrt(2)."""
    from orchardnav import runtime

    seen: list[tuple[float, float]] = []
    original = runtime.Navigator.add_gnss

    def spy(self, t, x, y, heading=float("nan"), fix=4, h_acc=float("nan"), **kw):
        seen.append((t, h_acc))
        return original(self, t, x, y, heading, fix, h_acc, **kw)

    monkeypatch.setattr(runtime.Navigator, "add_gnss", spy)
    log, _, _ = synthetic(route, noise=0.02)
    replay_log(log, reference=route, datum=DATUM)
    got = np.array([h for _, h in seen])
    assert got.size == len(log)
    assert np.allclose(got, log.h_acc / math.sqrt(2.0))
    assert np.allclose(got, 0.02)
