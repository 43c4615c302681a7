"""Field-trial evaluation: a recorded GNSS track against a surveyed reference path.

specification §5 and 7: every epoch with a fix is projected onto the reference (windowed
along the drive, global fallback), giving the signed lateral error e_y (left positive) and,
where the receiver gives a heading, e_theta = wrap(heading - path heading). Statistics of
|e_y| (max, min, mean, std, RMSE, signed mean) and |e_theta| (mean, std, max) come from
:func:`orchardnav.evaluation.stats.abs_error_stats`, overall, over the "row" segments and
per reference segment.

Epochs are excluded, and counted by reason, when they have no fix (fix NONE or no finite
position: ``no_fix``), when their foot point lies beyond either end of the reference
(``beyond_ends``: driving up to or away from the route), or when they fall within
``trim`` metres of either end of their segment (``trimmed``). ``fix_share`` is over all
epochs of the log; ``fix_share_used`` over the epochs used.

Positions are compared horizontally: log and reference lat/lon go to ENU about the same
datum at the datum's height (ellipsoidal heights ignored). Converting points at their own
heights would shift them horizontally by about h * d / R (2 cm for 300 m of height
500 m from the datum) — a surveyed reference and an antenna are never at the same height.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any

import numpy as np
from numpy.typing import NDArray

from orchardnav._types import Array
from orchardnav.errors import UserError
from orchardnav.evaluation.stats import abs_error_stats
from orchardnav.geometry.datum import Datum, to_enu
from orchardnav.geometry.lever_arm import antenna_to_reference
from orchardnav.io.record import GnssLog
from orchardnav.paths.path import Path
from orchardnav.sensors.fix import FixType

EXCLUSION_REASONS = ("no_fix", "beyond_ends", "trimmed")
_END_TOL = 1e-6  # [m] along-track offset beyond an end that counts as "beyond"


@dataclass(frozen=True, eq=False)
class DriveErrors:
    """Per-epoch errors of a drive (one row per log epoch, time order of the log).

    ``x``, ``y`` are the (lever-arm corrected) ENU positions [m]; ``s``, ``e_y``,
    ``e_theta`` [m, m, rad] are NaN and ``segment`` is -1 for epochs that were not
    projected (no fix). ``reason`` is "" for used epochs, else one of
    :data:`EXCLUSION_REASONS`.
    """

    t: Array
    x: Array
    y: Array
    heading: Array
    fix: NDArray[np.int64]
    s: Array
    e_y: Array
    e_theta: Array
    segment: NDArray[np.intp]
    reason: NDArray[np.str_]

    @property
    def used(self) -> NDArray[np.bool_]:
        return self.reason == ""

    def to_csv(self, out: str | os.PathLike[str]) -> FsPath:
        """Write the per-epoch table (t, x, y, fix, s, segment, e_y, e_theta, used, reason)."""
        import csv

        out = FsPath(out)

        def r(v: float) -> str:
            return repr(float(v)) if math.isfinite(v) else ""

        with open(out, "w", newline="") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(["t", "x", "y", "fix", "s", "segment", "e_y", "e_theta", "used", "reason"])
            for i in range(self.t.size):
                w.writerow(
                    [
                        r(self.t[i]),
                        r(self.x[i]),
                        r(self.y[i]),
                        int(self.fix[i]),
                        r(self.s[i]),
                        int(self.segment[i]),
                        r(self.e_y[i]),
                        r(self.e_theta[i]),
                        int(self.reason[i] == ""),
                        self.reason[i],
                    ]
                )
        return out


def log_positions(log: GnssLog, datum: Datum | None) -> tuple[Array, Array]:
    """Horizontal ENU positions [m] of every epoch (NaN where unknown).

    A log with lat/lon needs ``datum`` (converted at the datum's height, see the module
    docstring); a log that only has x/y (a CSV in a local frame) is used as is.
    """
    if log.has_geodetic:
        if datum is None:
            if log.x is not None and log.y is not None:
                return np.array(log.x, dtype=float), np.array(log.y, dtype=float)
            raise UserError(
                f"{log.source or 'log'}: the log is in lat/lon but the reference has no "
                "datum; give --datum-lat/--datum-lon (the origin of the reference's x,y)"
            )
        return to_enu(log.lat, log.lon, datum)
    if log.x is not None and log.y is not None:
        return np.array(log.x, dtype=float), np.array(log.y, dtype=float)
    raise UserError(f"{log.source or 'log'}: no positions in the log")


def project_along(
    path: Path,
    x: Array,
    y: Array,
    theta: Array,
    t: Array | None = None,
    window_back: float = 2.0,
    window_ahead: float = 8.0,
    max_speed: float = 3.0,
    chunk_s: float = 2.0,
) -> tuple[Array, ...]:
    """Project a time-ordered drive onto ``path``, each stretch near the previous one.

    The first epoch is projected globally (on a path that passes it more than once, onto
    an earlier pass within 0.5 m of the nearest distance). The following epochs go in
    chunks of at most ``chunk_s`` seconds (64 epochs), each searched in the window
    [s_prev - window_back, s_prev + window_ahead + max_speed * (t - t_prev)] about the
    previous chunk's last foot point (so neither an outage nor the chunk can outrun the
    window), with :meth:`Path.project`'s global fallback. Epochs with a non-finite
    position are skipped (NaN). Returns (s, e_y, e_theta, heading_p, index, along)
    arrays; ``along`` is the offset along the path tangent from the foot point (non-zero
    only beyond the path's ends); e_theta is NaN where theta is.
    """
    n = x.size
    out_s = np.full(n, np.nan)
    out_ey = np.full(n, np.nan)
    out_eth = np.full(n, np.nan)
    out_hp = np.full(n, np.nan)
    out_idx = np.full(n, -1, dtype=np.intp)
    out_al = np.full(n, np.nan)
    tt = np.arange(n, dtype=float) * 0.1 if t is None else np.asarray(t, dtype=float)
    good = np.flatnonzero(np.isfinite(x) & np.isfinite(y))
    th = np.where(np.isfinite(theta), theta, 0.0)

    def put(sel: NDArray[np.intp], pr: Any) -> None:
        out_s[sel] = pr.s
        out_ey[sel] = pr.e_y
        out_eth[sel] = np.where(np.isfinite(theta[sel]), pr.e_theta, np.nan)
        out_hp[sel] = pr.heading_p
        out_idx[sel] = pr.index
        dx, dy = x[sel] - pr.x_p, y[sel] - pr.y_p
        out_al[sel] = dx * np.cos(pr.heading_p) + dy * np.sin(pr.heading_p)

    if good.size == 0:
        return out_s, out_ey, out_eth, out_hp, out_idx, out_al
    first = good[:1]
    pr = path.project(x[first], y[first], th[first])
    # where the path passes the first fix more than once (a closed loop, laps), the drive
    # is taken to begin at the earliest pass that is about as near as the nearest one
    if float(pr.s[0]) > 1.0:
        early = path.project(
            x[first], y[first], th[first], s_guess=0.0, window_back=0.0,
            window_ahead=float(pr.s[0]) - 1.0, fallback_distance=np.inf,
        )  # fmt: skip
        if float(early.distance[0]) <= float(pr.distance[0]) + 0.5:
            pr = early
    put(first, pr)
    s_prev, t_prev = float(out_s[first[0]]), float(tt[first[0]])
    k = 1
    while k < good.size:
        j = k + 1
        while j < good.size and j - k < 64 and tt[good[j]] - tt[good[k]] <= chunk_s:
            j += 1
        sel = good[k:j]
        span = float(np.nanmax(tt[sel]) - t_prev) if np.isfinite(t_prev) else 0.0
        extra = max_speed * span if math.isfinite(span) and span > 0 else 0.0
        pr = path.project(
            x[sel], y[sel], th[sel], s_guess=s_prev, window_back=window_back,
            window_ahead=window_ahead + extra,
        )  # fmt: skip
        put(sel, pr)
        s_prev, t_prev = float(out_s[sel[-1]]), float(tt[sel[-1]])
        k = j
    return out_s, out_ey, out_eth, out_hp, out_idx, out_al


def segment_bounds(path: Path) -> list[tuple[float, float]]:
    """(s_start, s_end) [m] of every segment id; a boundary lies halfway between the last
    sample of one segment and the first of the next (within ds / 2 of the true one)."""
    out = []
    m = len(path)
    for sid in range(len(path.segment_kinds)):
        idx = np.flatnonzero(path.segment == sid)
        if idx.size == 0:
            out.append((math.nan, math.nan))
            continue
        a, b = int(idx[0]), int(idx[-1])
        s0 = 0.0 if a == 0 else 0.5 * float(path.s[a - 1] + path.s[a])
        s1 = float(path.s[-1]) if b == m - 1 else 0.5 * float(path.s[b] + path.s[b + 1])
        out.append((s0, s1))
    return out


def drive_errors(
    path: Path,
    log: GnssLog,
    datum: Datum | None = None,
    trim: float = 0.0,
    lever_forward: float = 0.0,
    lever_left: float = 0.0,
    max_speed: float = 3.0,
) -> DriveErrors:
    """Per-epoch errors of ``log`` against ``path`` (see the module docstring).

    ``trim`` [m] drops epochs within that distance of either end of their segment.
    ``lever_forward``/``lever_left`` [m]: the antenna's offset from the vehicle reference
    point; the correction uses the receiver heading where there is one, else the path
    heading at the epoch's foot point.
    """
    trim = float(trim)
    if not (math.isfinite(trim) and trim >= 0.0):
        raise UserError(f"trim must be a non-negative distance in metres, got {trim}")
    order = np.argsort(log.t, kind="stable")
    if np.any(np.diff(order) < 0):
        log = log.select(order)
    x, y = log_positions(log, datum)
    has_fix = log.valid & np.isfinite(x) & np.isfinite(y)
    xs = np.where(has_fix, x, np.nan)
    ys = np.where(has_fix, y, np.nan)
    heading = np.array(log.heading, dtype=float)
    t = np.array(log.t, dtype=float)
    s, e_y, e_th, hp, idx, along = project_along(path, xs, ys, heading, t, max_speed=max_speed)
    if lever_forward or lever_left:
        yaw = np.where(np.isfinite(heading), heading, hp)
        xs, ys = antenna_to_reference(xs, ys, yaw, lever_forward, lever_left)
        s, e_y, e_th, hp, idx, along = project_along(path, xs, ys, heading, t, max_speed=max_speed)
    segment = np.where(idx >= 0, path.segment[np.clip(idx, 0, None)], -1).astype(np.intp)

    reason = np.full(t.size, "", dtype="<U12")
    reason[~has_fix] = "no_fix"
    length = path.length
    beyond = has_fix & (
        ((s <= 1e-9) & (along < -_END_TOL)) | ((s >= length - 1e-9) & (along > _END_TOL))
    )
    reason[beyond] = "beyond_ends"
    if trim > 0.0:
        bounds = segment_bounds(path)
        lo = np.array([b[0] for b in bounds])
        hi = np.array([b[1] for b in bounds])
        ok = reason == ""
        sg = np.clip(segment, 0, None)
        trimmed = ok & ((s < lo[sg] + trim) | (s > hi[sg] - trim))
        reason[trimmed] = "trimmed"
    return DriveErrors(
        t=t,
        x=xs,
        y=ys,
        heading=heading,
        fix=np.array(log.fix, dtype=np.int64),
        s=s,
        e_y=e_y,
        e_theta=e_th,
        segment=segment,
        reason=reason,
    )


def _finite(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_finite(x) for x in v]
    return v


def _fix_counts(fix: NDArray[np.int64]) -> dict[str, int]:
    return {ft.key: int(np.sum(fix == ft)) for ft in sorted(FixType, reverse=True)}


def _share(counts: dict[str, int]) -> dict[str, float]:
    n = sum(counts.values())
    return {k: (v / n if n else 0.0) for k, v in counts.items()}


def _stats(err: DriveErrors, mask: NDArray[np.bool_]) -> dict[str, Any]:
    lat = abs_error_stats(err.e_y[mask])
    hm = mask & np.isfinite(err.e_theta)
    head = abs_error_stats(err.e_theta[hm])
    return {
        "epochs": int(mask.sum()),
        "lateral": {k: lat[k] for k in ("max", "min", "mean", "std", "rmse", "signed_mean")},
        "heading": {
            "mean": head["mean"],
            "std": head["std"],
            "max": head["max"],
            "rmse": head["rmse"],
            "epochs": int(hm.sum()),
        },
        "fix_share": _share(_fix_counts(err.fix[mask])),
    }


def overall_epochs(err: DriveErrors, reasons: tuple[str, ...]) -> dict[str, Any]:
    """The overall part of a drive's statistics: |e_y| and |e_θ| over the used epochs, the
    epoch counts, the excluded epochs per reason (``reasons``) and the fix shares."""
    used = err.used
    counts = _fix_counts(err.fix)
    overall = _stats(err, used)
    return {
        "lateral": overall["lateral"],
        "heading": overall["heading"],
        "epochs_total": int(err.t.size),
        "epochs_used": int(used.sum()),
        "epochs_excluded": int((~used).sum()),
        "excluded": {r: int(np.sum(err.reason == r)) for r in reasons},
        "fix_counts": counts,
        "fix_share": _share(counts),
        "fix_share_used": overall["fix_share"],
    }


def summarize_drive(path: Path, err: DriveErrors) -> dict[str, Any]:
    """The statistics dict of :func:`evaluate_drive` from per-epoch errors (JSON-safe)."""
    used = err.used
    out: dict[str, Any] = {
        **overall_epochs(err, EXCLUSION_REASONS),
        "reference": {
            "length_m": path.length,
            "ds_m": path.ds,
            "segments": len(path.segment_kinds),
        },
    }
    if used.any():
        out["distance_m"] = float(np.nanmax(err.s[used]) - np.nanmin(err.s[used]))
        out["time_span_s"] = float(err.t[used].max() - err.t[used].min())
    else:
        out["distance_m"] = 0.0
        out["time_span_s"] = 0.0
    rows = [i for i, k in enumerate(path.segment_kinds) if k == "row"]
    if rows:
        out["rows"] = _stats(err, used & np.isin(err.segment, rows))
    segs = []
    for sid, ((s0, s1), kind) in enumerate(
        zip(segment_bounds(path), path.segment_kinds, strict=True)
    ):
        st = _stats(err, used & (err.segment == sid))
        segs.append(
            {"id": sid, "kind": kind, "s_start": s0, "s_end": s1, "length_m": s1 - s0, **st}
        )
    out["segments"] = segs
    return _finite(out)


def evaluate_drive(
    path: Path,
    log: GnssLog,
    datum: Datum | None = None,
    trim: float = 0.0,
    lever_forward: float = 0.0,
    lever_left: float = 0.0,
) -> dict[str, Any]:
    """Evaluate a recorded drive against a reference path: a JSON-safe dict.

    Keys: ``lateral.{max,min,mean,std,rmse,signed_mean}`` [m] (of |e_y|; signed_mean of
    e_y, positive = left of the path), ``heading.{mean,std,max,rmse,epochs}`` [rad] (of
    |e_theta|, heading epochs only), ``epochs_total``, ``epochs_used``,
    ``epochs_excluded``, ``excluded`` (by reason), ``fix_counts``, ``fix_share`` (all
    epochs), ``fix_share_used``, ``distance_m``, ``time_span_s``, ``reference``, ``rows``
    (row segments together, when the path has rows), ``segments`` (per segment id: id,
    kind, s_start, s_end, length_m, epochs, lateral, heading, fix_share), ``datum``,
    ``trim_m``, ``lever_arm``. Undefined statistics (no epochs) are ``None``.
    """
    err = drive_errors(path, log, datum, trim, lever_forward, lever_left)
    out = summarize_drive(path, err)
    out["datum"] = None if datum is None else {"lat": datum[0], "lon": datum[1], "h": datum[2]}
    out["trim_m"] = float(trim)
    out["lever_arm"] = {"forward": float(lever_forward), "left": float(lever_left)}
    return out


# ------------------------------------------------------------------------------ plots
__all__ = [
    "EXCLUSION_REASONS",
    "DriveErrors",
    "drive_errors",
    "evaluate_drive",
    "log_positions",
    "project_along",
    "segment_bounds",
    "summarize_drive",
]
