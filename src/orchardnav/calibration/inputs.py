"""Calibration inputs: a GNSS log plus encoders (and commands), or one ROS 2 bag.

* GNSS: any log :func:`orchardnav.io.detect.read_log` reads (NMEA, UBX, CSV, bag). Only
  RTK-fixed epochs are used for positions; every finite heading is used. Sigmas come from
  the receiver (``h_acc / sqrt(2)`` per axis, ``heading_acc``) when given, else
  :data:`DEFAULT_SIGMA_POS` / :data:`DEFAULT_SIGMA_HEAD`.
* Encoders: ``--encoders`` CSV (``t, omega_left, omega_right``; the reader of
  :mod:`orchardnav.evaluation.replay`), or the bag's JointState.
* Commands: ``--commands`` CSV (``t, left, right`` [s, rad/s]), or the bag's
  ``track_controller/commands`` (Float64MultiArray ``[left, right]``, stamped with the bag
  receive time: the message has no header).
* Bags (specification §11 names, each an option): ``/gnss/fix`` (NavSatFix), ``/gnss/heading``
  (QuaternionStamped or Imu, ENU yaw), ``/joint_states`` (``left_sprocket_joint``,
  ``right_sprocket_joint`` velocities), ``/track_controller/commands``. A topic is found by
  its exact name, else as the single topic ending in that name (a namespace), else under
  its legacy ``/orchardnav/...`` name (bags written before specification §11).

:func:`check_drive` turns what makes a drive useless into one-line :class:`UserError`\\ s:
no encoders, mismatched clocks, too short, no turns.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from orchardnav._types import Array
from orchardnav.calibration.model import DriveData
from orchardnav.errors import UserError
from orchardnav.io.record import EncoderLog, GnssLog
from orchardnav.io.wheel_csv import read_command_csv  # re-exported (moved to io/)

DEFAULT_SIGMA_POS = 0.01  # [m] per axis, RTK fixed, when the log has no accuracy
DEFAULT_SIGMA_HEAD = 0.0035  # [rad] dual-antenna heading, when the log has no accuracy
MIN_DURATION = 60.0  # [s] of RTK-fixed GNSS overlapping the encoders
MIN_DISTANCE = 40.0  # [m] driven
MIN_TURN = math.radians(90.0)  # [rad] turned each way
MAX_CLOCK_OFFSET = 0.25  # [s] largest tolerated lag between GNSS and encoder speed


@dataclass(frozen=True)
class BagTopics:
    """Topic and joint names of a calibration bag (specification §11 defaults)."""

    fix: str = "/gnss/fix"
    heading: str = "/gnss/heading"
    joints: str = "/joint_states"
    commands: str = "/track_controller/commands"
    left_joint: str = "left_sprocket_joint"
    right_joint: str = "right_sprocket_joint"


_LEGACY = {"/gnss/fix": "/orchardnav/fix", "/gnss/heading": "/orchardnav/heading"}


def _find_topic(topics: dict[str, str], name: str) -> str | None:
    if name in topics:
        return name
    tail = "/" + name.lstrip("/")
    ends = [t for t in topics if t.endswith(tail)]
    if len(ends) == 1:
        return ends[0]
    legacy = _LEGACY.get(name)
    return legacy if legacy in topics else None


def read_calibration_bag(
    path: str | os.PathLike[str], topics: BagTopics | None = None
) -> tuple[GnssLog, EncoderLog | None, tuple[Array, Array, Array] | None]:
    """GNSS log, encoders and commands (t, left, right) from one bag (rosbags AnyReader)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from orchardnav.io.rosbag import navsat_fix_type, quaternion_yaw

    path = Path(path)
    tp = topics or BagTopics()
    if not path.exists():
        raise UserError(f"{path}: no such file or bag directory")
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UserError(f"{path}: not a readable ROS bag ({msg})") from None
    fixes: list[tuple[float, ...]] = []
    heads: list[tuple[float, float, float]] = []
    joints: list[tuple[float, float, float]] = []
    cmds: list[tuple[float, float, float]] = []
    try:
        avail = {c.topic: c.msgtype for c in reader.connections}
        f_t = _find_topic(avail, tp.fix)
        if f_t is None:
            listing = ", ".join(sorted(avail)) or "none"
            raise UserError(f"{path}: no GNSS fix topic {tp.fix!r} (topics: {listing})")
        h_t = _find_topic(avail, tp.heading)
        j_t = _find_topic(avail, tp.joints)
        c_t = _find_topic(avail, tp.commands)
        want = {t for t in (f_t, h_t, j_t, c_t) if t is not None}
        conns = [c for c in reader.connections if c.topic in want]
        for conn, ns, raw in reader.messages(connections=conns):
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception:
                continue
            if conn.topic == c_t:
                data = [float(v) for v in msg.data]
                if len(data) >= 2:
                    cmds.append((ns * 1e-9, data[0], data[1]))
                continue
            st = msg.header.stamp
            t = st.sec + st.nanosec * 1e-9 if (st.sec or st.nanosec) else ns * 1e-9
            if conn.topic == f_t:
                cov = list(msg.position_covariance)
                known = int(msg.position_covariance_type) > 0
                fix = navsat_fix_type(
                    int(msg.status.status), cov, int(msg.position_covariance_type)
                )
                hacc = math.sqrt(cov[0] + cov[4]) if known else math.nan
                fixes.append((t, msg.latitude, msg.longitude, msg.altitude, int(fix), hacc))
            elif conn.topic == h_t:
                q = msg.quaternion if hasattr(msg, "quaternion") else msg.orientation
                yaw = quaternion_yaw(q.x, q.y, q.z, q.w)
                acc = math.nan
                if hasattr(msg, "orientation_covariance"):
                    oc = msg.orientation_covariance
                    if oc[0] == -1:
                        continue
                    acc = math.sqrt(oc[8]) if oc[8] > 0 else math.nan
                if math.isfinite(yaw):
                    heads.append((t, yaw, acc))
            elif conn.topic == j_t:
                names = [str(n) for n in msg.name]
                vel = list(msg.velocity)
                if tp.left_joint in names and tp.right_joint in names and len(vel) == len(names):
                    joints.append(
                        (
                            t,
                            float(vel[names.index(tp.left_joint)]),
                            float(vel[names.index(tp.right_joint)]),
                        )
                    )
    finally:
        reader.close()
    if not fixes:
        raise UserError(f"{path}: no messages on the GNSS fix topic {f_t!r}")
    fx = np.array(sorted(fixes))
    hd = np.array(sorted(heads)).reshape(-1, 3)
    n, m = fx.shape[0], hd.shape[0]
    nan = np.full(n + m, np.nan)
    log = GnssLog.from_columns(
        np.r_[fx[:, 0], hd[:, 0]],
        source=str(path),
        lat=np.r_[fx[:, 1], nan[:m]],
        lon=np.r_[fx[:, 2], nan[:m]],
        height=np.r_[fx[:, 3], nan[:m]],
        fix=np.r_[fx[:, 4], np.zeros(m)].astype(int),
        h_acc=np.r_[fx[:, 5], nan[:m]],
        heading=np.r_[nan[:n], hd[:, 1]],
        heading_acc=np.r_[nan[:n], hd[:, 2]],
    )
    enc = None
    if joints:
        jt = np.array(sorted(joints))
        enc = EncoderLog(t=jt[:, 0], omega_left=jt[:, 1], omega_right=jt[:, 2], source=str(path))
    cm = None
    if cmds:
        ca = np.array(sorted(cmds))
        cm = (ca[:, 0], ca[:, 1], ca[:, 2])
    return log, enc, cm


def load_drive(
    log: str | os.PathLike[str],
    encoders: str | os.PathLike[str] | None = None,
    commands: str | os.PathLike[str] | None = None,
    fmt: str | None = None,
    topics: BagTopics | None = None,
) -> DriveData:
    """Read a calibration drive (see the module docstring) into :class:`DriveData`.

    Raises:
        UserError: unreadable files, no encoders, no RTK-fixed epoch.
    """
    from orchardnav.io.detect import detect_format, read_log
    from orchardnav.sensors.fix import FixType

    log = Path(log)
    found = (fmt or detect_format(log)).lower()
    enc: EncoderLog | None = None
    cmd: tuple[Array, Array, Array] | None = None
    if found == "rosbag":
        gnss, enc, cmd = read_calibration_bag(log, topics)
    else:
        gnss = read_log(log, fmt=found)
    if encoders is not None:
        encoders = Path(encoders)
        if encoders.exists() and detect_format(encoders) == "rosbag":
            _, enc, cmd_b = read_calibration_bag(encoders, topics)
            cmd = cmd if cmd is not None else cmd_b
        else:
            from orchardnav.io.wheel_csv import read_encoder_csv

            enc = read_encoder_csv(encoders)
    if enc is None or len(enc) < 2:
        raise UserError(
            f"{log}: no encoder data; give --encoders CSV (t,omega_left,omega_right) or a bag "
            f"with {(topics or BagTopics()).joints} ({(topics or BagTopics()).left_joint}, "
            f"{(topics or BagTopics()).right_joint})"
        )
    if commands is not None:
        cmd = read_command_csv(commands)
    fixed = gnss.valid & (gnss.fix == FixType.RTK_FIXED)
    if not np.any(fixed):
        raise UserError(f"{log}: no RTK-fixed epoch (calibration needs RTK fixed positions)")
    e, n, _ = gnss.to_enu()
    sig = np.where(
        np.isfinite(gnss.h_acc) & (gnss.h_acc > 0), gnss.h_acc / math.sqrt(2.0), DEFAULT_SIGMA_POS
    )
    hsel = np.isfinite(gnss.heading)
    hs = np.where(
        np.isfinite(gnss.heading_acc) & (gnss.heading_acc > 0), gnss.heading_acc, DEFAULT_SIGMA_HEAD
    )
    te = np.asarray(enc.t, dtype=float)
    order = np.argsort(te, kind="stable")
    keep = np.r_[True, np.diff(te[order]) > 0]
    order = order[keep]
    tp = np.asarray(gnss.t)[fixed]
    po = np.argsort(tp, kind="stable")
    th = np.asarray(gnss.t)[hsel]
    ho = np.argsort(th, kind="stable")
    return DriveData(
        t_enc=te[order],
        omega_left=np.asarray(enc.omega_left, dtype=float)[order],
        omega_right=np.asarray(enc.omega_right, dtype=float)[order],
        t_pos=tp[po],
        x=np.asarray(e)[fixed][po],
        y=np.asarray(n)[fixed][po],
        sigma_pos=np.maximum(sig[fixed][po], 1e-3),
        t_head=th[ho],
        heading=np.asarray(gnss.heading)[hsel][ho],
        sigma_head=np.maximum(hs[hsel][ho], 1e-4),
        t_cmd=None if cmd is None else cmd[0],
        cmd_left=None if cmd is None else cmd[1],
        cmd_right=None if cmd is None else cmd[2],
        source=str(log),
    )


def _turning(data: DriveData, radius: float, gauge: float) -> tuple[float, float]:
    """Total heading change to the left and to the right [rad] (encoders, nominal vehicle),
    summed over 1 s steps so that noise does not add up."""
    dt = np.r_[0.0, np.diff(data.t_enc)]
    dth = radius * (data.omega_right - data.omega_left) * dt / gauge
    th = np.cumsum(dth)
    grid = np.arange(data.t_enc[0], data.t_enc[-1], 1.0)
    if grid.size < 2:
        return 0.0, 0.0
    d = np.diff(np.interp(grid, data.t_enc, th))
    d = d[np.abs(d) > math.radians(2.0)]
    return float(d[d > 0].sum()), float(-d[d < 0].sum())


def clock_offset(data: DriveData, radius: float = 0.15, max_lag: float = 5.0) -> float | None:
    """Lag [s] of the encoder speed behind the GNSS speed (cross-correlation on a 0.1 s grid);
    None when the drive has too little speed variation to tell."""
    t0 = max(data.t_pos[0], data.t_enc[0])
    t1 = min(data.t_pos[-1], data.t_enc[-1])
    if t1 - t0 < 4 * max_lag:
        return None
    grid = np.arange(t0, t1, 0.1)
    gx = np.interp(grid, data.t_pos, data.x)
    gy = np.interp(grid, data.t_pos, data.y)
    v_g = np.hypot(np.gradient(gx, 0.1), np.gradient(gy, 0.1))
    v_g = np.convolve(v_g, np.ones(5) / 5, mode="same")
    v_e = radius * 0.5 * np.abs(np.interp(grid, data.t_enc, data.omega_left + data.omega_right))
    a, b = v_g - v_g.mean(), v_e - v_e.mean()
    if a.std() < 0.05 or b.std() < 0.05:
        return None
    k = int(max_lag / 0.1)
    lags = np.arange(-k, k + 1)
    cc = [
        np.dot(a[max(0, -L) : a.size - max(0, L)], b[max(0, L) : b.size - max(0, -L)]) for L in lags
    ]
    return float(lags[int(np.argmax(cc))] * 0.1)


def check_drive(
    data: DriveData,
    partial: bool = False,
    radius: float = 0.15,
    gauge: float = 0.90,
) -> dict[str, Any]:
    """One-line :class:`UserError` for a drive that cannot calibrate; else a summary dict.

    Checks, in order: the clocks of GNSS and encoders overlap and agree (speed
    cross-correlation within :data:`MAX_CLOCK_OFFSET`), the drive is long enough
    (:data:`MIN_DURATION`, :data:`MIN_DISTANCE`), and it turns both ways (:data:`MIN_TURN`;
    skipped with ``partial``, then unexcited parameters are reported unobservable).
    """
    src = data.source or "log"
    g0, g1 = float(data.t_pos[0]), float(data.t_pos[-1])
    e0, e1 = float(data.t_enc[0]), float(data.t_enc[-1])
    overlap = min(g1, e1) - max(g0, e0)
    if overlap < 0.5 * min(g1 - g0, e1 - e0) or overlap <= 0:
        raise UserError(
            f"{src}: clocks do not match: RTK-fixed GNSS spans t = {g0:.1f}..{g1:.1f} s, the "
            f"encoders {e0:.1f}..{e1:.1f} s (overlap {max(overlap, 0.0):.1f} s); both must be "
            "on one clock"
        )
    lag = clock_offset(data, radius)
    if lag is not None and abs(lag) > MAX_CLOCK_OFFSET:
        raise UserError(
            f"{src}: clocks do not match: the encoder speed lags the GNSS speed by {lag:.1f} s "
            f"(tolerance {MAX_CLOCK_OFFSET} s); put both on one clock"
        )
    if data.has_commands:
        c0, c1 = float(data.t_cmd[0]), float(data.t_cmd[-1])  # type: ignore[index]
        if min(c1, e1) - max(c0, e0) < 0.5 * (e1 - e0):
            raise UserError(
                f"{src}: clocks do not match: the commands span t = {c0:.1f}..{c1:.1f} s, the "
                f"encoders {e0:.1f}..{e1:.1f} s"
            )
    inside = (data.t_pos >= e0) & (data.t_pos <= e1)
    tp = data.t_pos[inside]
    dist = float(np.sum(np.hypot(np.diff(data.x[inside]), np.diff(data.y[inside]))))
    dur = float(tp[-1] - tp[0]) if tp.size > 1 else 0.0
    if dur < MIN_DURATION or dist < MIN_DISTANCE:
        raise UserError(
            f"{src}: drive too short: {dur:.0f} s and {dist:.0f} m of RTK-fixed GNSS with "
            f"encoders; calibration needs >= {MIN_DURATION:.0f} s and {MIN_DISTANCE:.0f} m "
            "(drive the route of `orchardnav route calibration`)"
        )
    left, right = _turning(data, radius, gauge)
    if not partial and (left < MIN_TURN or right < MIN_TURN):
        raise UserError(
            f"{src}: no turns: the drive turns {math.degrees(left):.0f} deg left and "
            f"{math.degrees(right):.0f} deg right, the gauge and lever arm need >= "
            f"{math.degrees(MIN_TURN):.0f} deg each way (drive `orchardnav route calibration`, "
            "or --partial to fit what this drive gives)"
        )
    return {
        "duration_s": dur,
        "distance_m": dist,
        "turn_left_deg": math.degrees(left),
        "turn_right_deg": math.degrees(right),
        "clock_lag_s": lag,
    }


__all__ = [
    "BagTopics",
    "check_drive",
    "clock_offset",
    "load_drive",
    "read_calibration_bag",
    "read_command_csv",
]
