"""ROS bag reader (rosbags ``AnyReader``): ROS 1 ``.bag``, ROS 2 sqlite3 and mcap bags.

A ROS 2 bag is its directory (with ``metadata.yaml``) or a bare ``.db3`` / ``.mcap``
storage file. Message types are taken from the bag (definitions embedded by ROS 1 and by
newer ROS 2 bags), else from the ROS 2 Humble typestore.

Topics (each an option; by default found by type when the bag holds exactly one topic of
that type — with several, a fix or joint topic is a :class:`UserError` listing them, a
heading topic is left out and noted in ``skipped["heading_topic_ambiguous"]``):

* fix: ``sensor_msgs/msg/NavSatFix``. ``status.status`` -> FixType:

  ===============================  =================================================
  NavSatStatus                     FixType
  ===============================  =================================================
  ``STATUS_NO_FIX`` (-1)           NONE (also any fix with a non-finite lat/lon)
  ``STATUS_FIX`` (0)               SINGLE
  ``STATUS_SBAS_FIX`` (1)          DGPS
  ``STATUS_GBAS_FIX`` (2)          RTK_FIXED, unless the covariance is known
                                   (``position_covariance_type`` > 0) and its larger
                                   horizontal sigma exceeds ``float_sigma_threshold``
                                   (default 0.05 m): then RTK_FLOAT. NavSatFix has no
                                   float/fixed flag; drivers publish both as GBAS
                                   (nmea_navsat_driver: covariance = (HDOP * 0.02 m)^2
                                   for quality 4, (HDOP * 4 m)^2 for quality 5).
  other values                     SINGLE
  ===============================  =================================================

  ``h_acc = sqrt(cov_xx + cov_yy)`` when the covariance is known, else NaN; ``height``
  is ``altitude`` (above the WGS-84 ellipsoid per the message definition). A
  ``std_msgs/msg/UInt8`` topic named ``<fix topic>_type`` (orchardnav's ``/gnss/fix_type``,
  specification §11) gives the exact FixType code of the fix with the same time stamp.
* heading: ``geometry_msgs/msg/QuaternionStamped`` (preferred when auto-detecting) or
  ``sensor_msgs/msg/Imu`` orientation, taken as ENU (REP-103/REP-145): yaw =
  atan2(2(wz + xy), 1 - 2(y^2 + z^2)), plus ``heading_offset``. An Imu whose
  ``orientation_covariance[0] == -1`` (no orientation) or a zero quaternion is skipped;
  ``heading_acc = sqrt(orientation_covariance[8])`` when positive. Caution: an Imu topic
  auto-detected is only a GNSS heading if the driver publishes one there.
  A heading is attached to the fix nearest in time within ``heading_tolerance``
  (default 0.05 s); one without such a fix becomes a heading-only row (fix NONE).
* wheels: ``sensor_msgs/msg/JointState`` velocities [rad/s] of ``left_joint`` and
  ``right_joint`` -> :class:`~orchardnav.io.record.EncoderLog`. Without names the joints
  are the single name containing "left" and the single one containing "right".

Time ``t`` is the message ``header.stamp`` (UTC Unix seconds); a zero stamp falls back
to the bag's receive time.
"""

from __future__ import annotations

import math
import os
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from orchardnav.errors import UserError
from orchardnav.io.record import EncoderLog, GnssLog
from orchardnav.sensors.fix import FixType

NAVSATFIX = "sensor_msgs/msg/NavSatFix"
IMU = "sensor_msgs/msg/Imu"
QUATERNION_STAMPED = "geometry_msgs/msg/QuaternionStamped"
JOINT_STATE = "sensor_msgs/msg/JointState"
HEADING_TYPES = (QUATERNION_STAMPED, IMU)


@dataclass(frozen=True)
class BagContents:
    """What :func:`read_bag` found: the GNSS log (None without a fix or heading topic)
    and the wheel speeds (None without a JointState topic)."""

    gnss: GnssLog | None
    encoders: EncoderLog | None
    topics: dict[str, str]


def navsat_fix_type(
    status: int, cov: Iterable[float], cov_type: int, float_sigma_threshold: float = 0.05
) -> FixType:
    """NavSatFix ``status.status`` (+ covariance) -> :class:`FixType` (see module docstring)."""
    if status < 0:
        return FixType.NONE
    if status == 1:
        return FixType.DGPS
    if status == 2:
        c = list(cov)
        if cov_type > 0 and len(c) >= 5:
            sig = math.sqrt(max(c[0], c[4], 0.0)) if all(map(math.isfinite, c[:5])) else 0.0
            if sig > float_sigma_threshold:
                return FixType.RTK_FLOAT
        return FixType.RTK_FIXED
    return FixType.SINGLE


def quaternion_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw [rad] (rotation about +z, ENU) of a quaternion; NaN for a zero/non-finite one."""
    norm = x * x + y * y + z * z + w * w
    if not math.isfinite(norm) or norm < 1e-12:
        return math.nan
    return math.atan2(2.0 * (w * z + x * y), norm - 2.0 * (y * y + z * z))


def _stamp(msg: Any, bag_ns: int) -> float:
    st = msg.header.stamp
    sec, nsec = int(st.sec), int(st.nanosec)
    if sec == 0 and nsec == 0:
        return bag_ns * 1e-9
    return sec + nsec * 1e-9


def _pick(
    topics: dict[str, str], wanted: str | None, types: tuple[str, ...], what: str, path: Path
) -> str | None:
    if wanted is not None:
        if wanted not in topics:
            avail = ", ".join(f"{k} ({v})" for k, v in sorted(topics.items())) or "none"
            raise UserError(f"{path}: no topic {wanted!r} (topics: {avail})")
        if topics[wanted] not in types:
            raise UserError(
                f"{path}: topic {wanted!r} is {topics[wanted]}, expected {' or '.join(types)}"
            )
        return wanted
    for typ in types:
        cands = sorted(k for k, v in topics.items() if v == typ)
        if len(cands) == 1:
            return cands[0]
        if len(cands) > 1:
            raise _Ambiguous(f"{path}: several {what} topics ({', '.join(cands)}); choose one")
    return None


class _Ambiguous(UserError):
    pass


def _open_reader(path: Path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    if not path.exists():
        raise UserError(f"{path}: no such file or bag directory")
    if path.is_dir() and not (path / "metadata.yaml").exists():
        raise UserError(f"{path}: is a directory without metadata.yaml, not a ROS 2 bag")
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except UserError:
        raise
    except Exception as exc:  # rosbags raises many types for bad bags
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UserError(f"{path}: not a readable ROS bag ({msg})") from None
    return reader


def read_bag(
    path: str | os.PathLike[str],
    *,
    fix_topic: str | None = None,
    heading_topic: str | None = None,
    joint_topic: str | None = None,
    left_joint: str | None = None,
    right_joint: str | None = None,
    heading_tolerance: float = 0.05,
    float_sigma_threshold: float = 0.05,
    heading_offset: float = 0.0,
    gnss: bool = True,
    encoders: bool = True,
) -> BagContents:
    """Read fixes, headings and wheel speeds from a ROS 1 or ROS 2 bag in one pass.

    ``gnss=False`` / ``encoders=False`` leave that part out (its topics are then not
    looked for, so their absence or ambiguity cannot raise).
    """
    path = Path(path)
    reader = _open_reader(path)
    skipped: Counter[str] = Counter()
    enc_skipped: Counter[str] = Counter()
    try:
        topics = {c.topic: c.msgtype for c in reader.connections}
        f_topic = h_topic = j_topic = None
        if gnss:
            f_topic = _pick(topics, fix_topic, (NAVSATFIX,), "NavSatFix", path)
            try:
                h_topic = _pick(topics, heading_topic, HEADING_TYPES, "heading", path)
            except _Ambiguous:
                skipped["heading_topic_ambiguous"] += 1
        if encoders:
            j_topic = _pick(topics, joint_topic, (JOINT_STATE,), "JointState", path)
        ft_topic = f"{f_topic}_type" if f_topic is not None else None
        if topics.get(ft_topic or "") != "std_msgs/msg/UInt8":
            ft_topic = None
        wanted = {t for t in (f_topic, h_topic, j_topic, ft_topic) if t is not None}
        conns = [c for c in reader.connections if c.topic in wanted]
        fix_codes: dict[int, int] = {}
        fix_ns: list[int] = []
        fixes: list[tuple[float, ...]] = []
        heads: list[tuple[float, float]] = []
        joints: list[tuple[float, list[str], list[float]]] = []
        for conn, bag_ns, raw in reader.messages(connections=conns) if conns else ():
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception:  # one broken message is skipped, not fatal
                (enc_skipped if conn.topic == j_topic else skipped)["undecodable"] += 1
                continue
            if conn.topic == ft_topic:
                fix_codes[int(bag_ns)] = int(msg.data)
            elif conn.topic == f_topic:
                fixes.append(_fix_row(msg, bag_ns, float_sigma_threshold))
                st = msg.header.stamp
                ns = int(st.sec) * 10**9 + int(st.nanosec)
                fix_ns.append(ns if ns else int(bag_ns))
            elif conn.topic == h_topic:
                row = _heading_row(msg, bag_ns, conn.msgtype, heading_offset)
                if row is None:
                    skipped["no_orientation"] += 1
                else:
                    heads.append(row)
            elif conn.topic == j_topic:
                names = [str(n) for n in msg.name]
                vel = [float(v) for v in msg.velocity]
                if len(vel) != len(names):
                    enc_skipped["no_velocity"] += 1
                    continue
                joints.append((_stamp(msg, bag_ns), names, vel))
    finally:
        reader.close()

    if fix_codes:  # the exact fix type, where the fix has a position
        fixes = [
            (*r[:4], float(fix_codes.get(ns, r[4])) if r[4] > 0 else r[4], *r[5:])
            for r, ns in zip(fixes, fix_ns, strict=True)
        ]
    log = None
    if f_topic is not None or h_topic is not None:
        log = _merge(fixes, heads, heading_tolerance, skipped, str(path))
    enc = None
    if j_topic is not None:
        enc = _encoders(joints, left_joint, right_joint, enc_skipped, path)
    return BagContents(gnss=log, encoders=enc, topics=topics)


def _fix_row(msg: Any, bag_ns: int, thr: float) -> tuple[float, ...]:
    import numpy as np

    lat, lon, alt = float(msg.latitude), float(msg.longitude), float(msg.altitude)
    cov = [float(v) for v in np.asarray(msg.position_covariance, dtype=float).ravel()]
    cov_type = int(msg.position_covariance_type)
    fix = navsat_fix_type(int(msg.status.status), cov, cov_type, thr)
    if not (math.isfinite(lat) and math.isfinite(lon)):
        fix = FixType.NONE
    h_acc = math.nan
    if cov_type > 0 and len(cov) >= 5 and cov[0] >= 0 and cov[4] >= 0:
        h_acc = math.sqrt(cov[0] + cov[4])
    return (_stamp(msg, bag_ns), lat, lon, alt, float(fix), h_acc)


def _heading_row(msg: Any, bag_ns: int, msgtype: str, offset: float) -> tuple[float, ...] | None:
    from orchardnav.geometry.angles import wrap_angle

    if msgtype == IMU:
        q = msg.orientation
        cov = [float(v) for v in msg.orientation_covariance]
        if cov and cov[0] == -1.0:
            return None
        acc = math.sqrt(cov[8]) if len(cov) >= 9 and cov[8] > 0 else math.nan
    else:
        q = msg.quaternion
        acc = math.nan
    yaw = quaternion_yaw(float(q.x), float(q.y), float(q.z), float(q.w))
    if not math.isfinite(yaw):
        return None
    return (_stamp(msg, bag_ns), float(wrap_angle(yaw + offset)), acc)


def _merge(
    fixes: list[tuple[float, ...]],
    heads: list[tuple[float, ...]],
    tol: float,
    skipped: Counter[str],
    source: str,
) -> GnssLog:
    import numpy as np

    fixes = sorted(fixes)
    n_f = len(fixes)
    ft = np.array([f[0] for f in fixes], dtype=float)
    heading = np.full(n_f, np.nan)
    heading_acc = np.full(n_f, np.nan)
    best_dt = np.full(n_f, np.inf)
    extra: list[tuple[float, float, float]] = []
    for th, yaw, acc in heads:
        k = -1
        if n_f:
            i = int(np.searchsorted(ft, th))
            cands = [c for c in (i - 1, i) if 0 <= c < n_f]
            k = min(cands, key=lambda c: abs(ft[c] - th))
        if k >= 0 and abs(ft[k] - th) <= tol:
            if abs(ft[k] - th) < best_dt[k]:
                if math.isfinite(best_dt[k]):
                    skipped["heading_duplicate"] += 1
                heading[k], heading_acc[k], best_dt[k] = yaw, acc, abs(ft[k] - th)
            else:
                skipped["heading_duplicate"] += 1
        else:
            extra.append((th, yaw, acc))
    cols = {
        "t": list(ft),
        "lat": [f[1] for f in fixes],
        "lon": [f[2] for f in fixes],
        "height": [f[3] for f in fixes],
        "fix": [int(f[4]) for f in fixes],
        "h_acc": [f[5] for f in fixes],
        "heading": list(heading),
        "heading_acc": list(heading_acc),
    }
    for th, yaw, acc in extra:
        for name, v in zip(
            cols, (th, math.nan, math.nan, math.nan, 0, math.nan, yaw, acc), strict=True
        ):
            cols[name].append(v)
    order = np.argsort(np.asarray(cols["t"], dtype=float), kind="stable")
    arrays = {k: np.asarray(v)[order] for k, v in cols.items()}
    t = arrays.pop("t")
    return GnssLog.from_columns(
        t,
        source=source,
        skipped={k: v for k, v in skipped.items() if v},
        time_base="unix",
        **arrays,
    )


def _encoders(
    joints: list[tuple[float, list[str], list[float]]],
    left: str | None,
    right: str | None,
    skipped: Counter[str],
    path: Path,
) -> EncoderLog:
    names = sorted({n for _, ns, _ in joints for n in ns})
    if left is None or right is None:
        auto_l = [n for n in names if "left" in n.lower()]
        auto_r = [n for n in names if "right" in n.lower()]
        if left is None:
            if len(auto_l) != 1:
                raise UserError(
                    f"{path}: cannot tell the left joint among {names or 'no joints'}; "
                    "give its name"
                )
            left = auto_l[0]
        if right is None:
            if len(auto_r) != 1:
                raise UserError(
                    f"{path}: cannot tell the right joint among {names or 'no joints'}; "
                    "give its name"
                )
            right = auto_r[0]
    for j in (left, right):
        if joints and j not in names:
            raise UserError(f"{path}: no joint {j!r} in the JointState messages ({names})")
    t, wl, wr = [], [], []
    for stamp, ns, vel in sorted(joints, key=lambda r: r[0]):
        if left not in ns or right not in ns:
            skipped["missing_joint"] += 1
            continue
        t.append(stamp)
        wl.append(vel[ns.index(left)])
        wr.append(vel[ns.index(right)])
    return EncoderLog(
        t=t,
        omega_left=wl,
        omega_right=wr,
        source=str(path),
        left_joint=left,
        right_joint=right,
        skipped={k: v for k, v in skipped.items() if v},
    )


def read_rosbag(path: str | os.PathLike[str], **options: Any) -> GnssLog:
    """The :class:`GnssLog` of a bag (options as :func:`read_bag`).

    Raises :class:`UserError` when the bag has neither a NavSatFix nor a heading topic.
    """
    contents = read_bag(path, **options, encoders=False)
    if contents.gnss is None:
        avail = ", ".join(f"{k} ({v})" for k, v in sorted(contents.topics.items())) or "none"
        raise UserError(f"{path}: no {NAVSATFIX} topic (topics: {avail})")
    return contents.gnss


def read_rosbag_encoders(path: str | os.PathLike[str], **options: Any) -> EncoderLog:
    """The wheel speeds of a bag (options as :func:`read_bag`).

    Raises :class:`UserError` when the bag has no JointState topic.
    """
    contents = read_bag(path, **options, gnss=False)
    if contents.encoders is None:
        raise UserError(f"{path}: no {JOINT_STATE} topic")
    return contents.encoders


__all__ = [
    "HEADING_TYPES",
    "IMU",
    "JOINT_STATE",
    "NAVSATFIX",
    "QUATERNION_STAMPED",
    "BagContents",
    "navsat_fix_type",
    "quaternion_yaw",
    "read_bag",
    "read_rosbag",
    "read_rosbag_encoders",
]
