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

#: matplotlib colours of the methods' lines in the run and benchmark plots, in method
#: order: none is a fix colour, so a track never looks like the GNSS fixes under it, and
#: none is black, the true values that estimates are drawn against.
METHOD_COLOURS = ("tab:blue", "tab:brown", "tab:cyan", "tab:pink", "tab:olive", "navy",
                  "goldenrod")  # fmt: skip


def method_colour(i: int) -> str:
    """The colour of the ``i``-th method of a run (cycling through :data:`METHOD_COLOURS`)."""
    return METHOD_COLOURS[i % len(METHOD_COLOURS)]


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

__all__ = [
    "FIX_COLOURS",
    "METHOD_COLOURS",
    "SEGMENT_COLOURS",
    "SIM_FIX_COLOURS",
    "STRIP_COLOURS",
    "method_colour",
]
