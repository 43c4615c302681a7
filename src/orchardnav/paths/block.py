"""Routes through a real orchard block: surveyed rows, a row order, headland turns, a geofence.

A block is a list of rows, each known by its two ends (or more points: a spline), surveyed or
taken from the planting plan. :func:`block_route` drives them in the order asked for
(:func:`row_order`: serpentine, skip-N, custom) and joins consecutive rows with the shortest
feasible headland turn of the allowed types (:data:`TURN_TYPES`):

``omega``
    forwards at the minimum radius R: the shortest Dubins path between the row end and the
    next row's start (three arcs, an Omega, when the rows are closer than 2 R; arc, straight,
    arc, a U, when farther).
``bulb``
    forwards like ``omega`` but at the widest radius (2 R, 1.75 R, ... down to R) whose turn
    fits the headland: gentler on tracks and soil, the skid-steer turning resistance falls
    with the radius.
``three-point``
    forward arc of R through 90 degrees and 1 m on, reverse straight (2 R - spacing + 2 m),
    1 m forward and an arc of R into the next row: one radius deep into the headland; two
    cusps, on straights, where the vehicle stops and changes direction.
``pivot``
    drive to the headland line, turn in place to face the next row's entry, cross, turn in
    place again: the least headland of all (a tracked vehicle's turn on the spot).
``auto``
    the quickest of omega, three-point and pivot that fits (time at 1 m/s plus
    :data:`STOP_TIME` per stop and the in-place rotations at :data:`PIVOT_RATE`).

A turn fits when it stays out of the planted block (the polygon through the row ends) and,
with a boundary polygon (fence, ditch), at least ``clearance`` inside it. The route is a
:class:`~orchardnav.paths.path.Path` with segments ``lead``, ``row`` (one per row),
``turn`` and ``reverse``; pivots are heading jumps at one sample and cusps changes of
direction (``Path.stops``), each on one sample (moved onto the corner by less than half a
sample spacing). Units: metres, radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from orchardnav import limits
from orchardnav.errors import UserError
from orchardnav.geometry.angles import wrap_angle
from orchardnav.geometry.polygon import _edge_distance, _inside, check_polygon, signed_margin
from orchardnav.paths.path import FloatArray, Path

TURN_TYPES = ("auto", "omega", "bulb", "pivot", "three-point")
STOP_TIME = 3.0  # [s] cost of one stop (decelerate, stand, accelerate) in the auto choice
PIVOT_RATE = 0.5  # [rad/s] in-place yaw rate assumed by the auto choice
_AUTO = ("omega", "three-point", "pivot")
_BLOCK_TOL = 0.05  # [m] a turn point this far inside the planted block enters it
_CHECK_STEP = 0.1  # [m] spacing of the points a turn is checked at
_CUSP_RUN = 1.0  # [m] straight before and after each cusp of a three-point turn


# ------------------------------------------------------------------------------ geometry
# ------------------------------------------------------------------------------ rows
@dataclass(frozen=True)
class Row:
    """One row: its id and its points (K >= 2, ENU metres) in planting order."""

    id: str
    xy: FloatArray

    @property
    def direction(self) -> FloatArray:
        d = self.xy[-1] - self.xy[0]
        return d / np.hypot(*d)

    def reversed(self) -> Row:
        return Row(self.id, self.xy[::-1].copy())


def prepare_rows(rows: list[Row]) -> list[Row]:
    """Rows oriented alike (as the first) and sorted across the block (left to right seen
    along the first row's direction). Refuses fewer than two rows, rows shorter than 1 m,
    rows longer than :data:`orchardnav.limits.ROW_LENGTH` and duplicate ids."""
    if len(rows) < 2:
        raise UserError(f"a block needs at least 2 rows, got {len(rows)}")
    limits.check(len(rows), limits.ROWS, "rows")
    ids = [r.id for r in rows]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise UserError(f"row id {dup[0]!r} appears more than once")
    for r in rows:
        length = float(np.sum(np.hypot(*np.diff(r.xy, axis=0).T)))
        if not np.isfinite(length) or length < 1.0:
            raise UserError(f"row {r.id}: shorter than 1 m ({length:.3f} m)")
        limits.check(length, limits.ROW_LENGTH, f"row {r.id} length")
    u0 = rows[0].direction
    out = [r if float(r.direction @ u0) >= 0.0 else r.reversed() for r in rows]
    o = out[0].xy[0]
    lateral = [float(u0[0] * (r.xy[0, 1] - o[1]) - u0[1] * (r.xy[0, 0] - o[0])) for r in out]
    order = np.argsort(lateral, kind="stable")
    return [out[i] for i in order]


def block_polygon(rows: list[Row]) -> FloatArray:
    """The planted area: row starts across the block, then the row ends back."""
    return np.array([r.xy[0] for r in rows] + [r.xy[-1] for r in reversed(rows)])


def row_order(n: int, order: str, ids: list[str] | None = None) -> list[int]:
    """Indices (into rows sorted across the block) in the order to drive them.

    ``serpentine``: 0, 1, 2, ...; ``skip-N``: every (N+1)-th row out, the ones skipped on the
    way back (several passes for N > 1; turns span N+1 rows, wide enough for a U-turn);
    ``custom:ID,ID,...``: the row ids in that order (each at most once; rows left out are
    not driven).
    """
    order = order.strip()
    if order == "serpentine":
        return list(range(n))
    if order.startswith("skip-"):
        try:
            k = int(order[5:])
        except ValueError:
            raise UserError(f"--order {order}: skip-N needs a whole number N >= 1") from None
        if k < 1 or k >= n:
            raise UserError(f"--order {order}: N must be between 1 and {n - 1} for {n} rows")
        step = k + 1
        out: list[int] = []
        for p in range(step):
            idx = list(range(p, n, step))
            out.extend(idx if p % 2 == 0 else idx[::-1])
        return out
    if order.startswith("custom:"):
        names = [s.strip() for s in order[7:].split(",") if s.strip()]
        pos = {name: i for i, name in enumerate(ids or [str(i + 1) for i in range(n)])}
        bad = [s for s in names if s not in pos]
        if bad:
            raise UserError(f"--order: unknown row id {bad[0]!r} (rows: {', '.join(pos)})")
        if len(set(names)) != len(names):
            raise UserError("--order: a row appears twice in the custom order")
        if len(names) < 2:
            raise UserError("--order: a custom order needs at least 2 rows")
        return [pos[s] for s in names]
    raise UserError(f"--order {order!r}: use serpentine, skip-N or custom:ID,ID,...")


# ------------------------------------------------------------------------------ turtle
# An op is ("S", length) straight, ("A", length, curvature) arc, ("P", heading) pivot to an
# absolute heading of motion, ("C",) cusp (the direction of travel flips).
Op = tuple


class _Turtle:
    """Walks ops from a pose and records vertices (x, y, heading of motion, curvature,
    segment). Straights record their end (and vertices just after the start and just before
    the end); arcs every ``step``. Pivots and cusps are recorded as corners (chord length,
    position, heading out, segment, heading in)."""

    def __init__(self, x: float, y: float, h: float, step: float):
        self.x, self.y, self.h = x, y, h
        self.step = step
        self.direction = 1
        self.vx: list[float] = [x]
        self.vy: list[float] = [y]
        self.vh: list[float] = [h]
        self.vk: list[float] = [0.0]
        self.vseg: list[int] = [0]
        self.seg = 0
        self.chord = 0.0
        self.corners: list[tuple[float, float, float, float, int]] = []  # s, x, y, h, seg
        self.new_segment: Any = None  # callback(kind) -> id, set by the route builder
        self.fwd_len = 0.0
        self.rev_len = 0.0
        self.pivot_angle = 0.0
        self.n_stops = 0
        self.k_max = 0.0

    def _emit(self, x: float, y: float, h: float, k: float) -> None:
        self.chord += math.hypot(x - self.vx[-1], y - self.vy[-1])
        self.vx.append(x)
        self.vy.append(y)
        self.vh.append(h)
        self.vk.append(k)
        self.vseg.append(self.seg)

    def _count(self, length: float) -> None:
        if self.direction > 0:
            self.fwd_len += length
        else:
            self.rev_len += length

    def straight(self, length: float) -> None:
        if length <= 1e-12:
            return
        c, s = math.cos(self.h), math.sin(self.h)
        eps = min(0.25 * self.step, 0.25 * length)
        # vertices just after the start and just before the end: the resampling interpolates
        # heading and curvature between vertices, and a straight has curvature 0 all along
        self._emit(self.x + eps * c, self.y + eps * s, self.h, 0.0)
        self._emit(self.x + (length - eps) * c, self.y + (length - eps) * s, self.h, 0.0)
        self.x, self.y = self.x + length * c, self.y + length * s
        self._emit(self.x, self.y, self.h, 0.0)
        self._count(length)

    def arc(self, length: float, kappa: float) -> None:
        if length <= 1e-12:
            return
        if kappa == 0.0:
            self.straight(length)
            return
        n = max(2, math.ceil(length / self.step))
        h0, x0, y0 = self.h, self.x, self.y
        for j in range(1, n + 1):
            ell = length * j / n
            h = h0 + kappa * ell
            self._emit(
                x0 + (math.sin(h) - math.sin(h0)) / kappa,
                y0 - (math.cos(h) - math.cos(h0)) / kappa,
                h,
                kappa,
            )
        self.x, self.y, self.h = self.vx[-1], self.vy[-1], h0 + kappa * length
        self._count(length)
        self.k_max = max(self.k_max, abs(kappa))

    def polyline(self, xs: FloatArray, ys: FloatArray, hs: FloatArray, ks: FloatArray) -> None:
        """Dense samples of a spline row (the first coincides with the current pose)."""
        for x, y, h, k in zip(xs[1:], ys[1:], hs[1:], ks[1:], strict=True):
            self._emit(float(x), float(y), float(h), float(k))
        self._count(float(np.sum(np.hypot(np.diff(xs), np.diff(ys)))))
        self.x, self.y, self.h = float(xs[-1]), float(ys[-1]), float(hs[-1])
        self.k_max = max(self.k_max, float(np.max(np.abs(ks))))

    def _corner(self, h_new: float, kind: str | None) -> None:
        h_in = self.h
        self.h = h_new
        if kind is not None and self.new_segment is not None:
            self.seg = self.new_segment(kind)
        self.vh[-1] = h_new
        self.vseg[-1] = self.seg
        self.corners.append((self.chord, self.x, self.y, h_new, self.seg, h_in))
        self.n_stops += 1

    def pivot(self, heading: float) -> None:
        d = float(wrap_angle(heading - self.h))
        if abs(d) < 1e-9:
            return
        self.pivot_angle += abs(d)
        self._corner(self.h + d, None)

    def cusp(self, kind: str | None = None) -> None:
        self.direction = -self.direction
        self._corner(self.h + math.pi, kind)

    def run(self, ops: list[Op], kinds: tuple[str, str] | None = None) -> None:
        """Apply ops; with ``kinds`` (forward kind, reverse kind) a cusp starts a segment."""
        for op in ops:
            if op[0] == "S":
                self.straight(op[1])
            elif op[0] == "A":
                self.arc(op[1], op[2])
            elif op[0] == "P":
                self.pivot(op[1])
            elif op[0] == "C":
                k = None
                if kinds is not None:
                    k = kinds[1] if self.direction > 0 else kinds[0]
                self.cusp(k)

    def time(self, speed: float = 1.0) -> float:
        """Driving time [s] of what was walked (the auto choice's cost)."""
        return (
            (self.fwd_len + self.rev_len) / speed
            + self.n_stops * STOP_TIME
            + self.pivot_angle / PIVOT_RATE
        )


def _trace(ops: list[Op], pose: tuple[float, float, float]) -> _Turtle:
    t = _Turtle(*pose, step=_CHECK_STEP)
    t.run(ops)
    return t


# ------------------------------------------------------------------------------ Dubins
def _mod2pi(a: float) -> float:
    return a % (2.0 * math.pi)


def dubins_words(
    start: tuple[float, float, float], goal: tuple[float, float, float], r: float
) -> list[tuple[str, list[Op]]]:
    """The valid Dubins paths (forward, radius r [m]) from ``start`` to ``goal`` poses
    (x, y, heading): one (word, ops) per word of LSL, RSR, LSR, RSL, RLR, LRL that exists
    and ends at the goal (checked to 1 mm)."""
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    D = math.hypot(dx, dy) / r
    th = math.atan2(dy, dx) if D > 1e-12 else 0.0
    a, b = _mod2pi(start[2] - th), _mod2pi(goal[2] - th)
    sa, sb, ca, cb = math.sin(a), math.sin(b), math.cos(a), math.cos(b)
    cab = math.cos(a - b)
    out: list[tuple[str, tuple[float, float, float]]] = []
    p2 = 2 + D * D - 2 * cab + 2 * D * (sa - sb)
    if p2 >= 0:
        tmp = math.atan2(cb - ca, D + sa - sb)
        out.append(("LSL", (_mod2pi(-a + tmp), math.sqrt(p2), _mod2pi(b - tmp))))
    p2 = 2 + D * D - 2 * cab + 2 * D * (sb - sa)
    if p2 >= 0:
        tmp = math.atan2(ca - cb, D - sa + sb)
        out.append(("RSR", (_mod2pi(a - tmp), math.sqrt(p2), _mod2pi(-b + tmp))))
    p2 = -2 + D * D + 2 * cab + 2 * D * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        tmp = math.atan2(-ca - cb, D + sa + sb) - math.atan2(-2.0, p)
        out.append(("LSR", (_mod2pi(-a + tmp), p, _mod2pi(-b + tmp))))
    p2 = -2 + D * D + 2 * cab - 2 * D * (sa + sb)
    if p2 >= 0:
        p = math.sqrt(p2)
        tmp = math.atan2(ca + cb, D - sa - sb) - math.atan2(2.0, p)
        out.append(("RSL", (_mod2pi(a - tmp), p, _mod2pi(b - tmp))))
    c = (6 - D * D + 2 * cab + 2 * D * (sa - sb)) / 8
    if abs(c) <= 1:
        p = _mod2pi(2 * math.pi - math.acos(c))
        t = _mod2pi(a - math.atan2(ca - cb, D - sa + sb) + p / 2)
        out.append(("RLR", (t, p, _mod2pi(a - b - t + p))))
    c = (6 - D * D + 2 * cab + 2 * D * (sb - sa)) / 8
    if abs(c) <= 1:
        p = _mod2pi(2 * math.pi - math.acos(c))
        t = _mod2pi(-a - math.atan2(ca - cb, D + sa - sb) + p / 2)
        out.append(("LRL", (t, p, _mod2pi(b - a - t + p))))
    res = []
    for word, params in out:
        ops: list[Op] = []
        for ch, v in zip(word, params, strict=True):
            if ch == "S":
                ops.append(("S", v * r))
            else:
                ops.append(("A", v * r, (1.0 if ch == "L" else -1.0) / r))
        end = _trace(ops, start)
        if (
            math.hypot(end.x - goal[0], end.y - goal[1]) < 1e-3
            and abs(float(wrap_angle(end.h - goal[2]))) < 1e-3
        ):
            res.append((word, ops))
    return res


# ------------------------------------------------------------------------------ turns
@dataclass
class TurnOption:
    """One candidate headland turn and whether it fits."""

    type: str  # omega, bulb, pivot, three-point
    shape: str  # e.g. "omega (RLR)", "u (LSL)", "pivot", "three-point"
    ops: list[Op]
    length: float  # [m] driven (forwards + backwards)
    reverse: float  # [m] driven backwards
    time: float  # [s] the auto choice's cost
    radius: float  # [m] tightest radius (inf for pivots/straights)
    stops: int
    margin: float  # [m] smallest distance to the boundary (inf without one; < 0 outside)
    block: float  # [m] deepest point inside the planted block (0: none)
    fits: bool
    reason: str = ""


@dataclass
class Turn:
    """The turn between two consecutive rows of the route."""

    index: int  # 1-based
    from_row: str
    to_row: str
    side: str  # "end" or "start" headland of the rows as planted
    spacing: float  # [m] distance between the two rows at the headland
    chosen: TurnOption
    options: dict[str, TurnOption] = field(default_factory=dict)

    def line(self) -> str:
        """The turn's report line: where (:meth:`place`), then what (:meth:`what`)."""
        return f"{self.place()}: {self.what()}"

    def place(self) -> str:
        """``turn   1: row A -> row B (end headland, 3.60 m apart)``."""
        return (
            f"turn {self.index:>3}: row {self.from_row} -> row {self.to_row} ({self.side} "
            f"headland, {self.spacing:.2f} m apart)"
        )

    def what(self) -> str:
        """The chosen turn: type, shape, length, reverse, stops, radius, clearance [m]."""
        c = self.chosen
        rad = "in place" if not math.isfinite(c.radius) else f"R {c.radius:.2f} m"
        mg = "" if not math.isfinite(c.margin) else f", clearance {c.margin:.2f} m"
        ok = "" if c.fits else f"  DOES NOT FIT: {c.reason}"
        return (
            f"{c.type} [{c.shape}] {c.length:.2f} m"
            f"{f', {c.reverse:.2f} m reverse' if c.reverse > 0 else ''}, {c.stops} stop(s), "
            f"{rad}{mg}{ok}"
        )


def _check(
    opt_ops: list[Op],
    pose: tuple[float, float, float],
    block: FloatArray,
    boundary: FloatArray | None,
    clearance: float,
) -> tuple[_Turtle, float, float, str]:
    t = _trace(opt_ops, pose)
    px, py = np.array(t.vx), np.array(t.vy)
    inside = _inside(px, py, block)
    depth = np.where(inside, _edge_distance(px, py, block), 0.0)
    deep = float(depth.max()) if depth.size else 0.0
    reason = ""
    margin = math.inf
    if boundary is not None:
        m = signed_margin(px, py, boundary)
        i = int(np.argmin(m))
        margin = float(m[i])
        if margin < 0:
            reason = (
                f"leaves the boundary by {-margin:.2f} m at ({px[i]:.1f}, {py[i]:.1f}) "
                f"(clearance {clearance:g} m asked)"
            )
        elif margin < clearance:
            reason = (
                f"comes within {margin:.2f} m of the boundary at ({px[i]:.1f}, {py[i]:.1f}), "
                f"clearance {clearance:g} m asked"
            )
    if not reason and deep > _BLOCK_TOL:
        reason = f"cuts {deep:.2f} m into the planted block (between the rows)"
    return t, margin, deep, reason


def _option(
    typ: str,
    shape: str,
    ops: list[Op],
    pose: tuple[float, float, float],
    block: FloatArray,
    boundary: FloatArray | None,
    clearance: float,
    radius: float,
) -> TurnOption:
    t, margin, deep, reason = _check(ops, pose, block, boundary, clearance)
    return TurnOption(
        typ,
        shape,
        ops,
        t.fwd_len + t.rev_len,
        t.rev_len,
        t.time(),
        1.0 / t.k_max if t.k_max > 0 else math.inf,
        t.n_stops,
        margin,
        deep,
        not reason,
        reason,
    )


def _depths(a: tuple, b: tuple, ext: float) -> tuple[float, float, FloatArray]:
    """Straights a, b [m] that bring both turn ends to one headland line ``ext`` beyond
    the deeper of the two row ends; n the outward headland normal."""
    ua = np.array([math.cos(a[2]), math.sin(a[2])])
    ub = np.array([math.cos(b[2]), math.sin(b[2])])
    n = ua - ub
    n = n / np.hypot(*n)
    da, db = float(n @ a[:2]), float(n @ b[:2])
    d_star = max(da, db) + ext
    return (d_star - da) / float(ua @ n), (d_star - db) / float(-ub @ n), n


def _shift(pose: tuple, dist: float) -> tuple[float, float, float]:
    return (pose[0] + dist * math.cos(pose[2]), pose[1] + dist * math.sin(pose[2]), pose[2])


def _forward_options(
    typ: str, a: tuple, b: tuple, r: float, ext: float, ctx: tuple
) -> list[TurnOption]:
    """Dubins turns at radius r, starting at the row end or at the headland line of the
    deeper row end, pushed out by 0-3 m until one fits (a row end in between may stick
    out); all candidates of the first plan that fits (else of all plans)."""
    out: list[TurnOption] = []
    ea, eb, _ = _depths(a, b, ext)
    for extra in (0.0, 0.5, 1.0, 1.5, 2.0, 3.0):
        for sa, sb in ((ext + extra, ext + extra), (ea + extra, eb + extra)):
            p0, p1 = _shift(a, sa), _shift(b, -sb)
            for word, ops in dubins_words(p0, p1, r):
                total = sum(abs(o[2]) * o[1] for o in ops if o[0] == "A")
                if total > 2.0 * math.pi + 1e-6:
                    continue  # loops of more than a full turn
                shape = ("omega" if word in ("RLR", "LRL") else "u") + f" ({word}, R {r:g} m)"
                full = [("S", sa), *ops, ("S", sb)]
                out.append(_option(typ, shape, full, a, *ctx, radius=r))
        if any(o.fits for o in out):
            break
    return out


def _pivot_option(a: tuple, b: tuple, ext: float, ctx: tuple) -> TurnOption:
    """Pivot turns: straight out, turn in place, cross, turn in place, straight in. The
    crossing runs along the headland (row end to row end, pushed out by 0-3 m when a row
    end in between sticks out) or square to the rows at the deeper end; the shortest
    that fits."""
    ea, eb, _ = _depths(a, b, ext)
    plans = [(ext + d, ext + d) for d in (0.0, 0.25, 0.5, 1.0, 1.5, 2.0, 3.0)] + [(ea, eb)]
    opts = []
    for sa, sb in plans:
        p1 = _shift(a, sa)
        p2 = _shift(b, -sb)
        cross = math.hypot(p2[0] - p1[0], p2[1] - p1[1])
        h = math.atan2(p2[1] - p1[1], p2[0] - p1[0])
        ops = [("S", sa), ("P", h), ("S", cross), ("P", b[2]), ("S", sb)]
        o = _option("pivot", "pivot", ops, a, *ctx, radius=math.inf)
        opts.append(o)
        if o.fits:
            break
    return _best(opts)


def _three_point_option(a: tuple, b: tuple, r: float, ext: float, ctx: tuple) -> TurnOption:
    ua = np.array([math.cos(a[2]), math.sin(a[2])])
    rel = np.array(b[:2]) - np.array(a[:2])
    sig = 1.0 if ua[0] * rel[1] - ua[1] * rel[0] >= 0 else -1.0
    total = _mod2pi(sig * (b[2] - a[2]))
    th2 = total - 0.5 * math.pi
    arc1 = [("A", 0.5 * math.pi * r, sig / r)]
    arc2 = [("A", max(th2, 0.0) * r, sig / r)]
    e0 = _trace(arc1 + arc2, _shift(a, ext))
    h1 = a[2] + sig * 0.5 * math.pi
    u1 = np.array([math.cos(h1), math.sin(h1)])
    ub = np.array([math.cos(b[2]), math.sin(b[2])])
    rhs = np.array(b[:2]) - np.array([e0.x, e0.y])
    try:  # b = ext: solve for the extension a_x and the straight ell
        ax, ell = np.linalg.solve(np.column_stack([ua, u1]), rhs - ext * ub)
        bx = ext
        if ax < 0:
            ell, bx = np.linalg.solve(np.column_stack([u1, ub]), rhs)
            ax = 0.0
    except np.linalg.LinAlgError:
        ax, ell, bx = 0.0, 0.0, -1.0
    ops: list[Op] = [("S", ext + float(ax)), *arc1]
    if ell < 0:  # stop and start on straights: a cusp at the end of an arc is hard to hit
        c = _CUSP_RUN
        ops += [("S", c), ("C",), ("S", 2.0 * c - float(ell)), ("C",), ("S", c)]
        shape = "three-point"
    else:
        ops += [("S", float(ell))]
        shape = "u (no reverse needed)"
    ops += [*arc2, ("S", float(bx))]
    opt = _option("three-point", shape, ops, a, *ctx, radius=r)
    if bx < -1e-6 or th2 < 0:
        opt.fits, opt.reason = False, "no three-point turn joins these rows"
    return opt


def _best(options: list[TurnOption], key: str = "length") -> TurnOption:
    ok = [o for o in options if o.fits]
    if ok:
        return min(ok, key=lambda o: getattr(o, key))
    # none fits: the least bad one (largest boundary margin, then shallowest block entry)
    return max(options, key=lambda o: (min(o.margin, 1e9), -o.block, -o.length))


def plan_turn(
    typ: str, a: tuple, b: tuple, r_min: float, headland: float, ctx: tuple
) -> TurnOption:
    """The shortest fitting turn of type ``typ`` from pose a (row end) to pose b (the next
    row's start); the least bad one (``fits`` False, with the reason) when none fits."""
    if typ == "omega":
        opts = _forward_options("omega", a, b, r_min, headland, ctx)
        if not opts:
            return _option("omega", "none", [], a, *ctx, radius=r_min)
        return _best(opts)
    if typ == "bulb":
        last: list[TurnOption] = []
        for f in (2.0, 1.75, 1.5, 1.25, 1.0):
            opts = _forward_options("bulb", a, b, f * r_min, headland, ctx)
            for o in opts:
                o.type = "bulb"
            if any(o.fits for o in opts):
                return _best(opts)
            last = opts or last
        return _best(last)
    if typ == "pivot":
        return _pivot_option(a, b, headland, ctx)
    if typ == "three-point":
        return _three_point_option(a, b, r_min, headland, ctx)
    raise UserError(f"--turn {typ!r}: use one of {', '.join(TURN_TYPES)}")


# ------------------------------------------------------------------------------ the route
@dataclass
class BlockRoute:
    """A route through a block and what it is made of."""

    path: Path
    rows: list[Row]  # as driven (oriented in the direction of travel)
    turns: list[Turn]
    segment_rows: dict[int, str]  # segment id -> row id of the "row" segments
    segment_turns: dict[int, int]  # segment id -> turn index of the turn/reverse segments
    boundary: FloatArray | None
    clearance: float
    r_min: float
    order: str
    turn_type: str
    notes: list[str] = field(default_factory=list)

    @property
    def misfits(self) -> list[Turn]:
        return [t for t in self.turns if not t.chosen.fits]

    def report_lines(self) -> list[str]:
        """The report: length, turn count and types, tightest radius, headland clearance,
        then one line per turn."""
        p = self.path
        kinds: dict[str, int] = {}
        for t in self.turns:
            kinds[t.chosen.type] = kinds.get(t.chosen.type, 0) + 1
        radii = [t.chosen.radius for t in self.turns if math.isfinite(t.chosen.radius)]
        margins = [t.chosen.margin for t in self.turns if math.isfinite(t.chosen.margin)]
        row_len = sum(float(np.sum(np.hypot(*np.diff(r.xy, axis=0).T))) for r in self.rows)
        st = p.stops
        lines = [
            f"block: {len(self.rows)} rows ({row_len:.1f} m of rows), order "
            f"{self.order}, --turn {self.turn_type}, R_min {self.r_min:g} m",
            f"length {p.length:.2f} m, {len(self.turns)} turns ("
            + ", ".join(f"{v} {k}" for k, v in kinds.items())
            + f"), {int(np.sum(st.pivot))} pivot(s), {int(np.sum(~st.pivot))} cusp(s), "
            f"{sum(t.chosen.reverse for t in self.turns):.1f} m reverse",
            "tightest turn radius "
            + (f"{min(radii):.3f} m" if radii else "- (no arcs)")
            + (
                f", headland clearance {min(margins):.2f} m (asked {self.clearance:g} m)"
                if margins
                else ", no boundary"
            ),
        ]
        lines += self.notes
        lines += [t.line() for t in self.turns]
        return lines

    def report_text(self, width: int = 80) -> str:
        """:meth:`report_lines` for a terminal ``width`` columns wide [characters]: each
        line wrapped at word boundaries, a turn's on two or more (where, then what)."""
        import textwrap

        def wrapped(text: str) -> list[str]:
            return textwrap.wrap(
                text, width, subsequent_indent="    ", break_long_words=False,
                break_on_hyphens=False,
            )  # fmt: skip

        lines = self.report_lines()
        out = [w for ln in lines[: len(lines) - len(self.turns)] for w in wrapped(ln)]
        for t in self.turns:
            one = t.line()
            out += (
                [one]
                if len(one) <= width
                else wrapped(t.place() + ":") + wrapped("    " + t.what())
            )
        return "\n".join(out)


class _Builder:
    """Walks the whole route once at the final resolution and keeps segment bookkeeping."""

    def __init__(self, pose: tuple[float, float, float], ds: float):
        self.t = _Turtle(*pose, step=0.25 * ds)
        self.kinds: list[str] = []
        self.t.new_segment = self.new
        self.ds = ds

    def new(self, kind: str) -> int:
        """Start a segment of ``kind`` at the current point (the last vertex is its first)."""
        self.kinds.append(kind)
        self.t.seg = len(self.kinds) - 1
        self.t.vseg[-1] = self.t.seg
        return self.t.seg

    def path(self, geofence: FloatArray | None) -> Path:
        t = self.t
        x, y = np.array(t.vx), np.array(t.vy)
        path = Path.from_samples(
            x, y, np.array(t.vh), np.array(t.vk), np.array(t.vseg), tuple(self.kinds), self.ds
        )
        if not t.corners:
            return Path(
                path.s, path.x, path.y, path.heading, path.curvature, path.segment,
                path.segment_kinds, geofence,
            )  # fmt: skip
        xs, ys, hs = path.x.copy(), path.y.copy(), path.heading.copy()
        seg = path.segment.copy()
        # each stop on the sample nearest to it (moved by < ds/2 onto the corner), the
        # sample before it with the heading of arrival: the heading jumps at one sample
        for s_c, cx, cy, ch, cseg, h_in in t.corners:
            k = min(max(round(s_c / path.ds), 1), len(path) - 1)
            xs[k], ys[k], hs[k], seg[k] = cx, cy, float(wrap_angle(ch)), cseg
            hs[k - 1] = float(wrap_angle(h_in))
        return Path(
            path.s, xs, ys, wrap_angle(hs), path.curvature, seg, path.segment_kinds, geofence
        )


def block_route(
    rows: list[Row],
    order: str = "serpentine",
    turn: str = "auto",
    r_min: float = 2.5,
    boundary: FloatArray | None = None,
    clearance: float = 0.5,
    headland: float = 0.0,
    lead_in: float = 5.0,
    lead_out: float = 5.0,
    ds: float = 0.05,
) -> BlockRoute:
    """The route through ``rows`` (ENU metres) in ``order`` with headland turns of type
    ``turn`` (:data:`TURN_TYPES`).

    ``r_min`` [m] minimum turning radius; ``boundary`` (K, 2) ENU polygon of the headland
    (fence, ditch) that every turn must stay ``clearance`` [m] inside; ``headland`` [m]
    straight beyond the deeper row end before a turn starts; ``lead_in`` / ``lead_out`` [m]
    straights before the first and after the last row; ``ds`` [m] sample spacing. A turn
    that does not fit is still built (its least bad candidate) and reported in
    :attr:`BlockRoute.misfits`. Raises :class:`UserError` for bad arguments.
    """
    for name, v, lo in (("--r-min", r_min, 0.0), ("--ds", ds, 0.0)):
        if not (math.isfinite(v) and v > lo):
            raise UserError(f"{name} must be a positive number, got {v}")
    for name, v in (
        ("--clearance", clearance),
        ("--headland", headland),
        ("--lead-in", lead_in),
        ("--lead-out", lead_out),
    ):
        if not (math.isfinite(v) and v >= 0):
            raise UserError(f"{name} must be a non-negative number of metres, got {v}")
    if turn not in TURN_TYPES:
        raise UserError(f"--turn {turn!r}: use one of {', '.join(TURN_TYPES)}")
    rows = prepare_rows(rows)
    block = block_polygon(rows)
    if boundary is not None:
        boundary = check_polygon(boundary, "boundary")
        outside = ~_inside(block[:, 0], block[:, 1], boundary)
        if np.any(outside):
            raise UserError("boundary: the row ends are not all inside the boundary polygon")
    seq = row_order(len(rows), order, [r.id for r in rows])
    driven = [rows[i] if j % 2 == 0 else rows[i].reversed() for j, i in enumerate(seq)]
    total = sum(float(np.sum(np.hypot(*np.diff(r.xy, axis=0).T))) for r in driven)
    limits.check_path(total + lead_in + lead_out, ds, "route length (rows)")
    ctx = (block, boundary, clearance)

    # plan the turns
    turns: list[Turn] = []
    splines: dict[int, Path] = {}

    def ends(j: int) -> tuple[tuple, tuple]:
        r = driven[j]
        if r.xy.shape[0] == 2:
            d = r.direction
            h = math.atan2(d[1], d[0])
            return (*r.xy[0], h), (*r.xy[-1], h)
        if j not in splines:
            splines[j] = Path.from_waypoints(r.xy, ds=0.25 * ds)
        sp = splines[j]
        return (sp.x[0], sp.y[0], sp.heading[0]), (sp.x[-1], sp.y[-1], sp.heading[-1])

    for j in range(len(driven) - 1):
        a, b = ends(j)[1], ends(j + 1)[0]
        types = _AUTO if turn == "auto" else (turn,)
        opts = {ty: plan_turn(ty, a, b, r_min, headland, ctx) for ty in types}
        chosen = _best(list(opts.values()), "time") if turn == "auto" else opts[turn]
        side = "end" if j % 2 == 0 else "start"
        turns.append(
            Turn(
                j + 1, driven[j].id, driven[j + 1].id, side,
                float(math.hypot(b[0] - a[0], b[1] - a[1])), chosen, opts,
            )
        )  # fmt: skip

    # entry and exit legs: shortened to stay ``clearance`` inside the boundary
    s0, _ = ends(0)
    e1 = ends(len(driven) - 1)[1]
    notes: list[str] = []
    if boundary is not None:
        asked = (lead_in, lead_out)
        lead_in = _fit_lead((s0[0], s0[1], s0[2] + math.pi), lead_in, boundary, clearance)
        lead_out = _fit_lead(e1, lead_out, boundary, clearance)
        for name, a, got in (("lead-in", asked[0], lead_in), ("lead-out", asked[1], lead_out)):
            if got < a - 1e-9:
                notes.append(
                    f"{name} shortened from {a:g} m to {got:.2f} m to stay {clearance:g} m "
                    "inside the boundary"
                )

    # walk the route at the final resolution
    start = (s0[0] - lead_in * math.cos(s0[2]), s0[1] - lead_in * math.sin(s0[2]), s0[2])
    bld = _Builder(start, ds)
    seg_rows: dict[int, str] = {}
    seg_turns: dict[int, int] = {}
    if lead_in > 0:
        bld.new("lead")
        bld.t.straight(lead_in)
    for j, r in enumerate(driven):
        sid = bld.new("row")
        seg_rows[sid] = r.id
        if j in splines:
            sp = splines[j]
            bld.t.polyline(sp.x, sp.y, sp.heading, sp.curvature)
        else:
            e = ends(j)[1]
            bld.t.straight(math.hypot(e[0] - bld.t.x, e[1] - bld.t.y))
        if j < len(turns):
            seg_turns[bld.new("turn")] = j + 1
            before = len(bld.kinds)
            bld.t.run(turns[j].chosen.ops, kinds=("turn", "reverse"))
            for sid2 in range(before, len(bld.kinds)):
                seg_turns[sid2] = j + 1
            # land exactly on the next row's start (turn geometry is exact to < 1 mm)
            nxt = ends(j + 1)[0]
            bld.t.x, bld.t.y, bld.t.h = nxt[0], nxt[1], nxt[2]
    if lead_out > 0:
        bld.new("lead")
        bld.t.straight(lead_out)
    path = bld.path(boundary)
    return BlockRoute(
        path, driven, turns, seg_rows, seg_turns, boundary, clearance, r_min, order, turn, notes
    )


def _fit_lead(pose: tuple, length: float, boundary: FloatArray, clearance: float) -> float:
    """The longest straight up to ``length`` [m] from ``pose`` that stays ``clearance``
    [m] inside ``boundary`` (checked every 5 cm)."""
    if length <= 0:
        return 0.0
    d = np.linspace(0.0, length, max(2, math.ceil(length / 0.05) + 1))
    m = signed_margin(pose[0] + d * math.cos(pose[2]), pose[1] + d * math.sin(pose[2]), boundary)
    bad = np.flatnonzero(m < clearance)
    if bad.size == 0:
        return float(length)
    return float(d[max(int(bad[0]) - 1, 0)])


# ------------------------------------------------------------------------------ synthetic
def synthetic_block(
    n_rows: int = 30,
    spacing: float = 3.5,
    length: tuple[float, float] = (80.0, 120.0),
    fan_deg: float = 2.0,
    margin: float = 6.0,
    side_margin: float = 6.0,
    seed: int | None = None,
) -> tuple[list[Row], FloatArray]:
    """A test block: rows starting on a straight line ``spacing`` [m] apart, their
    directions fanning out over ``fan_deg`` [deg] across the block (rows off parallel),
    lengths from ``length[0]`` to ``length[1]`` [m] across the block (plus up to 2 m of
    random variation with ``seed``), and a boundary: at each headland a fence ``margin`` [m]
    beyond the row end that sticks out most (straight, along the line through the ends),
    ``side_margin`` [m] beside the outer rows. ENU metres."""
    rng = None if seed is None else np.random.default_rng(seed)
    rows = []
    starts, ends = [], []
    for i in range(n_rows):
        f = i / max(n_rows - 1, 1)
        h = math.radians(fan_deg) * (f - 0.5)
        ell = length[0] + (length[1] - length[0]) * f
        if rng is not None:
            ell += float(rng.uniform(-2.0, 2.0))
        p0 = np.array([0.0, i * spacing])
        p1 = p0 + ell * np.array([math.cos(h), math.sin(h)])
        rows.append(Row(str(i + 1), np.array([p0, p1])))
        starts.append(p0)
        ends.append(p1)

    # boundary: a straight fence ``margin`` beyond the row end that sticks out most (the
    # line fitted through the ends, moved out), the start line likewise
    def fence(pts: list[FloatArray], sign: float) -> list[FloatArray]:
        a = np.array(pts)
        fit = np.polyfit(a[:, 1], a[:, 0], 1)  # x = f(y): the rows run along x
        depth = sign * (a[:, 0] - np.polyval(fit, a[:, 1]))
        out = depth.max() - depth + margin
        return [
            p + sign * o * rows[i].direction for i, (p, o) in enumerate(zip(pts, out, strict=True))
        ]

    lo = fence(starts, -1.0)
    hi = fence(ends, 1.0)
    side = np.array([0.0, side_margin])
    poly = [lo[0] - side, *lo[1:-1], lo[-1] + side, hi[-1] + side, *hi[-2:0:-1], hi[0] - side]
    return rows, np.array(poly)


__all__ = [
    "TURN_TYPES",
    "BlockRoute",
    "Row",
    "Turn",
    "TurnOption",
    "block_polygon",
    "block_route",
    "check_polygon",
    "dubins_words",
    "plan_turn",
    "prepare_rows",
    "row_order",
    "signed_margin",
    "synthetic_block",
]
