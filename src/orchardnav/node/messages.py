"""The node's messages: the DDS topics it reads and the typestore messages it writes.

:data:`INPUTS` names the topics the node reads (type, QoS), :data:`HEADING_TYPES` the two
message types ``gnss/heading`` may have; :class:`MessageBuilder` builds the outgoing
messages (Odometry, the command array, DiagnosticArray, Path, Twist, TFMessage) with the
bag writer's builders, so what goes on the wire is what a recording holds.
"""

from __future__ import annotations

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


__all__ = ["HEADING_TYPES", "INPUTS", "MessageBuilder"]
