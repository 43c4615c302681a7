"""A drive over a coverage plan, pass by pass: the drive is cut into passes, each pass is
matched to the strip it drives, and its epochs are evaluated against that strip.

1. **Direction of travel** of every epoch with a fix: the receiver heading when the log
   has one, else its course over ground, else the track direction (from the position
   ``track_metres / 2`` back along the track to the one ``track_metres / 2`` ahead).
   The lever-arm correction (antenna -> reference point) uses the heading, else this
   direction.
2. **Passes** (:func:`find_passes`), straight runs between turns. In time order, a pass
   grows while each epoch's direction is within ``max_angle`` of the pass's mean
   direction and its step from the pass's last epoch moves at most :data:`JUMP_M`
   across it. The pass ends where the epochs stay off for :data:`SETTLE_M` of track (a
   shorter excursion, e.g. a heading glitch, stays inside the pass) and counts when it
   spans at least ``min_pass`` metres along its direction. Epochs without a fix neither
   end nor join a pass.
3. **Candidates**: strip k is a candidate of pass p when it is parallel to p (within
   ``max_angle``, either way), p overlaps it along the strip by at least half the
   shorter of the two, and the median |lateral offset| of p's epochs between the
   strip's ends -- the pass's *cost* on k -- is at most ``max_offset`` (default: the
   strip spacing).
4. **Matching** (:func:`match_passes`), the plan's rule that every strip is driven
   once: a one-to-one assignment (each strip at most one pass, each pass at most one
   strip) of least total cost, where leaving a pass unmatched costs ``max_offset``
   (``scipy.optimize.linear_sum_assignment``). So a pass 0.6 spacings off its strip
   keeps it when the neighbour it is nearer to has a pass of its own: 0.6 + 0 beats
   0.4 + 1.0. A pass the assignment leaves over (a strip driven twice, a pass split by
   a gap) then goes to its cheapest candidate.
5. **Epochs**: those of a matched pass between its strip's ends and within
   ``max_angle`` of the strip's direction of travel belong to the strip; all other
   epochs with a fix are ``headland`` (turns, transfers). Epochs of an excluded strip
   are ``excluded_strip``, those within ``trim`` metres of either end of their strip
   ``trimmed``, those without a fix ``no_fix``. All are counted.
6. **Ambiguity**: a matched pass is flagged when more than half of its epochs between
   its strip's ends lie nearer another parallel strip (between that strip's ends) than
   its own -- a drive more than half a spacing off, or a match to check on the plot.

Errors of a used epoch, against the strip as driven (its direction, or the reverse when
the pass drives it end -> start): e_y the signed lateral offset, positive to the left of
the direction of travel [m]; e_theta = wrap(heading - travel direction of the strip)
[rad] where the log has a heading.

Limits: the one-to-one rule tells a large offset from a drive of the neighbour only
when the neighbour is driven too. A pass off towards a strip that has no pass of its own
(a partial log, a skipped strip) goes to that strip, and so does a whole drive shifted
by more than half the spacing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from orchardnav._types import Array, IndexArray
from orchardnav.errors import UserError
from orchardnav.evaluation.drive import DriveErrors, _finite, _stats, overall_epochs
from orchardnav.geometry.angles import wrap_angle
from orchardnav.io.plan_io import StripPlan, plan_spacing
from orchardnav.io.record import GnssLog

STRIP_REASONS = ("no_fix", "headland", "excluded_strip", "trimmed")
DEFAULT_MAX_ANGLE_DEG = 20.0
DEFAULT_TRACK_METRES = 2.0
#: Shortest pass [m] along its direction.
DEFAULT_MIN_PASS_M = 3.0
#: Track [m] an excursion from a pass's direction may last before the pass ends.
SETTLE_M = 1.0
#: Largest step [m] across a pass's direction between two of its epochs (a gap to
#: another strip ends the pass).
JUMP_M = 0.5


@dataclass(frozen=True)
class Pass:
    """One straight run of a drive and its match.

    ``index``: the epochs (log indices, time order); ``yaw`` the mean direction of travel
    [rad, ENU]; ``length`` its extent along ``yaw`` [m]; ``number`` 1, 2, ... in drive
    order. After matching: ``strip`` (plan index, -1 none), ``offset`` the median
    |lateral offset| to it [m], ``closer_share`` the share of its epochs on the strip
    that lie nearer another strip, ``closer_to`` the strip most of those are nearer (-1
    none)."""

    number: int
    index: IndexArray
    yaw: float
    length: float
    strip: int = -1
    offset: float = math.nan
    closer_share: float = 0.0
    closer_to: int = -1

    @property
    def ambiguous(self) -> bool:
        """Nearer another strip than its own for more than half its epochs on the strip."""
        return self.strip >= 0 and self.closer_share > 0.5


@dataclass(frozen=True)
class PlanMatch:
    """The passes of a drive with their strips, and the settings used (JSON-safe)."""

    passes: list[Pass]
    settings: dict[str, Any]


def track_direction(x: Array, y: Array, metres: float = DEFAULT_TRACK_METRES) -> Array:
    """ENU yaw [rad] of the track at each epoch: from the position ``metres / 2`` back
    along the track to the one ``metres / 2`` ahead (NaN within ``metres / 2`` of the
    track's ends and at non-finite positions)."""
    out = np.full(x.size, np.nan)
    good = np.flatnonzero(np.isfinite(x) & np.isfinite(y))
    if good.size < 2:
        return out
    gx, gy = x[good], y[good]
    d = np.r_[0.0, np.cumsum(np.hypot(np.diff(gx), np.diff(gy)))]
    half = 0.5 * metres
    back = np.searchsorted(d, d - half, side="right") - 1  # last point >= half back
    ahead = np.searchsorted(d, d + half, side="left")  # first point >= half ahead
    ok = (back >= 0) & (ahead < d.size)
    b, a = np.clip(back, 0, None), np.clip(ahead, None, d.size - 1)
    out[good[ok]] = np.arctan2(gy[a] - gy[b], gx[a] - gx[b])[ok]
    return out


def _grow(
    x: list[float], y: list[float], yaw: list[float], cum: list[float], start: int, tol: float
) -> tuple[list[int], float, int]:
    """Positions of the run that starts at ``start`` (module docstring, step 2), its mean
    direction [rad] (of the epochs within ``tol`` of it) and where the next run starts."""
    members, off = [start], []
    cs, sn = math.cos(yaw[start]), math.sin(yaw[start])
    last = start
    for j in range(start + 1, len(x)):
        mean = math.atan2(sn, cs)
        across = abs(-(x[j] - x[last]) * math.sin(mean) + (y[j] - y[last]) * math.cos(mean))
        dev = abs((yaw[j] - mean + math.pi) % (2.0 * math.pi) - math.pi)
        if dev <= tol and across <= JUMP_M:
            members += off
            members.append(j)
            off = []
            cs, sn, last = cs + math.cos(yaw[j]), sn + math.sin(yaw[j]), j
        else:
            off.append(j)
            if cum[j] - cum[last] >= SETTLE_M:
                return members, math.atan2(sn, cs), off[0]
    return members, math.atan2(sn, cs), off[0] if off else len(x)


def find_passes(
    x: Array,
    y: Array,
    direction: Array,
    max_angle: float,
    min_length: float = DEFAULT_MIN_PASS_M,
) -> list[Pass]:
    """The passes of a drive (module docstring, step 2): positions ``x``, ``y`` [m] and
    ``direction`` [rad] per epoch (NaN: no fix or no direction), ``max_angle`` [rad],
    ``min_length`` [m]."""
    idx = np.flatnonzero(np.isfinite(x) & np.isfinite(y) & np.isfinite(direction))
    gx, gy, gd = x[idx], y[idx], direction[idx]
    cum = np.r_[0.0, np.cumsum(np.hypot(np.diff(gx), np.diff(gy)))].tolist()
    lx, ly, ld = gx.tolist(), gy.tolist(), gd.tolist()
    passes: list[Pass] = []
    start = 0
    while start < idx.size:
        members, yaw, start = _grow(lx, ly, ld, cum, start, max_angle)
        m = np.array(members)
        along = gx[m] * math.cos(yaw) + gy[m] * math.sin(yaw)
        length = float(along.max() - along.min())
        if m.size >= 2 and length >= min_length:
            passes.append(Pass(len(passes) + 1, idx[m], yaw, length))
    return passes


def _frame(plan: StripPlan, x: Array, y: Array) -> tuple[Array, Array]:
    """(along, left) [m] of points (n,) in every strip's frame: (n, K) each."""
    c, s = np.cos(plan.yaw), np.sin(plan.yaw)
    dx, dy = x[:, None] - plan.a[:, 0], y[:, None] - plan.a[:, 1]
    return dx * c + dy * s, -dx * s + dy * c


def _axial(a: Array | float, b: Array | float) -> Array:
    """Angle [rad] between two directions, either way (0 .. pi/2)."""
    return np.abs(wrap_angle(2.0 * (np.asarray(a) - b))) / 2.0


def pass_costs(
    plan: StripPlan, x: Array, y: Array, p: Pass, max_angle: float, max_offset: float
) -> tuple[Array, Array, IndexArray]:
    """(cost, closer share, closer strip) of pass ``p`` on every strip (K,): the median
    |lateral offset| [m] of its epochs between the strip's ends (inf: not a candidate,
    module docstring step 3), the share of those epochs nearer another parallel strip
    and the strip most of them are nearer (-1: none)."""
    along, left = _frame(plan, x[p.index], y[p.index])
    parallel = _axial(p.yaw, plan.yaw) <= max_angle
    inside = (along >= 0.0) & (along <= plan.length) & parallel
    dist = np.where(inside, np.abs(left), np.inf)
    near = np.argmin(dist, axis=1)  # the nearest strip of every epoch
    lo = np.clip(along.min(axis=0), 0.0, None)
    hi = np.minimum(along.max(axis=0), plan.length)
    overlap = hi - lo
    cost = np.full(len(plan), np.inf)
    share = np.zeros(len(plan))
    closer = np.full(len(plan), -1, dtype=np.intp)
    for k in np.flatnonzero(parallel & (inside.sum(axis=0) >= 2)):
        med = float(np.median(dist[inside[:, k], k]))
        if overlap[k] >= 0.5 * min(p.length, float(plan.length[k])) and med <= max_offset:
            cost[k] = med
            other = near[inside[:, k]]
            other = other[other != k]
            share[k] = other.size / int(inside[:, k].sum())
            if other.size:
                closer[k] = int(np.bincount(other).argmax())
    return cost, share, closer


def match_passes(cost: Array, max_offset: float) -> IndexArray:
    """Strip of every pass (-1: none) from the cost matrix (passes, strips) [m] (inf: not
    a candidate): module docstring, step 4."""
    from scipy.optimize import linear_sum_assignment

    n, k = cost.shape
    strip = np.full(n, -1, dtype=np.intp)
    if n == 0 or k == 0:
        return strip
    unmatched = np.full((n, n), float(max_offset))  # one "no strip" column per pass
    rows, cols = linear_sum_assignment(np.hstack([cost, unmatched]))
    for r, c in zip(rows, cols, strict=True):
        if c < k and np.isfinite(cost[r, c]):
            strip[r] = c
    for r in np.flatnonzero((strip < 0) & np.isfinite(cost).any(axis=1)):
        strip[r] = int(np.argmin(cost[r]))  # left over: a strip driven twice
    return strip


def _matched(
    plan: StripPlan, x: Array, y: Array, passes: list[Pass], max_angle: float, max_offset: float
) -> list[Pass]:
    """The passes with their strips (module docstring, steps 3-4, 6)."""
    rows = [pass_costs(plan, x, y, p, max_angle, max_offset) for p in passes]
    cost = np.array([r[0] for r in rows]).reshape(len(passes), len(plan))
    strip = match_passes(cost, max_offset)
    out = []
    for p, k, (c, share, closer) in zip(passes, strip, rows, strict=True):
        if k >= 0:
            p = replace(p, strip=int(k), offset=float(c[k]), closer_share=float(share[k]),
                        closer_to=int(closer[k]))  # fmt: skip
        out.append(p)
    return out


def _epoch_strips(
    plan: StripPlan, x: Array, y: Array, direction: Array, passes: list[Pass], max_angle: float
) -> tuple[IndexArray, Array]:
    """Strip of every epoch (-1: none) and its travel direction along the strip [rad]
    (module docstring, step 5)."""
    strip = np.full(x.size, -1, dtype=np.intp)
    travel = np.full(x.size, np.nan)
    for p in passes:
        if p.strip < 0:
            continue
        k, i = p.strip, p.index
        yaw = float(plan.yaw[k])
        way = yaw if math.cos(p.yaw - yaw) >= 0.0 else float(wrap_angle(yaw + math.pi))
        c, s = math.cos(yaw), math.sin(yaw)
        along = (x[i] - plan.a[k, 0]) * c + (y[i] - plan.a[k, 1]) * s
        ok = (along >= 0.0) & (along <= plan.length[k])
        ok &= np.abs(wrap_angle(direction[i] - way)) <= max_angle
        strip[i[ok]], travel[i[ok]] = k, way
    return strip, travel


def _direction(log: GnssLog, x: Array, y: Array, metres: float) -> tuple[Array, Array, str]:
    """(heading, direction of travel [rad] per epoch, where the direction is from)."""
    heading = np.array(log.heading, dtype=float)
    course = np.full(x.size, np.nan) if log.course is None else np.array(log.course, float)
    track = track_direction(x, y, metres)
    direction = np.where(
        np.isfinite(heading), heading, np.where(np.isfinite(course), course, track)
    )
    source = (
        "heading"
        if np.isfinite(heading).any()
        else ("course" if np.isfinite(course).any() else "track")
    )
    return heading, direction, source


def _checked_settings(
    plan: StripPlan, trim: float, max_offset: float | None, max_angle_deg: float
) -> tuple[float, float]:
    """(strip spacing, max offset) [m]; UserError for a bad trim, angle or offset."""
    if not (math.isfinite(trim) and trim >= 0.0):
        raise UserError(f"trim must be a non-negative distance in metres, got {trim}")
    if not (0.0 < max_angle_deg < 90.0):
        raise UserError(f"the strip angle must be between 0 and 90 deg, got {max_angle_deg}")
    spacing = plan_spacing(plan)
    if max_offset is None:
        if not math.isfinite(spacing):
            raise UserError(
                f"{plan.source}: cannot tell the strip spacing (one strip, or no parallel "
                "neighbours); give --strip-width"
            )
        max_offset = spacing
    if not (max_offset > 0.0):
        raise UserError(f"the largest offset of a pass must be positive, got {max_offset}")
    return spacing, float(max_offset)


def strip_errors(
    plan: StripPlan,
    log: GnssLog,
    trim: float = 0.0,
    lever_forward: float = 0.0,
    lever_left: float = 0.0,
    max_offset: float | None = None,
    max_angle_deg: float = DEFAULT_MAX_ANGLE_DEG,
    track_metres: float = DEFAULT_TRACK_METRES,
    min_pass: float = DEFAULT_MIN_PASS_M,
) -> tuple[DriveErrors, PlanMatch]:
    """Per-epoch errors against the plan (``segment`` = strip index, ``s`` = distance
    along the strip from its start [m]) and the passes with their strips. ``max_offset``
    [m]: the largest median offset of a pass from its strip (default: the spacing)."""
    from orchardnav.evaluation.drive import log_positions
    from orchardnav.geometry.lever_arm import antenna_to_reference

    trim = float(trim)
    spacing, max_offset = _checked_settings(plan, trim, max_offset, max_angle_deg)
    max_angle = math.radians(max_angle_deg)
    order = np.argsort(log.t, kind="stable")
    if np.any(np.diff(order) < 0):
        log = log.select(order)
    x, y = log_positions(log, plan.datum)
    has_fix = log.valid & np.isfinite(x) & np.isfinite(y)
    xs, ys = np.where(has_fix, x, np.nan), np.where(has_fix, y, np.nan)
    heading, direction, source = _direction(log, xs, ys, track_metres)
    if lever_forward or lever_left:
        known = np.isfinite(direction)
        rx, ry = antenna_to_reference(xs, ys, direction, lever_forward, lever_left)
        xs, ys = np.where(known, rx, xs), np.where(known, ry, ys)
    passes = _matched(
        plan, xs, ys, find_passes(xs, ys, direction, max_angle, min_pass), max_angle, max_offset
    )
    strip, travel = _epoch_strips(plan, xs, ys, direction, passes, max_angle)
    on = strip >= 0
    k = np.clip(strip, 0, None)
    yaw = plan.yaw[k]
    forward = np.cos(np.where(on, travel, yaw) - yaw) >= 0.0
    dx, dy = xs - plan.a[k, 0], ys - plan.a[k, 1]
    along = dx * np.cos(yaw) + dy * np.sin(yaw)
    left = -dx * np.sin(yaw) + dy * np.cos(yaw)
    reason = np.full(xs.size, "", dtype="<U14")
    reason[~has_fix] = "no_fix"
    reason[has_fix & ~on] = "headland"
    reason[on & ~plan.include[k]] = "excluded_strip"
    if trim > 0.0:
        ok = reason == ""
        reason[ok & ((along < trim) | (along > plan.length[k] - trim))] = "trimmed"
    err = DriveErrors(
        t=np.array(log.t, dtype=float),
        x=xs,
        y=ys,
        heading=heading,
        fix=np.array(log.fix, dtype=np.int64),
        s=np.where(on, along, np.nan),
        e_y=np.where(on, np.where(forward, left, -left), np.nan),
        e_theta=np.where(on & np.isfinite(heading), wrap_angle(heading - travel), np.nan),
        segment=np.where(on, strip, -1).astype(np.intp),
        reason=reason,
    )
    settings = {
        "strips": len(plan),
        "spacing_m": spacing,
        "max_offset_m": max_offset,
        "max_angle_deg": float(max_angle_deg),
        "min_pass_m": float(min_pass),
        "track_metres": float(track_metres),
        "direction_from": source,
        "passes": len(passes),
        "passes_matched": sum(p.strip >= 0 for p in passes),
        "notes": list(plan.notes),
    }
    return err, PlanMatch(passes, settings)


def _pass_dict(plan: StripPlan, err: DriveErrors, p: Pass) -> dict[str, Any]:
    """JSON-safe summary of one pass (SI units; ``strip``/``closer_to`` as strip ids)."""
    on = err.segment[p.index] == p.strip if p.strip >= 0 else np.zeros(p.index.size, bool)
    return {
        "number": p.number,
        "strip": plan.ids[p.strip] if p.strip >= 0 else None,
        "epochs": int(p.index.size),
        "epochs_on_strip": int(on.sum()),
        "t_start_s": float(err.t[p.index[0]]),
        "t_end_s": float(err.t[p.index[-1]]),
        "length_m": p.length,
        "yaw_rad": p.yaw,
        "median_offset_m": p.offset,
        "closer_share": p.closer_share,
        "closer_to": plan.ids[p.closer_to] if p.closer_to >= 0 else None,
        "ambiguous": p.ambiguous,
    }


def summarize_strips(plan: StripPlan, err: DriveErrors, match: PlanMatch) -> dict[str, Any]:
    """JSON-safe statistics: overall (included strips), per strip (with its passes and
    the ambiguity flag) and per pass, in SI units."""
    used = err.used
    strips = []
    for k, sid in enumerate(plan.ids):
        mine = [p for p in match.passes if p.strip == k]
        strips.append(
            {
                "id": sid,
                "include": bool(plan.include[k]),
                "length_m": float(plan.length[k]),
                "passes": len(mine),
                "pass_numbers": [p.number for p in mine],
                "ambiguous": any(p.ambiguous for p in mine),
                **_stats(err, used & (err.segment == k)),
            }
        )
    out = {
        **overall_epochs(err, STRIP_REASONS),
        "plan": {**match.settings, "source": plan.source},
        "strips": strips,
        "passes": [_pass_dict(plan, err, p) for p in match.passes],
    }
    return _finite(out)


__all__ = [
    "DEFAULT_MIN_PASS_M",
    "JUMP_M",
    "SETTLE_M",
    "STRIP_REASONS",
    "Pass",
    "PlanMatch",
    "find_passes",
    "match_passes",
    "pass_costs",
    "strip_errors",
    "summarize_strips",
    "track_direction",
]
