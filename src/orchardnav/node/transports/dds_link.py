"""The DDS vehicle link: ROS 2 topics in (decoded into node events), the node's outputs out.

Inputs ([dds] section, :data:`orchardnav.node.messages.INPUTS`): ``gnss/fix`` (NavSatFix
-> :class:`GnssEpoch`, radial 1-sigma ``sqrt(2) * sqrt(max(var_e, var_n))``),
``gnss/fix_type``, ``gnss/heading`` (Imu or QuaternionStamped -> ENU yaw; an Imu with
``orientation_covariance[0] = -1`` drops the held heading), ``joint_states`` (the sprocket
joints' velocities), ``imu/data`` (yaw rate), ``plan``, ``clock`` and the enable topic.
With ``stamps = "header"`` an input's time is its header stamp (``tick_on_clock``: in
whole control periods, a stamp of 0 included). Outputs: ``odometry/filtered``,
``track_controller/commands``, ``orchardnav/path`` (latched), ``diagnostics``, optional
``cmd_vel`` and ``tf``.
"""

from __future__ import annotations

import math
from typing import Any

from orchardnav.errors import UserError
from orchardnav.node import events as E
from orchardnav.node.links import LinkContext
from orchardnav.node.messages import HEADING_TYPES, INPUTS, MessageBuilder

SQRT2 = math.sqrt(2.0)


def _open_bus(cfg: Any) -> Any:
    """The participant of the ``[dds]`` section (UserError without cyclonedds or on a bad
    interface/config)."""
    try:
        import cyclonedds  # noqa: F401
    except ImportError:
        raise UserError(
            "--transport dds needs the cyclonedds wheel (pip install 'orchardnav[ros2]')"
        ) from None
    from orchardnav.node.transports.dds import DdsBus, cyclone_xml

    xml = (
        None
        if cfg.use_env_uri
        else cyclone_xml(cfg.interfaces, cfg.multicast, cfg.peers, cfg.max_participants)
    )
    try:
        return DdsBus(cfg.ros_distro, cfg.domain_id, cfg.namespace, xml)
    except Exception as exc:  # cyclonedds.core.DDSException: bad interface, config
        raise UserError(f"[dds]: cannot create the DDS participant: {exc}") from None


class DdsLink:
    """The node's DDS participant as a :class:`~orchardnav.node.links.VehicleLink`."""

    name = "dds"

    def __init__(self, ctx: LinkContext) -> None:
        from orchardnav.io import bagwriter as B

        self.ctx = ctx
        cfg = ctx.cfg
        self.bus = bus = _open_bus(cfg.dds)
        for name, (typ, qos) in INPUTS.items():
            bus.add_reader(name, typ, qos)
        bus.add_reader("gnss/heading", HEADING_TYPES[cfg.dds.heading_type], "best_effort")
        bus.add_reader(cfg.enable.topic, "std_msgs/msg/Bool", "reliable")
        bus.add_writer("odometry/filtered", B.ODOMETRY)
        self.commands = not cfg.node.estimate_only
        if self.commands:
            bus.add_writer("track_controller/commands", B.FLOAT64_ARRAY)
        bus.add_writer("orchardnav/path", B.PATH, "latched")
        bus.add_writer("diagnostics", B.DIAGNOSTIC_ARRAY)
        self.cmd_vel = cfg.dds.cmd_vel if self.commands else "off"
        if self.cmd_vel != "off":
            stamped = self.cmd_vel == "twist_stamped"
            bus.add_writer(
                "cmd_vel",
                "geometry_msgs/msg/TwistStamped" if stamped else "geometry_msgs/msg/Twist",
            )
        self.tf = bool(cfg.dds.tf)
        if self.tf:
            bus.add_writer("tf", "tf2_msgs/msg/TFMessage")
        self._msgs: MessageBuilder | None = None

    # ------------------------------------------------------------------- lifetime
    def start(self) -> None:
        self.bus.start(self._sample)

    def stop(self) -> None:
        return None  # the bus's thread ends in close(), after the final command left

    def close(self) -> None:
        self.bus.flush(1.0)  # the final command acknowledged by reliable readers (<= 1 s)
        self.bus.close()

    # ---------------------------------------------------------------------- inputs
    def _stamp(self, msg: Any, t: float) -> float:
        """``t``, or the header stamp with ``stamps = "header"``."""
        node = self.ctx.cfg.node
        if node.stamps != "header" or not hasattr(msg, "header"):
            return t
        from orchardnav.node.transports.dds import stamp_seconds

        if node.tick_on_clock:  # lockstep: a stamp of 0 is a time
            st = msg.header.stamp
            ts = self.ctx.grid(float(st.sec) + float(st.nanosec) * 1e-9)
        else:
            ts = stamp_seconds(msg.header)
        return ts if math.isfinite(ts) else t

    def _sample(self, s: Any) -> None:
        """Runs in the DDS thread: decode one sample into an event."""
        emit = self.ctx.emit
        t = self.ctx.clock()
        try:
            msg = self.bus.decode(s.msgtype, s.raw)
        except Exception:  # truncated / foreign CDR
            emit(E.Bad(t, "dds", f"{s.topic}.undecodable"))
            return
        t = self._stamp(msg, t)
        decode = _DECODERS.get(s.topic)
        if decode is not None:
            ev = decode(self, msg, t, s)
        elif s.topic == self.ctx.cfg.enable.topic:
            ev = E.Enable(t, "dds", bool(msg.data), s.writer)
        else:
            return
        for e in ev if isinstance(ev, list) else [ev]:
            emit(e)

    def _fix(self, msg: Any, t: float, s: Any) -> Any:
        from orchardnav.io.rosbag import navsat_fix_type

        cov = msg.position_covariance
        cov_type = int(msg.position_covariance_type)
        fix = int(navsat_fix_type(int(msg.status.status), cov, cov_type))
        sig = math.sqrt(max(cov[0], cov[4])) if cov_type > 0 else math.nan
        h_acc = sig * SQRT2 if math.isfinite(sig) else math.nan
        lat, lon, h = float(msg.latitude), float(msg.longitude), float(msg.altitude)
        return E.GnssEpoch(t, "dds", lat, lon, h, fix, h_acc, raw=s.raw)

    def _heading(self, msg: Any, t: float, s: Any) -> Any:
        from orchardnav.io.rosbag import quaternion_yaw

        q = msg.quaternion if hasattr(msg, "quaternion") else msg.orientation
        acc = math.nan
        if hasattr(msg, "orientation_covariance"):
            if msg.orientation_covariance[0] == -1.0:
                # no heading this epoch: the held one must not pair with its fix
                return [
                    E.Bad(t, "dds", "gnss/heading.no_orientation"),
                    E.Heading(t, "dds", math.nan, math.nan, raw=s.raw),
                ]
            v = float(msg.orientation_covariance[8])
            acc = math.sqrt(v) if v > 0 else math.nan
        return E.Heading(t, "dds", quaternion_yaw(q.x, q.y, q.z, q.w), acc, raw=s.raw)

    def _joints(self, msg: Any, t: float, s: Any) -> Any:
        from orchardnav.io.bagwriter import JOINT_NAMES

        names = list(msg.name)
        vel = list(msg.velocity)
        if not all(n in names for n in JOINT_NAMES):
            return E.Bad(t, "dds", "joint_states.missing_joint")
        i, j = names.index(JOINT_NAMES[0]), names.index(JOINT_NAMES[1])
        if len(vel) != len(names):
            return E.Bad(t, "dds", "joint_states.no_velocity")
        return E.Encoders(t, "dds", float(vel[i]), float(vel[j]), raw=s.raw)

    def _clock(self, msg: Any, t: float, s: Any) -> Any:
        c = float(msg.clock.sec) + float(msg.clock.nanosec) * 1e-9
        return E.ClockMsg(t, "dds", self.ctx.grid(c) if self.ctx.cfg.node.tick_on_clock else c)

    # --------------------------------------------------------------------- outputs
    def _builder(self) -> MessageBuilder:
        if self._msgs is None:
            self._msgs = MessageBuilder()
        return self._msgs

    def command(self, t: float, left: float, right: float, v: float, w: float) -> None:
        b = self._builder()
        self.bus.publish("track_controller/commands", b.commands(left, right))
        if self.cmd_vel != "off":
            self.bus.publish("cmd_vel", b.twist(t, v, w, self.cmd_vel == "twist_stamped"))

    def odometry(self, t: float, x: float, y: float, yaw: float, cov: Any) -> None:
        b = self._builder()
        self.bus.publish("odometry/filtered", b.odometry(t, x, y, yaw, cov))
        if self.tf:
            self.bus.publish("tf", b.tf(t, x, y, yaw))

    def path(self, t: float, path: Any) -> None:
        self.bus.publish("orchardnav/path", self._builder().build_path(t, path))

    def diagnostics(self, t: float, level: int, message: str, values: dict[str, str]) -> None:
        self.bus.publish("diagnostics", self._builder().diagnostics(t, level, message, values))


_DECODERS: dict[str, Any] = {
    "gnss/fix": DdsLink._fix,
    "gnss/fix_type": lambda self, msg, t, s: E.FixTypeMsg(t, "dds", int(msg.data)),
    "gnss/heading": DdsLink._heading,
    "joint_states": DdsLink._joints,
    "imu/data": lambda self, msg, t, s: E.YawRate(
        t, "dds", float(msg.angular_velocity.z), raw=s.raw
    ),
    "plan": lambda self, msg, t, s: E.PlanMsg(
        t, "dds", [(float(p.pose.position.x), float(p.pose.position.y)) for p in msg.poses]
    ),
    "clock": DdsLink._clock,
}


def make(ctx: LinkContext) -> DdsLink:
    """The ``dds`` link of :data:`orchardnav.node.links.LINKS`."""
    return DdsLink(ctx)


__all__ = ["DdsLink", "make"]
