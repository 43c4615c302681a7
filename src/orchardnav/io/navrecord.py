"""Read a navigation record: a bag of what a navigator received and sent.

Written by ``orchardnav run --bag`` (and the vehicle node's ``--record``) with the topics
of specification §11 (:mod:`orchardnav.io.bagwriter`); bags of earlier versions with the
``/orchardnav/*`` names read too (:data:`~orchardnav.io.bagwriter.LEGACY_TOPICS`).

What a replay needs, at full precision: the encoder readings (``/joint_states``), the
GNSS epochs (``/gnss/fix`` with ``/gnss/fix_type`` and ``/gnss/heading`` of the same
stamp: ENU position about the record's datum, computed with the message's altitude, the
receiver's per-axis sigma ``sqrt(position_covariance[0])``, heading and its sigma), the
commands (``/track_controller/commands``), the estimates (``/odometry/filtered``), the
path (``/orchardnav/path``) and the metadata (``/orchardnav/meta``, JSON).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from orchardnav._types import Array
from orchardnav.errors import UserError
from orchardnav.io import bagwriter as bw
from orchardnav.sensors.fix import FixType


@dataclass(frozen=True, eq=False)
class NavRecord:
    """The inputs and outputs of one navigator, time-stamped [s] (ENU m, rad, rad/s).

    ``gnss``: columns t, x, y, heading, fix, h_acc (per axis), heading_acc (NaN unknown),
    one row per epoch. ``encoders``: t, left, right. ``commands``: t, left, right.
    ``odometry``: t, x, y, theta; ``odometry_cov`` (K, 3, 3). ``path``: (M, 3) x, y,
    heading of the recorded reference, or None. ``meta``: the metadata dict ({} if none).
    """

    source: str
    gnss: Array
    encoders: Array
    commands: Array
    odometry: Array
    odometry_cov: Array
    path: Array | None
    meta: dict[str, Any] = field(default_factory=dict)
    datum: tuple[float, float, float] | None = None

    def summary(self) -> dict[str, Any]:
        return {
            "source": self.source,
            "gnss_epochs": int(self.gnss.shape[0]),
            "encoder_readings": int(self.encoders.shape[0]),
            "commands": int(self.commands.shape[0]),
            "estimates": int(self.odometry.shape[0]),
            "path_samples": 0 if self.path is None else int(self.path.shape[0]),
            "meta": sorted(self.meta),
        }


def _stamp(msg: Any) -> int:
    st = msg.header.stamp
    return int(st.sec) * 10**9 + int(st.nanosec)


def _yaw(q: Any) -> float:
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def is_nav_record(path: str | os.PathLike[str]) -> bool:
    """True when the bag holds navigator inputs with the vehicle's topic names (or the old ones)."""
    try:
        topics = set(bw.bag_topics(path))
    except Exception:
        return False
    names = {bw.LEGACY_TOPICS.get(t, t) for t in topics}
    return bw.TOPIC_FIX in names and (bw.TOPIC_JOINTS in names or bw.TOPIC_META in names)


def read_nav_record(path: str | os.PathLike[str]) -> NavRecord:
    """Read a navigation record (module docstring). A bag without ``/gnss/fix`` is a
    :class:`UserError`."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from orchardnav.geometry.frames import geodetic_to_enu
    from orchardnav.io.rosbag import navsat_fix_type

    p = FsPath(path)
    if not p.exists():
        raise UserError(f"{p}: no such file or directory")
    fixes: dict[int, tuple[float, float, float, int, float]] = {}
    fix_type: dict[int, int] = {}
    heads: dict[int, tuple[float, float]] = {}
    enc: list[tuple[int, float, float]] = []
    cmds: list[tuple[int, float, float]] = []
    odo: list[tuple[int, float, float, float, Array]] = []
    ref: Array | None = None
    meta: dict[str, Any] = {}
    try:
        reader = AnyReader([p], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:
        raise UserError(f"{p}: not a readable ROS bag ({exc})") from None
    try:
        for conn, _t_ns, raw in reader.messages():
            topic = bw.LEGACY_TOPICS.get(conn.topic, conn.topic)
            typ = conn.msgtype
            msg = reader.deserialize(raw, typ)
            if topic == bw.TOPIC_FIX and typ == bw.NAVSATFIX:
                cov = np.asarray(msg.position_covariance, dtype=float)
                known = int(msg.position_covariance_type) > 0 and cov[0] > 0
                sig = math.sqrt(cov[0]) if known else math.nan
                code = navsat_fix_type(int(msg.status.status), list(cov), 0, 0.05)
                fixes[_stamp(msg)] = (
                    float(msg.latitude),
                    float(msg.longitude),
                    float(msg.altitude),
                    int(code),
                    sig,
                )
            elif topic == bw.TOPIC_FIX_TYPE:
                # UInt8 has no header: its bag time is the epoch's stamp
                fix_type[int(_t_ns)] = int(msg.data)
            elif topic == bw.TOPIC_HEADING:
                if typ == bw.IMU:
                    oc = np.asarray(msg.orientation_covariance, dtype=float)
                    if oc[0] == -1.0:
                        continue
                    acc = math.sqrt(oc[8]) if oc[8] > 0 else math.nan
                    heads[_stamp(msg)] = (_yaw(msg.orientation), acc)
                else:
                    heads[_stamp(msg)] = (_yaw(msg.quaternion), math.nan)
            elif topic == bw.TOPIC_JOINTS:
                names = list(msg.name)
                vel = np.asarray(msg.velocity, dtype=float)
                try:
                    il, ir = (names.index(n) for n in bw.JOINT_NAMES)
                except ValueError:
                    left = [i for i, n in enumerate(names) if "left" in n]
                    right = [i for i, n in enumerate(names) if "right" in n]
                    if len(left) != 1 or len(right) != 1:
                        continue
                    il, ir = left[0], right[0]
                if max(il, ir) < vel.size:
                    enc.append((_stamp(msg), float(vel[il]), float(vel[ir])))
            elif topic == bw.TOPIC_COMMANDS:
                data = np.asarray(msg.data, dtype=float)
                if data.size >= 2:
                    cmds.append((int(_t_ns), float(data[0]), float(data[1])))
            elif topic == bw.TOPIC_ODOMETRY:
                pose = msg.pose.pose
                c6 = np.asarray(msg.pose.covariance, dtype=float).reshape(6, 6)
                ix = [0, 1, 5]
                odo.append(
                    (
                        _stamp(msg),
                        float(pose.position.x),
                        float(pose.position.y),
                        _yaw(pose.orientation),
                        c6[np.ix_(ix, ix)],
                    )
                )
            elif topic == bw.TOPIC_REFERENCE and typ == bw.PATH:
                pts = [(ps.pose.position, ps.pose.orientation) for ps in msg.poses]
                ref = np.array([(float(q.x), float(q.y), _yaw(o)) for q, o in pts]).reshape(-1, 3)
            elif topic == bw.TOPIC_META and typ == bw.STRING:
                try:
                    meta = json.loads(msg.data)
                except ValueError:
                    raise UserError(f"{p}: {bw.TOPIC_META} is not JSON") from None
    finally:
        reader.close()
    if not fixes and not heads:
        raise UserError(f"{p}: no {bw.TOPIC_FIX} messages: not a navigation record")
    datum = tuple(float(v) for v in meta["datum"]) if "datum" in meta else None
    stamps = sorted(set(fixes) | set(heads))
    rows = []
    geo = [(s, fixes[s]) for s in stamps if s in fixes and math.isfinite(fixes[s][0])]
    if datum is None and geo:
        lat0, lon0, h0 = geo[0][1][:3]
        datum = (lat0, lon0, h0 if math.isfinite(h0) else 0.0)
    for s in stamps:
        lat, lon, alt, code, sig = fixes.get(s, (math.nan, math.nan, math.nan, 0, math.nan))
        code = fix_type.get(s, code)
        x = y = math.nan
        if math.isfinite(lat) and math.isfinite(lon) and datum is not None:
            h = alt if math.isfinite(alt) else datum[2]
            e, n, _ = geodetic_to_enu(lat, lon, h, *datum)
            x, y = float(e), float(n)
        hd, hacc = heads.get(s, (math.nan, math.nan))
        if not (math.isfinite(x) and math.isfinite(y)):
            code = min(code, int(FixType.NONE)) if s not in fix_type else code
        rows.append((s / 1e9, x, y, hd, float(code), sig, hacc))
    gnss = np.array(rows, dtype=float).reshape(-1, 7)
    enc_a = np.array([(s / 1e9, a, b) for s, a, b in sorted(enc)]).reshape(-1, 3)
    cmd_a = np.array([(s / 1e9, a, b) for s, a, b in sorted(cmds)]).reshape(-1, 3)
    odo.sort(key=lambda r: r[0])
    odo_a = np.array([(s / 1e9, x, y, th) for s, x, y, th, _ in odo]).reshape(-1, 4)
    odo_c = np.array([c for *_, c in odo]).reshape(-1, 3, 3)
    return NavRecord(str(p), gnss, enc_a, cmd_a, odo_a, odo_c, ref, meta, datum)


__all__ = ["NavRecord", "is_nav_record", "read_nav_record"]
