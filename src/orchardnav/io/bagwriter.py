"""Write estimates, fixes and the reference as a ROS 2 bag (MCAP storage) with rosbags.

Topics (ROS 2 Humble message definitions, CDR):

==========================  ===============================  =============================
topic                       type                             content
==========================  ===============================  =============================
``/orchardnav/odometry``    ``nav_msgs/msg/Odometry``        fused pose in ``map`` (ENU
                                                             about the datum), 6x6 pose
                                                             covariance
``/orchardnav/fix``         ``sensor_msgs/msg/NavSatFix``    the raw fixes
``/orchardnav/heading``     ``geometry_msgs/msg/             receiver heading (ENU yaw),
                            QuaternionStamped``              only when the log has one
``/orchardnav/reference``   ``nav_msgs/msg/Path``            the reference, once, at the
                                                             first time stamp
``/orchardnav/truth``       ``nav_msgs/msg/Odometry``        true pose (simulated trials)
==========================  ===============================  =============================

Conventions: ``header.frame_id`` ``map`` for poses and the path (REP-105: world-fixed,
ENU-aligned), ``child_frame_id`` ``base_link``, ``gnss`` for fixes. The pose is planar:
the covariance holds x, y, yaw (with their cross terms) and ``UNKNOWN_VARIANCE`` (1e6) on
the z, roll and pitch diagonal; the twist is not estimated (zero, its diagonal
``UNKNOWN_VARIANCE``). Times: ``header.stamp`` and the bag time are the record's ``t``
(seconds, converted to integer nanoseconds; they must be >= 0).

NavSatFix: FixType -> ``status.status`` NONE -1 (NO_FIX), SINGLE 0 (FIX), DGPS 1
(SBAS_FIX), RTK float and fixed 2 (GBAS_FIX); service GPS. A known per-axis sigma gives
``position_covariance = diag(s^2, s^2, (2 s)^2)`` with type APPROXIMATED (the vertical is a
guess), so :func:`orchardnav.io.read_log` reads ``h_acc = s * sqrt(2)`` (radial) back and,
through its 0.05 m threshold, tells RTK float from fixed; unknown sigma: type UNKNOWN.

Output: a path ending in ``.mcap`` becomes one MCAP file (what Foxglove opens and
``rosbags`` / ``orchardnav inspect`` read; ``ros2 bag`` opens it with ``-s mcap``); any
other path becomes a ROS 2 bag directory (``metadata.yaml`` plus ``<name>.mcap``).
Messages are written in time order.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from pathlib import Path as FsPath
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from orchardnav.errors import UserError
from orchardnav.sensors.fix import FixType

TOPIC_ODOMETRY = "/orchardnav/odometry"
TOPIC_FIX = "/orchardnav/fix"
TOPIC_HEADING = "/orchardnav/heading"
TOPIC_REFERENCE = "/orchardnav/reference"
TOPIC_TRUTH = "/orchardnav/truth"
ODOMETRY = "nav_msgs/msg/Odometry"
NAVSATFIX = "sensor_msgs/msg/NavSatFix"
QUATERNION_STAMPED = "geometry_msgs/msg/QuaternionStamped"
PATH = "nav_msgs/msg/Path"
UNKNOWN_VARIANCE = 1e6
FIX_TO_STATUS = {
    FixType.NONE: -1,
    FixType.SINGLE: 0,
    FixType.DGPS: 1,
    FixType.RTK_FLOAT: 2,
    FixType.RTK_FIXED: 2,
}


def _ns(t: float) -> int:
    if not math.isfinite(t) or t < 0.0:
        raise UserError(f"bag time stamps must be finite and >= 0 s, got {t!r}")
    return round(t * 1e9)


class BagWriter:
    """Collects messages, then writes them in time order on :meth:`close` (context manager).

    ``path``: ``*.mcap`` -> one MCAP file, otherwise a ROS 2 bag directory. An existing
    target is a :class:`UserError` unless ``overwrite``.
    """

    def __init__(self, path: str | os.PathLike[str], overwrite: bool = False) -> None:
        from rosbags.typesys import Stores, get_typestore

        self.path = FsPath(path)
        if self.path.exists() and not overwrite:
            raise UserError(f"{self.path}: exists already (not overwriting)")
        if not self.path.parent.is_dir():
            raise UserError(f"{self.path.parent}: no such directory")
        self.overwrite = overwrite
        self.ts = get_typestore(Stores.ROS2_HUMBLE)
        self.T = self.ts.types
        self._msgs: list[tuple[int, int, str, bytes]] = []  # (ns, seq, topic, raw)
        self._types: dict[str, str] = {}

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        if exc_type is None:
            self.close()

    # --- message builders -------------------------------------------------------------
    def _header(self, t: float, frame: str) -> Any:
        ns = _ns(t)
        stamp = self.T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        return self.T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def _quat(self, yaw: float) -> Any:
        return self.T["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0)
        )

    def _pose(self, x: float, y: float, yaw: float) -> Any:
        T = self.T
        return T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
            orientation=self._quat(float(yaw)),
        )

    def _add(self, topic: str, msgtype: str, t: float, msg: Any) -> None:
        known = self._types.setdefault(topic, msgtype)
        if known != msgtype:
            raise ValueError(f"topic {topic} already has type {known}")
        raw = bytes(self.ts.serialize_cdr(msg, msgtype))
        self._msgs.append((_ns(t), len(self._msgs), topic, raw))

    def odometry(
        self,
        t: float,
        x: float,
        y: float,
        yaw: float,
        cov: ArrayLike | None = None,
        topic: str = TOPIC_ODOMETRY,
        frame: str = "map",
        child: str = "base_link",
    ) -> None:
        """A planar pose [m, m, rad] with its 3x3 covariance (x, y, yaw) or None (unknown)."""
        T = self.T
        c6 = np.zeros((6, 6))
        c6[2, 2] = c6[3, 3] = c6[4, 4] = UNKNOWN_VARIANCE
        if cov is None:
            c6[0, 0] = c6[1, 1] = c6[5, 5] = UNKNOWN_VARIANCE
        else:
            c3 = np.asarray(cov, dtype=float).reshape(3, 3)
            ix = [0, 1, 5]
            c6[np.ix_(ix, ix)] = 0.5 * (c3 + c3.T)
        twist_cov = np.diag(np.full(6, UNKNOWN_VARIANCE))
        v3 = T["geometry_msgs/msg/Vector3"]
        msg = T[ODOMETRY](
            header=self._header(t, frame),
            child_frame_id=child,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=self._pose(x, y, yaw), covariance=c6.ravel()
            ),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](
                    linear=v3(x=0.0, y=0.0, z=0.0), angular=v3(x=0.0, y=0.0, z=0.0)
                ),
                covariance=twist_cov.ravel(),
            ),
        )
        self._add(topic, ODOMETRY, t, msg)

    def navsatfix(
        self,
        t: float,
        lat: float,
        lon: float,
        altitude: float,
        fix: int,
        sigma: float = math.nan,
        topic: str = TOPIC_FIX,
        frame: str = "gnss",
    ) -> None:
        """A fix: lat/lon [deg], altitude [m] (NaN if unknown), FixType, per-axis sigma [m]."""
        T = self.T
        S = T["sensor_msgs/msg/NavSatStatus"]
        cov = np.zeros(9)
        ctype = int(T[NAVSATFIX].COVARIANCE_TYPE_UNKNOWN)
        if math.isfinite(sigma) and sigma > 0.0:
            cov[[0, 4, 8]] = [sigma**2, sigma**2, (2.0 * sigma) ** 2]
            ctype = int(T[NAVSATFIX].COVARIANCE_TYPE_APPROXIMATED)
        ft = FixType(int(fix)) if FixType.NONE <= int(fix) <= FixType.RTK_FIXED else FixType.NONE
        msg = T[NAVSATFIX](
            header=self._header(t, frame),
            status=S(status=FIX_TO_STATUS[ft], service=int(S.SERVICE_GPS)),
            latitude=float(lat),
            longitude=float(lon),
            altitude=float(altitude),
            position_covariance=cov,
            position_covariance_type=ctype,
        )
        self._add(topic, NAVSATFIX, t, msg)

    def heading(
        self, t: float, yaw: float, topic: str = TOPIC_HEADING, frame: str = "gnss"
    ) -> None:
        """A receiver heading as an ENU yaw [rad] (QuaternionStamped, REP-103)."""
        msg = self.T[QUATERNION_STAMPED](header=self._header(t, frame), quaternion=self._quat(yaw))
        self._add(topic, QUATERNION_STAMPED, t, msg)

    def reference(self, t: float, path: Any, topic: str = TOPIC_REFERENCE) -> None:
        """The reference :class:`~orchardnav.paths.Path` as nav_msgs/Path (every sample)."""
        T = self.T
        hdr = self._header(t, "map")
        poses = [
            T["geometry_msgs/msg/PoseStamped"](header=hdr, pose=self._pose(x, y, h))
            for x, y, h in zip(path.x, path.y, path.heading, strict=True)
        ]
        self._add(topic, PATH, t, T[PATH](header=hdr, poses=poses))

    # --- output -----------------------------------------------------------------------
    def close(self) -> FsPath:
        """Write the collected messages (time order) to :attr:`path`; returns it."""
        from rosbags.rosbag2 import StoragePlugin, Writer

        target = self.path
        tmp = FsPath(tempfile.mkdtemp(prefix=".orchardnav-bag-", dir=target.parent))
        try:
            bag = tmp / (target.stem if target.suffix == ".mcap" else target.name)
            writer = Writer(bag, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP)
            writer.open()
            try:
                conns = {
                    topic: writer.add_connection(topic, typ, typestore=self.ts)
                    for topic, typ in self._types.items()
                }
                for ns, _, topic, raw in sorted(self._msgs, key=lambda m: (m[0], m[1])):
                    writer.write(conns[topic], ns, raw)
            finally:
                writer.close()
            if target.exists() and self.overwrite:
                if target.is_dir():
                    shutil.rmtree(target)
                else:
                    target.unlink()
            if target.suffix == ".mcap":
                (bag / f"{bag.name}.mcap").replace(target)
            else:
                bag.replace(target)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        return target


def _fix_sigma_nominal(params: Any = None) -> dict[int, float]:
    """Per-axis sigma [m] per fix type of the simulator's GNSS model (its nominal accuracy)."""
    from orchardnav.sensors.gnss import GnssParams

    p = params or GnssParams()
    return {
        int(FixType.RTK_FIXED): p.sigma_fixed,
        int(FixType.RTK_FLOAT): math.hypot(p.sigma_float, p.float_bias_sigma),
        int(FixType.DGPS): math.hypot(p.sigma_dgps, p.dgps_bias_sigma),
        int(FixType.SINGLE): math.hypot(p.sigma_dgps, p.dgps_bias_sigma),
    }


def write_replay_bag(
    result: Any,
    path: str | os.PathLike[str],
    reference: Any = None,
    overwrite: bool = False,
) -> FsPath:
    """Bag of a :class:`~orchardnav.evaluation.replay.ReplayResult`: odometry at every
    estimate, the log's fixes (and headings) as recorded, the reference once if given."""
    log = result.log
    with BagWriter(path, overwrite=overwrite) as bw:
        for k in range(len(result)):
            x, y, th = result.pose[k]
            bw.odometry(float(result.t[k]), x, y, th, result.cov[k])
        sig = np.asarray(log.h_acc, dtype=float) / math.sqrt(2.0)
        geo = np.isfinite(log.lat) & np.isfinite(log.lon)
        for i in range(len(log)):
            t = float(log.t[i])
            if geo[i] or log.fix[i] != FixType.NONE:
                bw.navsatfix(t, log.lat[i], log.lon[i], log.height[i], int(log.fix[i]), sig[i])
            if math.isfinite(log.heading[i]):
                bw.heading(t, float(log.heading[i]))
        if reference is not None:
            starts = [float(np.nanmin(log.t))] if len(log) else []
            if len(result):
                starts.append(float(result.t[0]))
            bw.reference(min(starts) if starts else 0.0, reference)
    return FsPath(path)


def write_trial_bag(
    series: Any,
    path: str | os.PathLike[str],
    *,
    datum: tuple[float, float, float] | None = None,
    reference: Any = None,
    gnss_params: Any = None,
    overwrite: bool = False,
    truth: bool = True,
) -> FsPath:
    """Bag of a simulated trial (:class:`orchardnav.sim.loop.TrialSeries`), same topics.

    ``series.data`` needs ``t, x_est, y_est, theta_est`` (odometry at every control step),
    ``fix, z_x, z_y, z_theta`` (a fix where ``fix >= 0``, i.e. a GNSS epoch arrived; a
    heading where ``z_theta`` is finite) and, with ``truth``, ``x, y, theta``
    (``/orchardnav/truth``). The simulated ENU positions become lat/lon about ``datum``
    (default :data:`SIM_DATUM`, a placeholder: pass the site's datum). The per-axis sigma
    written with each fix is the GNSS model's nominal one for its fix type
    (``gnss_params``, default ``GnssParams()``). The odometry covariance is the recorded
    x/y block and yaw variance (``cov_xx, cov_xy, cov_yy, cov_thth``; x-yaw cross terms are
    not recorded and written as 0), else ``sigma_lat^2`` on x and y, else unknown.
    ``reference``: the trial's path, written once.
    """
    from orchardnav.io.route_io import to_geodetic

    d = series.data
    for key in ("t", "x_est", "y_est", "theta_est", "fix", "z_x", "z_y"):
        if key not in d:
            raise UserError(f"trial series has no channel {key!r}")
    datum = SIM_DATUM if datum is None else datum
    t = np.asarray(d["t"], dtype=float)
    fix = np.asarray(d["fix"], dtype=float)
    zx, zy = np.asarray(d["z_x"], dtype=float), np.asarray(d["z_y"], dtype=float)
    zth = np.asarray(d.get("z_theta", np.full(t.size, np.nan)), dtype=float)
    sig_lat = d.get("sigma_lat")
    lat, lon = to_geodetic(np.nan_to_num(zx), np.nan_to_num(zy), datum)
    nominal = _fix_sigma_nominal(gnss_params)
    with BagWriter(path, overwrite=overwrite) as bw:
        for k in range(t.size):
            cov = None
            if "cov_xx" in d and math.isfinite(float(d["cov_xx"][k])):
                cxy = float(d["cov_xy"][k])
                cov = np.array(
                    [
                        [float(d["cov_xx"][k]), cxy, 0.0],
                        [cxy, float(d["cov_yy"][k]), 0.0],
                        [0.0, 0.0, float(d["cov_thth"][k])],
                    ]
                )
            elif sig_lat is not None and math.isfinite(float(sig_lat[k])):
                v = float(sig_lat[k]) ** 2
                cov = np.diag([v, v, UNKNOWN_VARIANCE])
            bw.odometry(t[k], d["x_est"][k], d["y_est"][k], d["theta_est"][k], cov)
            if truth and "x" in d:
                bw.odometry(
                    t[k], d["x"][k], d["y"][k], d["theta"][k], np.zeros((3, 3)), topic=TOPIC_TRUTH
                )
            if fix[k] >= 0:
                f = int(fix[k])
                pos = f > FixType.NONE and math.isfinite(zx[k]) and math.isfinite(zy[k])
                bw.navsatfix(
                    t[k],
                    lat[k] if pos else math.nan,
                    lon[k] if pos else math.nan,
                    datum[2],
                    f,
                    nominal.get(f, math.nan) if pos else math.nan,
                )
                if math.isfinite(zth[k]):
                    bw.heading(t[k], float(zth[k]))
        if reference is not None and t.size:
            bw.reference(float(t[0]), reference)
    return FsPath(path)


#: Placeholder datum (lat, lon, h) for simulated trials written without a site datum.
SIM_DATUM: tuple[float, float, float] = (46.0, 11.0, 200.0)


def bag_topics(path: str | os.PathLike[str]) -> dict[str, tuple[str, int]]:
    """{topic: (message type, count)} of a bag (any format rosbags' AnyReader opens)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([FsPath(path)], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
        return {c.topic: (c.msgtype, c.msgcount) for c in r.connections}


__all__ = [
    "FIX_TO_STATUS",
    "SIM_DATUM",
    "TOPIC_FIX",
    "TOPIC_HEADING",
    "TOPIC_ODOMETRY",
    "TOPIC_REFERENCE",
    "TOPIC_TRUTH",
    "UNKNOWN_VARIANCE",
    "BagWriter",
    "bag_topics",
    "write_replay_bag",
    "write_trial_bag",
]
