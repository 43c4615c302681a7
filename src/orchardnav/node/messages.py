"""The node's messages: the DDS topics it reads and the typestore messages it writes.

:data:`INPUTS` names the topics the node reads (type, QoS), :data:`HEADING_TYPES` the two
message types ``gnss/heading`` may have; :class:`MessageBuilder` builds the outgoing
messages (Odometry, the command array, DiagnosticArray, Path, Twist, TFMessage) with the
bag writer's builders, so what goes on the wire is what a recording holds;
:func:`diagnostics_values` assembles the DiagnosticArray's values from the node's state.
"""

from __future__ import annotations

import math
from typing import Any

#: DDS topics the node reads: name -> (type, QoS)
INPUTS = {
    "gnss/fix": ("sensor_msgs/msg/NavSatFix", "best_effort"),
    "gnss/fix_type": ("std_msgs/msg/UInt8", "best_effort"),
    "joint_states": ("sensor_msgs/msg/JointState", "best_effort"),
    "imu/data": ("sensor_msgs/msg/Imu", "best_effort"),
    "plan": ("nav_msgs/msg/Path", "reliable"),
    "clock": ("rosgraph_msgs/msg/Clock", "best_effort"),
}
#: ``[dds] heading_type`` -> the message type of ``gnss/heading``
HEADING_TYPES = {"imu": "sensor_msgs/msg/Imu", "quaternion": "geometry_msgs/msg/QuaternionStamped"}


class MessageBuilder:
    """Typestore messages for DDS (the same builders as the bags, without collecting)."""

    def __init__(self) -> None:
        from orchardnav.io.bagwriter import BagWriter

        class _Capture(BagWriter):
            def __init__(self) -> None:  # no file
                from rosbags.typesys import Stores, get_typestore

                self.ts = get_typestore(Stores.ROS2_HUMBLE)
                self.T = self.ts.types
                self._types = {}
                self.last: Any = None

            def _add(self, topic: str, msgtype: str, t: float, msg: Any) -> None:
                self.last = msg

        self.c = _Capture()
        self.T = self.c.T

    def commands(self, left: float, right: float) -> Any:
        """Float64MultiArray ``[left, right]`` [rad/s]."""
        self.c.commands(0.0, left, right)
        return self.c.last

    def odometry(self, t: float, x: float, y: float, yaw: float, cov: Any) -> Any:
        self.c.odometry(t, x, y, yaw, cov)
        return self.c.last

    def diagnostics(self, t: float, level: int, message: str, values: dict[str, str]) -> Any:
        self.c.diagnostics(t, level, message, values)
        return self.c.last

    def build_path(self, t: float, path: Any) -> Any:
        self.c.reference(t, path)
        return self.c.last

    def twist(self, t: float, v: float, w: float, stamped: bool) -> Any:
        T = self.T
        v3 = T["geometry_msgs/msg/Vector3"]
        tw = T["geometry_msgs/msg/Twist"](
            linear=v3(x=float(v), y=0.0, z=0.0), angular=v3(x=0.0, y=0.0, z=float(w))
        )
        if not stamped:
            return tw
        return T["geometry_msgs/msg/TwistStamped"](header=self.c._header(t, "base_link"), twist=tw)

    def tf(self, t: float, x: float, y: float, yaw: float) -> Any:
        T = self.T
        tr = T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=0.0),
            rotation=self.c._quat(float(yaw)),
        )
        ts = T["geometry_msgs/msg/TransformStamped"](
            header=self.c._header(t, "map"), child_frame_id="base_link", transform=tr
        )
        return T["tf2_msgs/msg/TFMessage"](transforms=[ts])


def diagnostics_values(node: Any, t: float, c: Any, est: Any) -> tuple[int, str, dict[str, str]]:
    """(level, message, values) of the node's diagnostics at node time ``t`` [s]: the
    ``node``'s (:class:`orchardnav.node.app.Node`) fix, encoder and watchdog state, its
    counters and links, the last command ``c`` and estimate ``est`` (None: none yet);
    level 0 OK, 1 warn (not armed or not ``go``), 2 error (``stop`` while armed)."""
    from orchardnav.node.watchdog import ARMED
    from orchardnav.sensors.fix import FixType

    nc = node.nav.counters
    vals = {
        "fix_type": FixType(min(max(node.fix_type, 0), 4)).key,
        "fix_age_s": f"{t - node.t_fix:.3f}" if math.isfinite(node.t_fix) else "inf",
        "encoder_age_s": f"{t - node.t_enc:.3f}" if math.isfinite(node.t_enc) else "inf",
        "e_y_m": f"{c.e_y:.4f}" if math.isfinite(c.e_y) else "nan",
        "integrity": c.status,
        "reason": c.reason,
        "watchdog": node.wd.state,
        "watchdog_reason": node.wd.reason,
        "watchdog_trips": str(node.wd.trips),
        "enable_refused": str(node.wd.refused),
        "fixes": str(node.n_fix),
        "leg": str(int(node.nav.pipeline.leg[0])),
        "input_to_command_ms": f"{node.cmd_latency * 1e3:.4f}",
        "rejected_out_of_order": str(nc.out_of_order),
        "rejected_duplicate": str(nc.duplicate),
        "rejected_non_finite": str(nc.non_finite),
        "gated_position": str(nc.gated_position),
        "gated_heading": str(nc.gated_heading),
    }
    for k, v in nc.extra.items():
        vals[f"rejected_{k}"] = str(v)
    for k, v in sorted(node.bad.items()):
        vals[f"bad.{k}"] = str(v)
    for k, up in sorted(node.links.items()):
        vals[f"link.{k}"] = "up" if up else "down"
    if est is not None:
        for n, p in zip(est.mode_names, est.mode_probabilities, strict=False):
            vals[f"mu_{n}"] = f"{float(p):.4f}"
    level = 0 if (node.wd.state == ARMED or node.cfg.node.estimate_only) and c.status == "go" else 1
    if c.status == "stop" and node.wd.state == ARMED:
        level = 2
    return level, f"{c.status}; watchdog {node.wd.state}", vals


__all__ = ["HEADING_TYPES", "INPUTS", "MessageBuilder", "diagnostics_values"]
