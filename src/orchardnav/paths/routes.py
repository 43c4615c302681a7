"""Generated routes from exact geometry: straight lines and circular arcs.

Every route is a chain of primitives (straight or arc) with analytic heading and curvature,
sampled finely and handed to :meth:`Path.from_samples`. Units: metres, radians, 1/m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from orchardnav.geometry.angles import wrap_angle
from orchardnav.paths.path import Path

_SUBSAMPLE = 4  # exact geometry is sampled at ds / _SUBSAMPLE before uniform resampling


@dataclass(frozen=True)
class _Primitive:
    """A straight (curvature 0) or circular arc of ``length`` [m] with signed ``curvature``."""

    length: float
    curvature: float
    segment: int


def _chain(
    prims: list[_Primitive],
    x0: float,
    y0: float,
    h0: float,
    kinds: tuple[str, ...],
    ds: float,
    mirror: bool = False,
) -> Path:
    """Sample a chain of primitives starting at pose (x0, y0, h0) and build the Path."""
    prims = [p for p in prims if p.length > 0.0]
    lengths = np.array([p.length for p in prims])
    starts = np.r_[0.0, np.cumsum(lengths)]
    total = float(starts[-1])
    n = max(1, int(np.ceil(total * _SUBSAMPLE / ds)))
    s = np.linspace(0.0, total, n + 1)
    x = np.empty_like(s)
    y = np.empty_like(s)
    h = np.empty_like(s)
    k = np.empty_like(s)
    seg = np.empty(s.size, dtype=np.intp)
    which = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, len(prims) - 1)
    px, py, ph = x0, y0, h0
    for i, p in enumerate(prims):
        sel = which == i
        ell = s[sel] - starts[i]
        kap = p.curvature
        if kap == 0.0:
            x[sel] = px + ell * np.cos(ph)
            y[sel] = py + ell * np.sin(ph)
            h[sel] = ph
            px, py = px + p.length * np.cos(ph), py + p.length * np.sin(ph)
        else:
            x[sel] = px + (np.sin(ph + kap * ell) - np.sin(ph)) / kap
            y[sel] = py - (np.cos(ph + kap * ell) - np.cos(ph)) / kap
            h[sel] = ph + kap * ell
            ph_end = ph + kap * p.length
            px = px + (np.sin(ph_end) - np.sin(ph)) / kap
            py = py - (np.cos(ph_end) - np.cos(ph)) / kap
            ph = ph_end
        k[sel] = kap
        seg[sel] = p.segment
    if mirror:
        y, h, k = -y, -h, -k
    return Path.from_samples(
        x, y, heading=wrap_angle(h), curvature=k, segment=seg, segment_kinds=kinds, ds=ds
    )


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    return value


def _non_negative(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value) or value < 0.0:
        raise ValueError(f"{name} must be a non-negative number, got {value!r}")
    return value


def headland_turn(spacing: float, r_min: float, side: float, segment: int) -> list[_Primitive]:
    """Arcs that turn 180 degrees onto a parallel line ``spacing`` [m] away.

    ``side`` = +1 for the next line on the left, -1 on the right. With spacing < 2 r_min an
    omega (bulb) turn: turn away with radius r_min, a large arc of radius r_min tangent to
    both outer arcs, turn away again. The outer arcs are centred r_min beyond the two lines
    (local centres (0, -r), (0, d + r)); the middle centre (a, d/2) with
    a = sqrt(4 r^2 - (d/2 + r)^2) touches both, so every arc has radius exactly r_min.
    With spacing >= 2 r_min a U-turn: quarter arc, straight of spacing - 2 r_min, quarter arc.
    """
    r, d = r_min, spacing
    k = side / r
    if d < 2.0 * r:
        a = np.sqrt(4.0 * r * r - (0.5 * d + r) ** 2)
        phi = float(np.arctan2(0.5 * d + r, a))  # direction from outer centre to middle centre
        outer = r * (0.5 * np.pi - phi)
        middle = r * (2.0 * np.pi - 2.0 * phi)
        return [
            _Primitive(outer, -k, segment),
            _Primitive(middle, k, segment),
            _Primitive(outer, -k, segment),
        ]
    quarter = 0.5 * np.pi * r
    return [
        _Primitive(quarter, k, segment),
        _Primitive(d - 2.0 * r, 0.0, segment),
        _Primitive(quarter, k, segment),
    ]


def row_route(
    n_rows: int = 4,
    row_length: float = 100.0,
    spacing: float = 3.75,
    r_min: float = 2.5,
    headland: float = 5.0,
    lead_in: float = 5.0,
    lead_out: float = 5.0,
    first_turn: str = "left",
    ds: float = 0.05,
) -> Path:
    """Continuous route through ``n_rows`` adjacent rows, joined by headland turns.

    Row 0 runs from (0, 0) east to (row_length, 0); row k lies on y = k * spacing [m]
    (``first_turn="left"``; ``"right"`` mirrors the route to y = -k * spacing), rows
    alternate direction. A straight lead-in of ``lead_in`` [m] comes before the first row
    (from x = -lead_in) and a lead-out of ``lead_out`` [m] follows the last. At each row end
    the path goes straight ``headland`` [m], turns (omega when spacing < 2 r_min, else U;
    see :func:`headland_turn`) and comes back ``headland`` [m] into the next row. Curvature
    never exceeds 1/r_min. Segments: "lead" (lead-in), "row", "turn" (headland straights
    plus arcs), ..., "row", "lead" (lead-out); zero-length leads are omitted.
    Raises ValueError for invalid arguments.
    """
    if isinstance(n_rows, bool) or int(n_rows) != n_rows or n_rows < 1:
        raise ValueError(f"n_rows must be an integer >= 1, got {n_rows!r}")
    n_rows = int(n_rows)
    row_length = _positive("row_length", row_length)
    spacing = _positive("spacing", spacing)
    r_min = _positive("r_min", r_min)
    headland = _non_negative("headland", headland)
    lead_in = _non_negative("lead_in", lead_in)
    lead_out = _non_negative("lead_out", lead_out)
    ds = _positive("ds", ds)
    if first_turn not in ("left", "right"):
        raise ValueError(f"first_turn must be 'left' or 'right', got {first_turn!r}")

    prims: list[_Primitive] = []
    kinds: list[str] = []

    def new_segment(kind: str) -> int:
        kinds.append(kind)
        return len(kinds) - 1

    if lead_in > 0.0:
        prims.append(_Primitive(lead_in, 0.0, new_segment("lead")))
    for row in range(n_rows):
        prims.append(_Primitive(row_length, 0.0, new_segment("row")))
        if row < n_rows - 1:
            seg = new_segment("turn")
            side = 1.0 if row % 2 == 0 else -1.0  # east end: next row on the left
            prims.append(_Primitive(headland, 0.0, seg))
            prims.extend(headland_turn(spacing, r_min, side, seg))
            prims.append(_Primitive(headland, 0.0, seg))
    if lead_out > 0.0:
        prims.append(_Primitive(lead_out, 0.0, new_segment("lead")))
    return _chain(prims, -lead_in, 0.0, 0.0, tuple(kinds), ds, mirror=first_turn == "right")


def row_segments(path: Path) -> list[int]:
    """Segment ids of ``path`` whose kind is "row", in order along the path."""
    return [i for i, kind in enumerate(path.segment_kinds) if kind == "row"]


def straight_route(
    length: float, heading: float = 0.0, origin: ArrayLike = (0.0, 0.0), ds: float = 0.05
) -> Path:
    """Straight path of ``length`` [m] from ``origin`` (x, y) [m] in direction ``heading`` [rad]."""
    length = _positive("length", length)
    ds = _positive("ds", ds)
    x0, y0 = (float(v) for v in np.asarray(origin, dtype=float).ravel()[:2])
    return _chain([_Primitive(length, 0.0, 0)], x0, y0, float(heading), ("path",), ds)


def circle_route(
    radius: float,
    laps: float = 1.0,
    origin: ArrayLike = (0.0, 0.0),
    start_heading: float = 0.0,
    ds: float = 0.05,
) -> Path:
    """Counter-clockwise circle of ``radius`` [m], ``laps`` laps, as an open path.

    The path starts AT ``origin`` (x, y) [m] heading ``start_heading`` [rad]; the centre is
    ``radius`` to the left of the start. Curvature is exactly 1/radius.
    """
    radius = _positive("radius", radius)
    laps = _positive("laps", laps)
    ds = _positive("ds", ds)
    x0, y0 = (float(v) for v in np.asarray(origin, dtype=float).ravel()[:2])
    arc = _Primitive(2.0 * np.pi * radius * laps, 1.0 / radius, 0)
    return _chain([arc], x0, y0, float(start_heading), ("path",), ds)
