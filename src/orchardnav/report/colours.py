"""The colours of every plot: one per GNSS fix type, one per path segment kind, a cycle for
the strips of a coverage plan."""

from __future__ import annotations

from orchardnav.sensors.fix import FixType

#: matplotlib colour of each fix type (field-log plots also show ``NONE``).
FIX_COLOURS = {
    FixType.RTK_FIXED: "tab:green",
    FixType.RTK_FLOAT: "tab:orange",
    FixType.DGPS: "tab:red",
    FixType.SINGLE: "tab:purple",
    FixType.NONE: "0.6",
}

#: the fix types a simulated trial plots (no-fix epochs carry no measurement)
SIM_FIX_COLOURS = {f: c for f, c in FIX_COLOURS.items() if f is not FixType.NONE}

#: matplotlib colour of each path segment kind (``Path.segment_kinds``).
SEGMENT_COLOURS = {
    "row": "tab:green",
    "turn": "tab:blue",
    "lead": "0.5",
    "path": "tab:green",
    "reverse": "tab:purple",
}

#: matplotlib colours the strips of a coverage plan cycle through (report/strips.py).
STRIP_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple",
                 "tab:brown", "tab:pink", "tab:olive", "tab:cyan")  # fmt: skip

__all__ = ["FIX_COLOURS", "SEGMENT_COLOURS", "SIM_FIX_COLOURS", "STRIP_COLOURS"]
