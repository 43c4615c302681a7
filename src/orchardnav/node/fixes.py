"""A receiver fix in the navigator's frame: geodetic -> local ENU about the node's datum
(taken from the first fix when none is configured), then antenna -> reference point by
the vehicle file's lever arm.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

Datum = tuple[float, float, float]


class Placed(NamedTuple):
    """A placed fix: ENU ``x``, ``y`` [m] of the reference point (NaN without a position
    fix), the bad-input ``reason`` (``""`` none; ``gnss_non_finite`` and
    ``gnss_out_of_range`` reject the fix, ``lever_arm_no_heading`` leaves x, y the
    antenna's) and ``new_datum`` (this fix set the datum)."""

    x: float
    y: float
    reason: str = ""
    new_datum: bool = False


#: The reasons of :class:`Placed` that reject a fix.
REJECTED = ("gnss_non_finite", "gnss_out_of_range")


@dataclass
class FixFrame:
    """The node's frame for fixes: ``datum`` (lat [deg], lon [deg], h [m]; None until the
    first fix) and the antenna's ``lever`` arm (forward, left) [m] from the reference
    point."""

    datum: Datum | None = None
    lever: tuple[float, float] = (0.0, 0.0)

    def place(
        self, lat: float, lon: float, height: float, fix: int, yaw: Callable[[], float]
    ) -> Placed:
        """The reference point of a fix of FixType code ``fix`` at ``lat``, ``lon`` [deg],
        ``height`` [m]; ``yaw()`` [rad] (NaN: unknown) is asked only when the lever arm
        needs it. A fix without position (``fix <= 0``) gives NaN x, y."""
        if fix <= 0:
            return Placed(math.nan, math.nan)
        if not (math.isfinite(lat) and math.isfinite(lon)):
            return Placed(math.nan, math.nan, "gnss_non_finite")
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return Placed(math.nan, math.nan, "gnss_out_of_range")
        from orchardnav.geometry.datum import to_enu

        new_datum = self.datum is None
        if self.datum is None:
            self.datum = (lat, lon, height if math.isfinite(height) else 0.0)
        ex, ey = to_enu(lat, lon, self.datum)
        x, y = float(ex), float(ey)
        if self.lever == (0.0, 0.0):
            return Placed(x, y, "", new_datum)
        from orchardnav.geometry.lever_arm import antenna_to_reference

        th = yaw()
        if not math.isfinite(th):
            return Placed(x, y, "lever_arm_no_heading", new_datum)
        rx, ry = antenna_to_reference(x, y, th, *self.lever)
        return Placed(float(rx), float(ry), "", new_datum)


__all__ = ["REJECTED", "Datum", "FixFrame", "Placed"]
