"""Generated routes from exact geometry: straight lines and circular arcs.

Every route is a chain of primitives (straight or arc) with analytic heading and curvature,
sampled finely and handed to :meth:`Path.from_samples`. Units: metres, radians, 1/m.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from orchardnav import limits
from orchardnav.errors import UserError
from orchardnav.geometry.angles import wrap_angle
from orchardnav.paths.path import _DUPLICATE_TOL, FloatArray, Path, _uniform_grid

_SUBSAMPLE = 4  # exact geometry is sampled at ds / _SUBSAMPLE before uniform resampling


@dataclass(frozen=True)
class _Primitive:
    """A straight (curvature 0) or circular arc of ``length`` [m] with signed ``curvature``."""

    length: float
    curvature: float
    segment: int


_CHUNK = 1 << 16  # sub-samples generated at once: bounds the memory of long routes


def _start_poses(
    prims: list[_Primitive], x0: float, y0: float, h0: float
) -> list[tuple[float, float, float]]:
    """Pose (x, y [m], heading [rad]) at the start of every primitive, chained exactly."""
    poses = []
    px, py, ph = x0, y0, h0
    for p in prims:
        poses.append((px, py, ph))
        kap = p.curvature
        if kap == 0.0:
            px, py = px + p.length * np.cos(ph), py + p.length * np.sin(ph)
        else:
            ph_end = ph + kap * p.length
            px = px + (np.sin(ph_end) - np.sin(ph)) / kap
            py = py - (np.cos(ph_end) - np.cos(ph)) / kap
            ph = ph_end
    return poses


def _subsamples(
    prims: list[_Primitive],
    poses: list[tuple[float, float, float]],
    starts: FloatArray,
    total: float,
    n: int,
    mirror: bool,
    chunk: int,
) -> Iterator[tuple[FloatArray, ...]]:
    """Exact geometry at sub-sample indices 0..n (``linspace(0, total, n + 1)``), in chunks.

    Yields ``(x, y, heading, curvature, segment)`` for consecutive index ranges of at most
    ``chunk`` samples. Each chunk computes the same values, element by element, as one
    pass over the whole grid would (the grid, the primitive of each sample and the
    closed-form poses), so the result does not depend on the chunk size; the work is
    linear in the number of samples and primitives (each primitive is a contiguous slice).
    """
    step = (total - 0.0) / n
    last = len(prims) - 1
    for a in range(0, n + 1, chunk):
        b = min(a + chunk, n + 1)
        s = np.arange(a, b, dtype=float)
        s *= step
        s += 0.0
        if b == n + 1:
            s[-1] = total
        which = np.clip(np.searchsorted(starts, s, side="right") - 1, 0, last)
        x = np.empty_like(s)
        y = np.empty_like(s)
        h = np.empty_like(s)
        k = np.empty_like(s)
        seg = np.empty(s.size, dtype=np.intp)
        lo = int(which[0])
        edges = np.searchsorted(which, np.arange(lo, int(which[-1]) + 2))
        for i, i0, i1 in zip(range(lo, int(which[-1]) + 1), edges[:-1], edges[1:], strict=True):
            if i1 <= i0:
                continue
            p = prims[i]
            px, py, ph = poses[i]
            ell = s[i0:i1] - starts[i]
            kap = p.curvature
            if kap == 0.0:
                x[i0:i1] = px + ell * np.cos(ph)
                y[i0:i1] = py + ell * np.sin(ph)
                h[i0:i1] = ph
            else:
                x[i0:i1] = px + (np.sin(ph + kap * ell) - np.sin(ph)) / kap
                y[i0:i1] = py - (np.cos(ph + kap * ell) - np.cos(ph)) / kap
                h[i0:i1] = ph + kap * ell
            k[i0:i1] = kap
            seg[i0:i1] = p.segment
        if mirror:
            y, h, k = -y, -h, -k
        yield x, y, wrap_angle(h), k, seg


class _Kept:
    """Running state of the duplicate filter, chord length and heading unwrap over chunks."""

    def __init__(self) -> None:
        self.prev_xy: tuple[float, float] | None = None  # last sub-sample, kept or not
        self.last: tuple[float, ...] | None = None  # last KEPT: x, y, h, k, seg, s, unwrap
        self.turns = 0.0  # running sum of the unwrap corrections

    def take(self, x: FloatArray, y: FloatArray, h: FloatArray, k: FloatArray, seg: NDArray):
        """Chunk source arrays (last kept sample first) with arc length and unwrapped heading.

        Same arithmetic as ``Path.from_samples``: consecutive points within the duplicate
        tolerance are dropped, ``s`` is the running sum of chord lengths, the heading is
        ``np.unwrap``-ed with its corrections summed in order.
        """
        if self.prev_xy is None:
            keep = np.r_[True, np.hypot(np.diff(x), np.diff(y)) > _DUPLICATE_TOL]
        else:
            px = np.r_[self.prev_xy[0], x]
            py = np.r_[self.prev_xy[1], y]
            keep = np.hypot(np.diff(px), np.diff(py)) > _DUPLICATE_TOL
        self.prev_xy = (float(x[-1]), float(y[-1]))
        x, y, h, k, seg = x[keep], y[keep], h[keep], k[keep], seg[keep]
        if self.last is None:
            if x.size == 0:
                return None
            lx, ly, lh, lk, lseg, ls, lu = x[0], y[0], h[0], k[0], seg[0], 0.0, h[0]
            x, y, h, k, seg = x[1:], y[1:], h[1:], k[1:], seg[1:]
        else:
            lx, ly, lh, lk, lseg, ls, lu = self.last
        xs = np.r_[lx, x]
        ys = np.r_[ly, y]
        hs = np.r_[lh, h]
        ks = np.r_[lk, k]
        segs = np.r_[np.intp(lseg), seg].astype(np.intp)
        ss = np.cumsum(np.r_[ls, np.hypot(np.diff(xs), np.diff(ys))])
        dd = np.diff(hs)
        ddmod = np.mod(dd + np.pi, 2.0 * np.pi) - np.pi
        np.copyto(ddmod, np.pi, where=(ddmod == -np.pi) & (dd > 0))
        corr = ddmod - dd
        np.copyto(corr, 0, where=abs(dd) < np.pi)
        cum = np.cumsum(np.r_[self.turns, corr])
        us = np.r_[lu, hs[1:] + cum[1:]]
        self.turns = float(cum[-1])
        self.last = (xs[-1], ys[-1], hs[-1], ks[-1], int(segs[-1]), ss[-1], us[-1])
        return xs, ys, us, ks, segs, ss


def _chain(
    prims: list[_Primitive],
    x0: float,
    y0: float,
    h0: float,
    kinds: tuple[str, ...],
    ds: float,
    mirror: bool = False,
    chunk: int = _CHUNK,
) -> Path:
    """Sample a chain of primitives starting at pose (x0, y0, h0) and build the Path.

    The exact geometry is sampled every ds / _SUBSAMPLE [m] and resampled uniformly by
    chord length, exactly as ``Path.from_samples`` would do with the whole dense polyline,
    but ``chunk`` sub-samples at a time (two passes: the total length, then the uniform
    samples), so memory is the final path plus one chunk and the time is linear in the
    route length and the number of primitives.
    """
    prims = [p for p in prims if p.length > 0.0]
    lengths = np.array([p.length for p in prims])
    starts = np.r_[0.0, np.cumsum(lengths)]
    total = float(starts[-1])
    limits.check_path(total, ds, "route length")
    n = max(1, int(np.ceil(total * _SUBSAMPLE / ds)))
    poses = _start_poses(prims, x0, y0, h0)
    n_seg = len(kinds)
    if max(p.segment for p in prims) >= n_seg:
        raise ValueError("segment ids must index into kinds")

    def chunks() -> Iterator[tuple[FloatArray, ...]]:
        state = _Kept()
        for sub in _subsamples(prims, poses, starts, total, n, mirror, chunk):
            got = state.take(*sub)
            if got is not None:
                yield got

    length = 0.0
    count = 0
    for xs, *_, ss in chunks():
        if not (np.all(np.isfinite(xs)) and np.all(np.isfinite(ss))):
            raise UserError("route geometry is not finite (check the sizes given)")
        length = float(ss[-1])
        count += xs.size - 1
    if count < 1:
        raise UserError("a path needs at least 2 distinct points, got 1")
    s_new = _uniform_grid(length, ds)
    x_new = np.empty_like(s_new)
    y_new = np.empty_like(s_new)
    h_new = np.empty_like(s_new)
    k_new = np.empty_like(s_new)
    seg_new = np.empty(s_new.size, dtype=np.intp)
    i0 = 0
    for xs, ys, us, ks, segs, ss in chunks():
        if ss[-1] >= length:  # the last chunk takes the rest of the grid
            i1 = s_new.size
        else:
            i1 = int(np.searchsorted(s_new, ss[-1], side="left"))
        if i1 > i0:
            sv = s_new[i0:i1]
            x_new[i0:i1] = np.interp(sv, ss, xs)
            y_new[i0:i1] = np.interp(sv, ss, ys)
            h_new[i0:i1] = wrap_angle(np.interp(sv, ss, us))
            k_new[i0:i1] = np.interp(sv, ss, ks)
            src = np.clip(np.searchsorted(ss, sv, side="right") - 1, 0, ss.size - 1)
            seg_new[i0:i1] = segs[src]
        i0 = i1
    h_new = wrap_angle(h_new)
    for a in (s_new, x_new, y_new, h_new, k_new, seg_new):
        a.flags.writeable = False  # handed over to the Path without a copy
    return Path(
        s=s_new,
        x=x_new,
        y=y_new,
        heading=h_new,
        curvature=k_new,
        segment=seg_new,
        segment_kinds=kinds,
    )


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value) or value <= 0.0:
        raise UserError(f"{name} must be a positive number, got {value!r}")
    return value


def _non_negative(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value) or value < 0.0:
        raise UserError(f"{name} must be a non-negative number, got {value!r}")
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


def chain_route(
    prims: list[tuple[float, float, int]],
    kinds: tuple[str, ...],
    ds: float = 0.05,
    start: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> Path:
    """A path from straights and arcs ``(length [m], curvature [1/m], segment id)`` chained
    from the pose ``start`` (x, y [m], heading [rad]); ``kinds[id]`` names each segment.
    The same exact, chunked sampling as the row routes."""
    return _chain([_Primitive(*p) for p in prims], *start, kinds, ds)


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
        raise UserError(f"n_rows must be an integer >= 1, got {n_rows!r}")
    n_rows = int(n_rows)
    row_length = _positive("row_length", row_length)
    spacing = _positive("spacing", spacing)
    r_min = _positive("r_min", r_min)
    headland = _non_negative("headland", headland)
    lead_in = _non_negative("lead_in", lead_in)
    lead_out = _non_negative("lead_out", lead_out)
    ds = _positive("ds", ds)
    if first_turn not in ("left", "right"):
        raise UserError(f"first_turn must be 'left' or 'right', got {first_turn!r}")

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
