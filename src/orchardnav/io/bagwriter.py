"""Write what a navigator received and sent as a ROS 2 bag (MCAP storage) with rosbags.

Topics are those of the vehicle (specification §11), one naming for ``run --bag``, ``replay``
and the node:

===============================  =================================  ==========================
topic                            type                               content
===============================  =================================  ==========================
``/gnss/fix``                    ``sensor_msgs/msg/NavSatFix``      each GNSS epoch (NO_FIX
                                                                    and NaN lat/lon without a
                                                                    position), the receiver's
                                                                    per-axis sigma as
                                                                    ``position_covariance``
``/gnss/fix_type``               ``std_msgs/msg/UInt8``             the FixType code of each
                                                                    epoch (NavSatFix cannot
                                                                    tell RTK fixed from float)
``/gnss/heading``                ``sensor_msgs/msg/Imu``            receiver heading: ENU yaw
                                                                    as orientation, its
                                                                    variance in
                                                                    ``orientation_covariance
                                                                    [8]`` (0: unknown)
``/joint_states``                ``sensor_msgs/msg/JointState``     sprocket speeds [rad/s] of
                                                                    ``left_sprocket_joint``,
                                                                    ``right_sprocket_joint``
``/odometry/filtered``           ``nav_msgs/msg/Odometry``          fused pose in ``map``, 6x6
                                                                    pose covariance
``/track_controller/commands``   ``std_msgs/msg/Float64MultiArray`` ``[left, right]`` [rad/s]
``/diagnostics``                 ``diagnostic_msgs/msg/             fix type and age, mode
                                 DiagnosticArray``                  probabilities, e_y,
                                                                    integrity status (1 Hz)
``/orchardnav/path``             ``nav_msgs/msg/Path``              the reference, once
``/orchardnav/truth``            ``nav_msgs/msg/Odometry``          true pose (simulated)
``/orchardnav/meta``             ``std_msgs/msg/String``            JSON, once: datum, method,
                                                                    vehicle and pipeline
                                                                    parameters, route, seed
===============================  =================================  ==========================

Bags of earlier versions used ``/orchardnav/odometry``, ``/orchardnav/fix``,
``/orchardnav/heading`` and ``/orchardnav/reference``; the readers take both
(:data:`LEGACY_TOPICS`).

Conventions: ``header.frame_id`` ``map`` for poses and the path (REP-105: world-fixed,
ENU-aligned), ``child_frame_id`` ``base_link``, ``gnss`` for fixes and headings. The pose
is planar: the covariance holds x, y, yaw (with their cross terms) and
``UNKNOWN_VARIANCE`` (1e6) on the z, roll and pitch diagonal; the twist is not estimated
(zero, its diagonal ``UNKNOWN_VARIANCE``). Times: ``header.stamp`` and the bag time are the
record's ``t`` (seconds, converted to integer nanoseconds; they must be >= 0).

NavSatFix: FixType -> ``status.status`` NONE -1 (NO_FIX), SINGLE 0 (FIX), DGPS 1
(SBAS_FIX), RTK float and fixed 2 (GBAS_FIX); service GPS. A known per-axis sigma s gives
``position_covariance = diag(s^2, s^2, (2 s)^2)``: type DIAGONAL_KNOWN when the receiver
reported it, APPROXIMATED when it is a nominal figure; :func:`orchardnav.io.read_log`
reads ``h_acc = s * sqrt(2)`` (radial) back; unknown sigma: type UNKNOWN.

Output: a path ending in ``.mcap`` becomes one MCAP file (what Foxglove opens and
``rosbags`` / ``orchardnav inspect`` read; ``ros2 bag`` opens it with ``-s mcap``); any
other path becomes a ROS 2 bag directory (``metadata.yaml`` plus ``<name>.mcap``).
Messages are written in time order (ties in the order written).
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

TOPIC_ODOMETRY = "/odometry/filtered"
TOPIC_FIX = "/gnss/fix"
TOPIC_FIX_TYPE = "/gnss/fix_type"
TOPIC_HEADING = "/gnss/heading"
TOPIC_JOINTS = "/joint_states"
TOPIC_COMMANDS = "/track_controller/commands"
TOPIC_DIAGNOSTICS = "/diagnostics"
TOPIC_REFERENCE = "/orchardnav/path"
TOPIC_TRUTH = "/orchardnav/truth"
TOPIC_META = "/orchardnav/meta"
#: topic names of bags written by earlier versions -> today's
LEGACY_TOPICS = {
    "/orchardnav/odometry": TOPIC_ODOMETRY,
    "/orchardnav/fix": TOPIC_FIX,
    "/orchardnav/heading": TOPIC_HEADING,
    "/orchardnav/reference": TOPIC_REFERENCE,
}
JOINT_NAMES = ("left_sprocket_joint", "right_sprocket_joint")
ODOMETRY = "nav_msgs/msg/Odometry"
NAVSATFIX = "sensor_msgs/msg/NavSatFix"
QUATERNION_STAMPED = "geometry_msgs/msg/QuaternionStamped"
IMU = "sensor_msgs/msg/Imu"
JOINT_STATE = "sensor_msgs/msg/JointState"
FLOAT64_ARRAY = "std_msgs/msg/Float64MultiArray"
UINT8 = "std_msgs/msg/UInt8"
STRING = "std_msgs/msg/String"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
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
        reported: bool = False,
    ) -> None:
        """A fix: lat/lon [deg], altitude [m] (NaN if unknown), FixType, per-axis sigma [m]
        (``reported``: the receiver's own figure, else a nominal one)."""
        T = self.T
        S = T["sensor_msgs/msg/NavSatStatus"]
        cov = np.zeros(9)
        ctype = int(T[NAVSATFIX].COVARIANCE_TYPE_UNKNOWN)
        if math.isfinite(sigma) and sigma > 0.0:
            cov[[0, 4, 8]] = [sigma**2, sigma**2, (2.0 * sigma) ** 2]
            kind = "DIAGONAL_KNOWN" if reported else "APPROXIMATED"
            ctype = int(getattr(T[NAVSATFIX], f"COVARIANCE_TYPE_{kind}"))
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

    def heading_imu(
        self,
        t: float,
        yaw: float,
        acc: float = math.nan,
        topic: str = TOPIC_HEADING,
        frame: str = "gnss",
    ) -> None:
        """A receiver heading as sensor_msgs/Imu orientation (ENU yaw [rad]) with its
        variance (``acc`` [rad] 1-sigma; NaN: unknown, written as 0); no rates."""
        T = self.T
        oc = np.zeros(9)
        oc[8] = acc * acc if math.isfinite(acc) else 0.0
        no = np.zeros(9)
        no[0] = -1.0
        v3 = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        msg = T[IMU](
            header=self._header(t, frame),
            orientation=self._quat(yaw),
            orientation_covariance=oc,
            angular_velocity=v3,
            angular_velocity_covariance=no,
            linear_acceleration=v3,
            linear_acceleration_covariance=no.copy(),
        )
        self._add(topic, IMU, t, msg)

    def yaw_rate_imu(
        self, t: float, rate: float, topic: str = "/imu/data", frame: str = "imu_link"
    ) -> None:
        """A z-axis gyro reading [rad/s] as sensor_msgs/Imu angular_velocity.z (no
        orientation, no acceleration: their covariances' first element -1, REP 145)."""
        T = self.T
        no = np.zeros(9)
        no[0] = -1.0
        v3 = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        msg = T[IMU](
            header=self._header(t, frame),
            orientation=self._quat(0.0),
            orientation_covariance=no,
            angular_velocity=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=float(rate)),
            angular_velocity_covariance=np.zeros(9),
            linear_acceleration=v3,
            linear_acceleration_covariance=no.copy(),
        )
        self._add(topic, IMU, t, msg)

    def joint_states(
        self,
        t: float,
        left: float,
        right: float,
        names: tuple[str, str] = JOINT_NAMES,
        topic: str = TOPIC_JOINTS,
    ) -> None:
        """Sprocket speeds [rad/s] as sensor_msgs/JointState velocities."""
        msg = self.T[JOINT_STATE](
            header=self._header(t, "base_link"),
            name=list(names),
            position=np.zeros(0),
            velocity=np.array([left, right], dtype=float),
            effort=np.zeros(0),
        )
        self._add(topic, JOINT_STATE, t, msg)

    def commands(self, t: float, left: float, right: float, topic: str = TOPIC_COMMANDS) -> None:
        """Sprocket commands [rad/s] as std_msgs/Float64MultiArray ``[left, right]``
        (ros2_control's JointGroupVelocityController)."""
        T = self.T
        layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
        msg = T[FLOAT64_ARRAY](layout=layout, data=np.array([left, right], dtype=float))
        self._add(topic, FLOAT64_ARRAY, t, msg)

    def uint8(self, t: float, value: int, topic: str = TOPIC_FIX_TYPE) -> None:
        self._add(topic, UINT8, t, self.T[UINT8](data=int(value)))

    def string(self, t: float, text: str, topic: str = TOPIC_META) -> None:
        self._add(topic, STRING, t, self.T[STRING](data=str(text)))

    def diagnostics(
        self,
        t: float,
        level: int,
        message: str,
        values: dict[str, str],
        name: str = "orchardnav: navigation",
        topic: str = TOPIC_DIAGNOSTICS,
    ) -> None:
        """One DiagnosticStatus (level 0 OK, 1 WARN, 2 ERROR) with key/value pairs."""
        T = self.T
        kv = [T["diagnostic_msgs/msg/KeyValue"](key=k, value=str(v)) for k, v in values.items()]
        st = T["diagnostic_msgs/msg/DiagnosticStatus"](
            level=int(level), name=name, message=message, hardware_id="orchardnav", values=kv
        )
        msg = T[DIAGNOSTIC_ARRAY](header=self._header(t, ""), status=[st])
        self._add(topic, DIAGNOSTIC_ARRAY, t, msg)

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


def write_replay_bag(
    result: Any,
    path: str | os.PathLike[str],
    reference: Any = None,
    overwrite: bool = False,
) -> FsPath:
    """Bag of a :class:`~orchardnav.evaluation.replay.ReplayResult`: odometry at every
    estimate, the commands when the replay issued them, the log's fixes (and headings) as
    recorded, the reference once if given (topics of the module docstring)."""
    log = result.log
    with BagWriter(path, overwrite=overwrite) as bw:
        for k in range(len(result)):
            x, y, th = result.pose[k]
            bw.odometry(float(result.t[k]), x, y, th, result.cov[k])
        cmds = getattr(result, "commands", None)
        if cmds is not None:
            for t, left, right in cmds:
                bw.commands(float(t), float(left), float(right))
        sig = np.asarray(log.h_acc, dtype=float) / math.sqrt(2.0)
        geo = np.isfinite(log.lat) & np.isfinite(log.lon)
        for i in range(len(log)):
            t = float(log.t[i])
            if geo[i] or log.fix[i] != FixType.NONE:
                bw.navsatfix(
                    t,
                    log.lat[i],
                    log.lon[i],
                    log.height[i],
                    int(log.fix[i]),
                    sig[i],
                    reported=True,
                )
                bw.uint8(t, int(log.fix[i]))
            if math.isfinite(log.heading[i]):
                bw.heading_imu(t, float(log.heading[i]), float(log.heading_acc[i]))
        if reference is not None:
            starts = [float(np.nanmin(log.t))] if len(log) else []
            if len(result):
                starts.append(float(result.t[0]))
            bw.reference(min(starts) if starts else 0.0, reference)
    return FsPath(path)


#: series channels a trial bag needs
TRIAL_CHANNELS = (
    "t", "enc_left", "enc_right", "fix", "z_x", "z_y", "z_theta", "h_acc", "heading_acc",
    "x_est", "y_est", "theta_est", "cov_xx", "cov_xy", "cov_yy", "cov_xth", "cov_yth",
    "cov_thth", "u_left", "u_right", "status", "reason", "e_y_est",
)  # fmt: skip


def write_trial_bag(
    series: Any,
    path: str | os.PathLike[str],
    *,
    datum: tuple[float, float, float] | None = None,
    reference: Any = None,
    meta: dict[str, Any] | None = None,
    overwrite: bool = False,
    truth: bool = True,
    diagnostics_hz: float = 1.0,
) -> FsPath:
    """Bag of a simulated trial (:class:`orchardnav.sim.loop.TrialSeries`): everything its
    navigator received (``/joint_states``, ``/gnss/fix``, ``/gnss/fix_type``,
    ``/gnss/heading``) and sent (``/odometry/filtered``, ``/track_controller/commands``,
    ``/diagnostics``), the truth, the path and ``meta`` (JSON: what a replay needs).

    Full precision: the receiver's reported sigmas, the fix type code, the full 3x3 pose
    covariance; positions become lat/lon about ``datum`` (default :data:`SIM_DATUM`) with
    the exact ellipsoidal height of the ENU point in ``altitude``, so that converting back
    gives the ENU position to ~1e-9 m.
    """
    import json

    from orchardnav.geometry.frames import enu_to_geodetic

    d = series.data
    for key in TRIAL_CHANNELS:
        if key not in d:
            raise UserError(f"trial series has no channel {key!r}")
    datum = SIM_DATUM if datum is None else datum
    t = np.asarray(d["t"], dtype=float)
    fix = np.asarray(d["fix"], dtype=float)
    zx, zy = np.asarray(d["z_x"], dtype=float), np.asarray(d["z_y"], dtype=float)
    zth = np.asarray(d["z_theta"], dtype=float)
    lat, lon, alt = enu_to_geodetic(np.nan_to_num(zx), np.nan_to_num(zy), np.zeros(t.size), *datum)
    lat, lon, alt = (np.asarray(a, dtype=float) for a in (lat, lon, alt))
    every = max(
        1, round(1.0 / (diagnostics_hz * float(np.median(np.diff(t))))) if t.size > 1 else 1
    )
    names = list(getattr(series, "mode_names", []))
    mu = getattr(series, "mode_probs", None)
    with BagWriter(path, overwrite=overwrite) as bw:
        if t.size:
            info = dict(meta or {})
            info.setdefault("datum", list(datum))
            bw.string(float(t[0]), json.dumps(info, sort_keys=True))
            if reference is not None:
                bw.reference(float(t[0]), reference)
        last_fix, t_fix = -1, math.nan
        for k in range(t.size):
            tk = float(t[k])
            bw.joint_states(tk, float(d["enc_left"][k]), float(d["enc_right"][k]))
            if fix[k] >= 0:
                f = int(fix[k])
                pos = f > FixType.NONE and math.isfinite(zx[k]) and math.isfinite(zy[k])
                bw.navsatfix(
                    tk,
                    lat[k] if pos else math.nan,
                    lon[k] if pos else math.nan,
                    alt[k] if pos else math.nan,
                    f,
                    float(d["h_acc"][k]) if pos else math.nan,
                    reported=True,
                )
                bw.uint8(tk, f)
                if math.isfinite(zth[k]):
                    bw.heading_imu(tk, float(zth[k]), float(d["heading_acc"][k]))
                if pos:
                    last_fix, t_fix = f, tk
            bw.commands(tk, float(d["u_left"][k]), float(d["u_right"][k]))
            if math.isfinite(float(d["x_est"][k])):
                cov = np.array(
                    [
                        [d["cov_xx"][k], d["cov_xy"][k], d["cov_xth"][k]],
                        [d["cov_xy"][k], d["cov_yy"][k], d["cov_yth"][k]],
                        [d["cov_xth"][k], d["cov_yth"][k], d["cov_thth"][k]],
                    ],
                    dtype=float,
                )
                bw.odometry(tk, d["x_est"][k], d["y_est"][k], d["theta_est"][k], cov)
            if truth and "x" in d:
                bw.odometry(
                    tk, d["x"][k], d["y"][k], d["theta"][k], np.zeros((3, 3)), topic=TOPIC_TRUTH
                )
            if k % every == 0:
                st = int(d["status"][k])
                vals = {
                    "fix_type": FixType(last_fix).key if last_fix >= 0 else "none",
                    "fix_age_s": f"{tk - t_fix:.3f}" if math.isfinite(t_fix) else "inf",
                    "e_y_m": f"{float(d['e_y_est'][k]):.4f}",
                    "integrity": ("go", "slow", "stop")[min(max(st, 0), 2)],
                    "reason_bits": str(int(d["reason"][k])),
                }
                if mu is not None and len(names):
                    vals.update({f"mu_{n}": f"{float(mu[k, j]):.4f}" for j, n in enumerate(names)})
                bw.diagnostics(tk, min(max(st, 0), 2), vals["integrity"], vals)
    return FsPath(path)


def write_record_bag(
    path: str | os.PathLike[str],
    *,
    gnss: Any,
    encoders: Any,
    t: Any,
    commands: Any,
    pose: Any,
    cov: Any,
    datum: tuple[float, float, float] | None,
    reference: Any = None,
    meta: dict[str, Any] | None = None,
    overwrite: bool = False,
) -> FsPath:
    """A navigation record from arrays (the layout of :func:`write_trial_bag`): ``gnss``
    rows (t, x, y, heading, fix, h_acc, heading_acc) in ENU about ``datum``, ``encoders``
    rows (t, left, right), and at the stamps ``t`` the ``commands`` (K, 2) and the
    estimates ``pose`` (K, 3) / ``cov`` (K, 3, 3) (NaN rows: no estimate yet)."""
    import json

    from orchardnav.geometry.frames import enu_to_geodetic

    datum = SIM_DATUM if datum is None else datum
    g = np.asarray(gnss, dtype=float).reshape(-1, 7)
    e = np.asarray(encoders, dtype=float).reshape(-1, 3)
    t = np.asarray(t, dtype=float)
    lat, lon, alt = (
        np.asarray(a, dtype=float)
        for a in enu_to_geodetic(
            np.nan_to_num(g[:, 1]), np.nan_to_num(g[:, 2]), np.zeros(g.shape[0]), *datum
        )
    )
    with BagWriter(path, overwrite=overwrite) as w:
        starts = [a[0, 0] for a in (g, e) if a.shape[0]] + ([t[0]] if t.size else [])
        t0 = float(min(starts)) if starts else 0.0
        info = dict(meta or {})
        info["datum"] = list(datum)
        w.string(t0, json.dumps(info, sort_keys=True))
        if reference is not None:
            w.reference(t0, reference)
        for k in range(e.shape[0]):
            w.joint_states(float(e[k, 0]), float(e[k, 1]), float(e[k, 2]))
        for k in range(g.shape[0]):
            tk, x, y, hd, fx, hacc, hdacc = (float(v) for v in g[k])
            pos = math.isfinite(x) and math.isfinite(y)
            w.navsatfix(
                tk,
                lat[k] if pos else math.nan,
                lon[k] if pos else math.nan,
                alt[k] if pos else math.nan,
                int(fx),
                hacc if pos else math.nan,
                reported=True,
            )
            w.uint8(tk, int(fx))
            if math.isfinite(hd):
                w.heading_imu(tk, hd, hdacc)
        for k in range(t.size):
            w.commands(float(t[k]), float(commands[k][0]), float(commands[k][1]))
            if np.all(np.isfinite(pose[k])):
                w.odometry(float(t[k]), *(float(v) for v in pose[k]), cov[k])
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
    "JOINT_NAMES",
    "LEGACY_TOPICS",
    "SIM_DATUM",
    "TOPIC_COMMANDS",
    "TOPIC_DIAGNOSTICS",
    "TOPIC_FIX",
    "TOPIC_FIX_TYPE",
    "TOPIC_HEADING",
    "TOPIC_JOINTS",
    "TOPIC_META",
    "TOPIC_ODOMETRY",
    "TOPIC_REFERENCE",
    "TOPIC_TRUTH",
    "UNKNOWN_VARIANCE",
    "BagWriter",
    "bag_topics",
    "write_record_bag",
    "write_replay_bag",
    "write_trial_bag",
]
