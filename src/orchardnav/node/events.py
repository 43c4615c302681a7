"""What the transports hand to the node's loop (one queue, one consumer).

Every event carries ``t`` [s], the node-clock time of its arrival (or the message stamp
when ``stamps = "header"``), and ``source``, the name of the transport it came from.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from orchardnav.io.epochs import GnssFix


@dataclass
class GnssEpoch(GnssFix):
    """One receiver epoch (the fields of :class:`orchardnav.io.epochs.GnssFix`: ``t``,
    ``source``, position, fix, ``h_acc``, heading, ``rx_time``) as a node event."""

    raw: bytes | None = None  # DDS: the CDR bytes as received (recorded as they are)
    rx: float = math.nan  # time.monotonic() at arrival [s] (the node stamps it)


@dataclass
class FixTypeMsg:
    """``gnss/fix_type`` (std_msgs/UInt8 FixType code): RTK fixed vs float, lossless."""

    t: float
    source: str
    value: int
    rx: float = math.nan  # time.monotonic() at arrival [s] (the node stamps it)


@dataclass
class Heading:
    """A heading-only message (``gnss/heading``): ENU yaw [rad], 1-sigma [rad]."""

    t: float
    source: str
    yaw: float
    acc: float = math.nan
    raw: bytes | None = None
    rx: float = math.nan  # time.monotonic() at arrival [s] (the node stamps it)


@dataclass
class Encoders:
    """Sprocket speeds [rad/s], the mean since the previous reading."""

    t: float
    source: str
    left: float
    right: float
    raw: bytes | None = None
    rx: float = math.nan  # time.monotonic() at arrival [s] (the node stamps it)


@dataclass
class YawRate:
    """``imu/data`` angular_velocity.z [rad/s] (recorded; fused by a method with a gyro,
    ``proposed+imu``)."""

    t: float
    source: str
    rate: float
    raw: bytes | None = None


@dataclass
class Enable:
    """An enable/deadman value from ``source`` (``dds`` or ``can``)."""

    t: float
    source: str
    value: bool
    writer: str = ""  # DDS: the publishing writer's GUID (hex), when known


@dataclass
class PlanMsg:
    """A ``plan`` (nav_msgs/Path) as (x, y) [m] in the map frame."""

    t: float
    source: str
    xy: list[tuple[float, float]] = field(default_factory=list)


@dataclass
class ClockMsg:
    """``clock`` (sim time) [s]."""

    t: float
    source: str
    clock: float
    rx: float = math.nan  # time.monotonic() at arrival [s] (the node stamps it)


@dataclass
class Bad:
    """Bad input on a live stream: counted in diagnostics as ``<source>.<reason>``."""

    t: float
    source: str
    reason: str
    n: int = 1


@dataclass
class Link:
    """A transport connected (``up``) or lost its peer."""

    t: float
    source: str
    up: bool
    detail: str = ""


Event = (
    GnssEpoch | FixTypeMsg | Heading | Encoders | YawRate | Enable | PlanMsg | ClockMsg | Bad | Link
)
AnyEvent = Any
