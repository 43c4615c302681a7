"""The node's vehicle interfaces: one protocol, one table of them by name.

A :class:`VehicleLink` delivers its inputs as :mod:`orchardnav.node.events` events through
the ``emit`` it was built with (from its own thread) and sends the node's outputs: the
track command, odometry, the path and diagnostics (a link without such an output does
nothing with it). :data:`LINKS` maps a link's name to its :class:`LinkSpec`: when the
config asks for it (``wanted``), whether it delivers encoders, and its factory
(``"module:function"``, imported only when the link is opened, so a node without DDS
never imports cyclonedds). :func:`open_links` opens every wanted link in table order.

A new vehicle interface is its module (a class with the :class:`VehicleLink` methods and a
factory ``make(ctx) -> VehicleLink``) and one :class:`LinkSpec` line here.
"""

from __future__ import annotations

import math
import urllib.parse
from collections.abc import Callable
from dataclasses import dataclass
from importlib import import_module
from typing import Any, Protocol

from orchardnav.errors import UserError
from orchardnav.node.config import NodeConfig
from orchardnav.node.transports.base import Clock, Emit, OutputsNone


class VehicleLink(Protocol):
    """A vehicle interface (DDS, a receiver stream, gpsd, CAN): times ``t`` [s] are node
    times, speeds rad/s and m/s, poses ENU m and rad."""

    name: str

    def start(self) -> None:
        """Begin delivering input events."""

    def stop(self) -> None:
        """Ask the link's threads to end (returns at once)."""

    def close(self) -> None:
        """Wait for the threads and release the link's resources."""

    def command(self, t: float, left: float, right: float, v: float, w: float) -> None:
        """Send a track command: sprockets [rad/s], speed [m/s], yaw rate [rad/s]."""

    def odometry(self, t: float, x: float, y: float, yaw: float, cov: Any) -> None:
        """Send the fused pose [m, m, rad] with its 3x3 covariance."""

    def path(self, t: float, path: Any) -> None:
        """Send the reference path."""

    def diagnostics(self, t: float, level: int, message: str, values: dict[str, str]) -> None:
        """Send one diagnostics status (level 0 OK, 1 WARN, 2 ERROR)."""


@dataclass
class LinkContext:
    """What a link factory gets: the node's config, its ``emit`` (puts an event on the
    node's queue, from any thread) and ``clock()`` (node time [s])."""

    cfg: NodeConfig
    emit: Emit
    clock: Clock

    def grid(self, t: float) -> float:
        """Lockstep (``tick_on_clock``): the time in whole control periods, k / rate_hz with
        k the nearest whole number (a lockstep simulator steps in whole periods; this makes
        the node's times bit-identical to the simulator's k * dt, which a stamp in integer
        nanoseconds cannot carry)."""
        period = 1.0 / self.cfg.node.rate_hz
        return round(t / period) * period if math.isfinite(t) else t


def gnss_scheme(cfg: NodeConfig) -> str:
    """The scheme of ``--gnss URL`` (``""`` without one)."""
    return urllib.parse.urlsplit(cfg.gnss.url).scheme if cfg.gnss.url else ""


#: pyserial URL schemes (``tcp`` is a plain socket) read by the receiver stream link.
STREAM_SCHEMES = ("tcp", "serial", "socket", "loop", "rfc2217")


@dataclass(frozen=True)
class LinkSpec:
    """One link kind: ``wanted(cfg)`` when the config asks for it, ``encoders(cfg)`` when
    it then delivers encoder readings, ``factory`` ``"module:function"`` taking a
    :class:`LinkContext`."""

    wanted: Callable[[NodeConfig], bool]
    factory: str
    encoders: Callable[[NodeConfig], bool] = lambda cfg: False


#: The vehicle links by name, in the order they are opened.
LINKS: dict[str, LinkSpec] = {
    "dds": LinkSpec(
        lambda c: c.dds.enabled, "orchardnav.node.transports.dds_link:make", lambda c: True
    ),
    "can": LinkSpec(
        lambda c: bool(c.can.bus),
        "orchardnav.node.transports.can_bus:make",
        lambda c: bool(c.can.encoder_message),
    ),
    "gpsd": LinkSpec(lambda c: gnss_scheme(c) == "gpsd", "orchardnav.node.transports.gpsd:make"),
    "stream": LinkSpec(
        lambda c: gnss_scheme(c) in STREAM_SCHEMES, "orchardnav.node.transports.nmea_stream:make"
    ),
}


def has_encoders(cfg: NodeConfig) -> bool:
    """True when a wanted link delivers encoder readings."""
    return any(s.wanted(cfg) and s.encoders(cfg) for s in LINKS.values())


def check_sources(cfg: NodeConfig) -> None:
    """:class:`UserError` when the config names an input no wanted link delivers."""
    if not cfg.gnss.url and not cfg.dds.enabled:
        raise UserError("no GNSS input: give --gnss URL or --transport dds")
    if cfg.gnss.url and not (LINKS["gpsd"].wanted(cfg) or LINKS["stream"].wanted(cfg)):
        raise UserError(f"--gnss {cfg.gnss.url}: unknown scheme (serial://, tcp://, gpsd://)")
    if cfg.enable.source == "dds" and not cfg.dds.enabled:
        raise UserError("[enable] source = 'dds' needs --transport dds")
    if cfg.enable.source == "can" and not (cfg.can.bus and cfg.can.enable_message):
        raise UserError("[enable] source = 'can' needs --can and [can] enable_message")


def open_links(ctx: LinkContext) -> list[VehicleLink]:
    """Build every link the config asks for (not started); on a failure, close the ones
    already built and re-raise."""
    check_sources(ctx.cfg)
    links: list[VehicleLink] = []
    try:
        for spec in LINKS.values():
            if spec.wanted(ctx.cfg):
                module, _, fn = spec.factory.partition(":")
                links.append(getattr(import_module(module), fn)(ctx))
    except BaseException:
        for link in links:
            link.close()
        raise
    return links


__all__ = [
    "LINKS",
    "LinkContext",
    "LinkSpec",
    "OutputsNone",
    "VehicleLink",
    "check_sources",
    "has_encoders",
    "open_links",
]
