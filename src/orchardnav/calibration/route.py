"""The calibration drive: a short route that excites every calibrated parameter.

Layout (ENU metres, start at the origin heading east):

1. straight ``straight`` [m] east (radius left/right, heading offset),
2. a 180 degree LEFT turn of radius ``radius`` [m] (gauge, lever arm),
3. straight ``straight`` [m] west (the opposite direction: separates a heading offset from
   a lateral antenna offset and from a crab angle of the track),
4. a 180 degree RIGHT turn (the other turn direction: separates the lateral and forward
   lever arm, which swap sign with the turn direction, from the gauge),
5. straight ``straight`` [m] east,
6. a figure-eight: a full circle left, then a full circle right (long steady turns both
   ways at a constant yaw rate),
7. a straight lead-out of ``lead_out`` [m].

Full stops (``stop_s``): at the start, at the end of each long straight before its turn and
at the end. Each stop is held ``stop_time`` [s] and the vehicle then drives off briskly:
the speed steps are what separate the actuator lag from its dead time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from orchardnav.errors import UserError
from orchardnav.paths.path import Path
from orchardnav.paths.routes import chain_route


@dataclass(frozen=True)
class CalibrationRoute:
    """The calibration route and how to drive it.

    Attributes:
        path: the reference path (segments "lead", "row" for the straights, "turn").
        stop_s: arc lengths [m] of the full stops (start and end included).
        speed: recommended steady speed [m/s].
        stop_time: how long to stand still at each stop [s].
        duration: expected drive time [s] at ``speed`` including the stops.
    """

    path: Path
    stop_s: tuple[float, ...]
    speed: float
    stop_time: float
    duration: float

    def note(self) -> str:
        """The driving instructions as plain text (several lines)."""
        lo, hi = 0.8 * self.speed, 1.2 * self.speed
        stops = ", ".join(f"{s:.1f}" for s in self.stop_s)
        return (
            f"Calibration drive: {self.path.length:.1f} m, about {self.duration / 60:.1f} min "
            f"at {self.speed:.1f} m/s ({lo:.1f}-{hi:.1f} m/s is fine; keep it steady).\n"
            f"Firm, level ground; RTK fixed throughout (open sky, no canopy); record GNSS "
            f"(position and dual-antenna heading), both sprocket encoders and the sprocket "
            f"commands.\n"
            f"Stop fully for {self.stop_time:.0f} s at s = {stops} m, then drive off with a "
            f"brisk step in speed (not a ramp): the steps identify the actuator lag and "
            f"dead time.\n"
            f"Drive the turns at the route's radius; do not cut them. Then run: "
            f"orchardnav calibrate LOG --encoders ENC.csv --commands CMD.csv --out vehicle.toml"
        )


def calibration_route(
    straight: float = 25.0,
    radius: float = 4.0,
    lead_out: float = 8.0,
    speed: float = 1.0,
    stop_time: float = 3.0,
    ds: float = 0.05,
    straight_only: bool = False,
) -> CalibrationRoute:
    """The calibration route (see the module docstring).

    Args:
        straight: length of each long straight [m].
        radius: turn radius of the U-turns and the figure-eight [m] (>= the vehicle's
            minimum turning radius).
        lead_out: final straight [m].
        speed: recommended drive speed [m/s].
        stop_time: time standing still at each stop [s].
        ds: sample spacing of the path [m].
        straight_only: a straight line of the same total length instead (for tests of the
            observability report: it excites neither the gauge nor the lever arm).

    Raises:
        ValueError: a non-positive length, radius, speed or spacing.
    """
    for name, v in (("straight", straight), ("radius", radius), ("speed", speed), ("ds", ds)):
        if not (math.isfinite(v) and v > 0):
            raise UserError(f"{name} must be a positive number, got {v!r}")
    if not (math.isfinite(lead_out) and lead_out >= 0) or not (stop_time >= 0):
        raise UserError("lead_out and stop_time must be non-negative")
    k = 1.0 / radius
    half, full = math.pi * radius, 2.0 * math.pi * radius
    kinds = ("row", "turn", "row", "turn", "row", "turn", "lead")
    prims = [
        (straight, 0.0, 0),
        (half, k, 1),
        (straight, 0.0, 2),
        (half, -k, 3),
        (straight, 0.0, 4),
        (full, k, 5),
        (full, -k, 5),
        (lead_out, 0.0, 6),
    ]
    prims = [p for p in prims if p[0] > 0.0]
    stops_at = [0.0, straight, 2.0 * straight + half]
    if straight_only:
        total = sum(p[0] for p in prims)
        prims = [(total, 0.0, 0)]
        kinds = ("row",)
        stops_at = [0.0, total / 3.0, 2.0 * total / 3.0]
    path = chain_route(prims, kinds, ds)
    stops = (*stops_at, path.length)
    duration = path.length / speed + stop_time * len(stops) + 2.0 * len(stops) * 0.5
    return CalibrationRoute(
        path=path,
        stop_s=tuple(float(s) for s in stops),
        speed=float(speed),
        stop_time=float(stop_time),
        duration=float(duration),
    )


__all__ = ["CalibrationRoute", "calibration_route"]
