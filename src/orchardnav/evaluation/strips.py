"""A drive over a coverage plan: every epoch assigned to the strip it drives along.

An epoch with a fix belongs to strip k when

* its position lies between the strip's ends (0 <= along <= length) and within
  ``half_width`` of the strip's line (default: half the plan's strip spacing,
  :func:`~orchardnav.io.plan_io.plan_spacing`), and
* its direction of travel is within ``max_angle`` of the strip's direction, either way.
  The direction is the receiver heading when the log has one, else its course over
  ground, else the track direction over the last ``track_metres`` of the drive (from
  the position ``track_metres`` back along the track to this one). An epoch without
  any direction (the first metres of a log without heading or course) is not assigned.

Of several strips the nearest line wins. Epochs assigned to no strip are ``headland``
(turns, transfers); epochs of a strip whose include flag is off are
``excluded_strip``; epochs within ``trim`` metres of either end of their strip are
``trimmed``; epochs without a fix ``no_fix``. All are counted.

Errors of a used epoch, against the strip as driven (its direction, or the reverse when
the vehicle drives it end -> start): e_y the signed lateral offset, positive to the left
of the direction of travel [m]; e_theta = wrap(heading - travel direction of the strip)
[rad] where the log has a heading. The lever-arm correction (antenna -> reference point)
uses the heading, else the strip's travel direction.
"""

from __future__ import annotations

import math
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


def track_direction(x: Array, y: Array, metres: float = DEFAULT_TRACK_METRES) -> Array:
    """ENU yaw [rad] of the track over the last ``metres`` before each epoch (NaN until
    the track is that long, and at non-finite positions)."""
    out = np.full(x.size, np.nan)
    good = np.flatnonzero(np.isfinite(x) & np.isfinite(y))
    if good.size < 2:
        return out
    gx, gy = x[good], y[good]
    d = np.r_[0.0, np.cumsum(np.hypot(np.diff(gx), np.diff(gy)))]
    j = np.searchsorted(d, d - metres, side="right") - 1  # last point >= metres back
    ok = (j >= 0) & (d - d[np.clip(j, 0, None)] >= metres)
    jj = np.clip(j, 0, None)
    yaw = np.arctan2(gy - gy[jj], gx - gx[jj])
    out[good[ok]] = yaw[ok]
    return out


def assign_strips(
    plan: StripPlan,
    x: Array,
    y: Array,
    direction: Array,
    half_width: float,
    max_angle: float,
) -> IndexArray:
    """Strip index of every epoch (-1: none), see the module docstring; ``max_angle`` [rad]."""
    n = x.size
    best = np.full(n, -1, dtype=np.intp)
    best_d = np.full(n, np.inf)
    has_dir = np.isfinite(direction)
    for k in range(len(plan)):
        yaw = float(plan.yaw[k])
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = x - plan.a[k, 0], y - plan.a[k, 1]
        along = dx * c + dy * s
        lat = np.abs(-dx * s + dy * c)
        dev = np.abs(wrap_angle(2.0 * (np.where(has_dir, direction, 0.0) - yaw))) / 2.0
        ok = (
            (along >= 0.0)
            & (along <= float(plan.length[k]))
            & (lat <= half_width)
            & has_dir
            & (dev <= max_angle)
            & (lat < best_d)
        )
        best[ok] = k
        best_d[ok] = lat[ok]
    return best


def strip_errors(
    plan: StripPlan,
    log: GnssLog,
    trim: float = 0.0,
    lever_forward: float = 0.0,
    lever_left: float = 0.0,
    half_width: float | None = None,
    max_angle_deg: float = DEFAULT_MAX_ANGLE_DEG,
    track_metres: float = DEFAULT_TRACK_METRES,
) -> tuple[DriveErrors, dict[str, Any]]:
    """Per-epoch errors against the plan (``segment`` = strip index, ``s`` = distance
    along the strip from its start [m]) and the assignment settings used."""
    from orchardnav.evaluation.drive import log_positions
    from orchardnav.geometry.lever_arm import antenna_to_reference

    trim = float(trim)
    if not (math.isfinite(trim) and trim >= 0.0):
        raise UserError(f"trim must be a non-negative distance in metres, got {trim}")
    if not (0.0 < max_angle_deg < 90.0):
        raise UserError(f"the strip angle must be between 0 and 90 deg, got {max_angle_deg}")
    spacing = plan_spacing(plan)
    if half_width is None:
        if not math.isfinite(spacing):
            raise UserError(
                f"{plan.source}: cannot tell the strip spacing (one strip, or no parallel "
                "neighbours); give --strip-width"
            )
        half_width = 0.5 * spacing
    if not (half_width > 0.0):
        raise UserError(f"the strip half-width must be positive, got {half_width}")
    order = np.argsort(log.t, kind="stable")
    if np.any(np.diff(order) < 0):
        log = log.select(order)
    x, y = log_positions(log, plan.datum)
    has_fix = log.valid & np.isfinite(x) & np.isfinite(y)
    xs, ys = np.where(has_fix, x, np.nan), np.where(has_fix, y, np.nan)
    heading = np.array(log.heading, dtype=float)
    course = np.full(xs.size, np.nan) if log.course is None else np.array(log.course, float)
    track = track_direction(xs, ys, track_metres)
    direction = np.where(
        np.isfinite(heading), heading, np.where(np.isfinite(course), course, track)
    )
    strip = assign_strips(plan, xs, ys, direction, half_width, math.radians(max_angle_deg))
    on = strip >= 0
    k = np.clip(strip, 0, None)
    yaw = plan.yaw[k]
    forward = np.cos(np.where(np.isfinite(direction), direction, yaw) - yaw) >= 0.0
    travel = np.where(forward, yaw, wrap_angle(yaw + math.pi))
    if lever_forward or lever_left:
        ref_yaw = np.where(np.isfinite(heading), heading, travel)
        xs, ys = antenna_to_reference(xs, ys, ref_yaw, lever_forward, lever_left)
    dx, dy = xs - plan.a[k, 0], ys - plan.a[k, 1]
    along = dx * np.cos(yaw) + dy * np.sin(yaw)
    left = -dx * np.sin(yaw) + dy * np.cos(yaw)
    e_y = np.where(on, np.where(forward, left, -left), np.nan)
    e_th = np.where(on & np.isfinite(heading), wrap_angle(heading - travel), np.nan)
    s = np.where(on, along, np.nan)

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
        s=s,
        e_y=e_y,
        e_theta=e_th,
        segment=np.where(on, strip, -1).astype(np.intp),
        reason=reason,
    )
    settings = {
        "strips": len(plan),
        "spacing_m": spacing,
        "half_width_m": float(half_width),
        "max_angle_deg": float(max_angle_deg),
        "track_metres": float(track_metres),
        "direction_from": "heading"
        if np.isfinite(heading).any()
        else ("course" if np.isfinite(course).any() else "track"),
    }
    return err, settings


def _passes(err: DriveErrors, k: int) -> int:
    """Separate drives along strip k: runs of epochs assigned to it (epochs without a fix
    do not split a run)."""
    on = err.segment[err.reason != "no_fix"] == k
    return int(np.sum(on[1:] & ~on[:-1]) + (1 if on.size and on[0] else 0))


def summarize_strips(plan: StripPlan, err: DriveErrors, settings: dict[str, Any]) -> dict[str, Any]:
    """JSON-safe statistics: overall (included strips) and per strip, in SI units."""
    used = err.used
    strips = []
    for k, sid in enumerate(plan.ids):
        st = _stats(err, used & (err.segment == k))
        strips.append(
            {
                "id": sid,
                "include": bool(plan.include[k]),
                "length_m": float(plan.length[k]),
                "passes": _passes(err, k),
                **st,
            }
        )
    out = {
        **overall_epochs(err, STRIP_REASONS),
        "plan": {**settings, "source": plan.source},
        "strips": strips,
    }
    return _finite(out)


__all__ = [
    "STRIP_REASONS",
    "assign_strips",
    "strip_errors",
    "summarize_strips",
    "track_direction",
]
