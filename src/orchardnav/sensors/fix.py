"""GNSS fix types shared by the simulator, the estimators and the log readers."""

from __future__ import annotations

from enum import IntEnum


class FixType(IntEnum):
    """Receiver solution type, ordered from worst to best."""

    NONE = 0
    SINGLE = 1
    DGPS = 2
    RTK_FLOAT = 3
    RTK_FIXED = 4

    @property
    def key(self) -> str:
        """JSON name: ``rtk_fixed``, ``rtk_float``, ``dgps``, ``single`` or ``none``."""
        return self.name.lower()


#: NMEA GGA fix quality -> FixType (0 invalid, 1 GPS, 2 DGPS, 4 RTK fixed, 5 RTK float,
#: 3 PPS, 6 dead reckoning, 7 manual, 8 simulation are treated as below).
GGA_QUALITY_TO_FIX = {
    0: FixType.NONE,
    1: FixType.SINGLE,
    2: FixType.DGPS,
    3: FixType.DGPS,
    4: FixType.RTK_FIXED,
    5: FixType.RTK_FLOAT,
    6: FixType.NONE,
    7: FixType.NONE,
    8: FixType.NONE,
}
