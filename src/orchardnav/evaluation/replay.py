"""Replay a recorded log through the on-vehicle estimator (:class:`orchardnav.runtime.Navigator`).

The GNSS epochs (and, when given, the sprocket encoder samples) are fed to one
``Navigator`` in time order, exactly as a vehicle loop would: encoders through
``add_encoders``, fixes through ``add_gnss`` with the ENU position about the datum, the
receiver heading, the fix type and the accuracy converted from the log's *radial* figure to
the estimator's *per-axis* sigma (``h_acc / sqrt(2)``). No command is computed. After each
GNSS epoch (once the filter has started at the first fix) one row is recorded: the fused
pose, its covariance and the mode probabilities.

Without encoders the sprocket input is zero, so the tracked-vehicle model cannot move the
vehicle; a replay without encoders therefore raises every motion model's additive process
noise to :data:`GNSS_ONLY_Q` (a random walk that follows the fixes; see
:func:`gnss_only_method`). The estimator then filters the fixes (fix-aware noise, gating)
but cannot observe the heading without a receiver heading: theta stays at its initial
value and its variance grows.

Positions: ENU about the reference's datum when one is given, else about the log's own
datum (first RTK-fixed epoch), converted at the datum's height like
:mod:`orchardnav.evaluation.drive`. Without a reference the Navigator is given a straight
20 m line through the first fix along the first known heading (receiver heading, course
over ground, or the direction of the first 1 m of motion, else east); only its start
direction matters, as the initial heading of the filter.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

import numpy as np
from numpy.typing import NDArray

from orchardnav.errors import UserError
from orchardnav.io.record import EncoderLog, GnssLog
from orchardnav.io.route_io import Datum, to_geodetic
from orchardnav.paths.path import Path

Array = NDArray[np.float64]

#: Process noise [m^2/s, m^2/s, rad^2/s] of a replay without encoders (gnss_only_method).
GNSS_ONLY_Q: tuple[float, float, float] = (0.5, 0.5, 0.05)

ESTIMATE_COLUMNS = (
    "t",
    "x",
    "y",
    "theta",
    "cov_xx",
    "cov_xy",
    "cov_yy",
    "cov_xth",
    "cov_yth",
    "cov_thth",
    "fix",
    "accepted",
    "lat",
    "lon",
)


@dataclass(frozen=True, eq=False)
class ReplayResult:
    """The estimator's output at each GNSS epoch after the first fix (K rows).

    ``pose`` (K, 3) [m, m, rad], ``cov`` (K, 3, 3), ``fix`` (K,) the epoch's FixType,
    ``accepted`` (K,) whether the Navigator used the epoch's position (not gated, valid),
    ``mode_probs`` (K, r). ``gnss_x``/``gnss_y``: the raw fixes in the same ENU frame,
    one per log epoch (NaN without a position). ``counters``: rejections by reason.
    """

    t: Array
    pose: Array
    cov: Array
    fix: NDArray[np.int64]
    accepted: NDArray[np.bool_]
    mode_names: list[str]
    mode_probs: Array
    datum: Datum | None
    log: GnssLog
    gnss_x: Array
    gnss_y: Array
    encoders_used: int = 0
    counters: dict[str, int] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.t.size)

    def summary(self) -> dict[str, Any]:
        """Epochs, rows, counters, the datum and the final estimate (JSON-safe)."""
        last: dict[str, Any] | None = None
        if len(self):
            sig = np.sqrt(np.diag(self.cov[-1]))
            last = {
                "t": float(self.t[-1]),
                "x": float(self.pose[-1, 0]),
                "y": float(self.pose[-1, 1]),
                "theta": float(self.pose[-1, 2]),
                "sigma_x": float(sig[0]),
                "sigma_y": float(sig[1]),
                "sigma_theta": float(sig[2]),
            }
        return {
            "source": self.log.source,
            "gnss_epochs": len(self.log),
            "estimates": len(self),
            "accepted": int(self.accepted.sum()),
            "encoder_samples": int(self.encoders_used),
            "datum": None
            if self.datum is None
            else {"lat": self.datum[0], "lon": self.datum[1], "h": self.datum[2]},
            "mode_names": list(self.mode_names),
            "rejected": dict(self.counters),
            "final": last,
        }

    def to_csv(self, out: str | os.PathLike[str]) -> FsPath:
        """estimate.csv: :data:`ESTIMATE_COLUMNS` then ``mu_<model>`` per mode."""
        out = FsPath(out)
        if self.datum is not None and len(self):
            lat, lon = to_geodetic(self.pose[:, 0], self.pose[:, 1], self.datum)
        else:
            lat = lon = np.full(len(self), np.nan)

        def r(v: float) -> str:
            return repr(float(v)) if math.isfinite(v) else ""

        with open(out, "w", newline="") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow([*ESTIMATE_COLUMNS, *(f"mu_{n}" for n in self.mode_names)])
            for k in range(len(self)):
                P = self.cov[k]
                w.writerow(
                    [
                        r(self.t[k]),
                        r(self.pose[k, 0]),
                        r(self.pose[k, 1]),
                        r(self.pose[k, 2]),
                        r(P[0, 0]),
                        r(P[0, 1]),
                        r(P[1, 1]),
                        r(P[0, 2]),
                        r(P[1, 2]),
                        r(P[2, 2]),
                        int(self.fix[k]),
                        int(self.accepted[k]),
                        r(lat[k]),
                        r(lon[k]),
                        *(r(m) for m in self.mode_probs[k]),
                    ]
                )
        return out


def read_encoder_csv(path: str | os.PathLike[str]) -> EncoderLog:
    """Sprocket speeds from a CSV with columns ``t, omega_left, omega_right`` [s, rad/s].

    Column names are matched case-insensitively; ``#`` lines are comments; delimiter
    ``,`` ``;`` or tab. A missing column, a non-numeric cell or an empty file is a
    :class:`UserError` naming the file (and line).
    """
    path = FsPath(path)
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except IsADirectoryError:
        raise UserError(f"{path}: is a directory, not an encoder CSV") from None
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a text file; expected an encoder CSV") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror or exc})") from None
    lines = [
        (i + 1, ln)
        for i, ln in enumerate(text.splitlines())
        if ln.strip() and not ln.lstrip().startswith("#")
    ]
    if not lines:
        raise UserError(f"{path}: empty encoder CSV (expected columns t,omega_left,omega_right)")
    head = lines[0][1]
    delim = max((",", ";", "\t"), key=head.count)
    header = [h.strip().lower() for h in next(csv.reader([head], delimiter=delim))]
    idx = {}
    for name in ("t", "omega_left", "omega_right"):
        if name not in header:
            raise UserError(
                f"{path}: no column {name!r} (expected t,omega_left,omega_right; "
                f"columns: {', '.join(header)})"
            )
        idx[name] = header.index(name)
    cols: dict[str, list[float]] = {k: [] for k in idx}
    for line, row in ((n, r) for (n, ln) in lines[1:] for r in csv.reader([ln], delimiter=delim)):
        if len(row) != len(header):
            raise UserError(f"{path}: line {line}: {len(row)} cells, the header has {len(header)}")
        for name, i in idx.items():
            try:
                cols[name].append(float(row[i]))
            except ValueError:
                raise UserError(
                    f"{path}: line {line}: {name!r} is not a number: {row[i].strip()!r}"
                ) from None
    if not cols["t"]:
        raise UserError(f"{path}: encoder CSV has a header but no samples")
    return EncoderLog(
        t=np.array(cols["t"]),
        omega_left=np.array(cols["omega_left"]),
        omega_right=np.array(cols["omega_right"]),
        source=str(path),
        time_base="as_given",
    )


def gnss_only_method(method: Any, q_add: tuple[float, float, float] = GNSS_ONLY_Q) -> Any:
    """``method`` with every motion model's additive process noise set to ``q_add``.

    Without encoders the sprocket input is zero and the motion model cannot move the
    vehicle; a random-walk density of 0.5 m^2/s (about 0.22 m per 0.1 s epoch, enough for
    ~2 m/s) lets the position follow the fixes, and 0.05 rad^2/s lets a receiver heading
    be followed. Gating, fix-aware noise and the IMM structure stay as they are.
    """
    from dataclasses import replace

    est = method.estimator
    hyps = tuple(replace(h, q_add=tuple(float(q) for q in q_add)) for h in est.hypotheses)
    return replace(method, name=f"{method.name}/gnss-only", estimator=replace(est, hypotheses=hyps))


def _initial_heading(log: GnssLog, x: Array, y: Array, ok: NDArray[np.bool_]) -> float:
    """First receiver heading, else course over ground while moving, else first 1 m of motion."""
    h = np.flatnonzero(ok & np.isfinite(log.heading))
    if h.size:
        return float(log.heading[h[0]])
    if log.course is not None and log.speed is not None:
        c = np.flatnonzero(ok & np.isfinite(log.course) & (np.nan_to_num(log.speed) > 0.3))
        if c.size:
            return float(log.course[c[0]])
    idx = np.flatnonzero(ok)
    if idx.size:
        d = np.hypot(x[idx] - x[idx[0]], y[idx] - y[idx[0]])
        far = np.flatnonzero(d >= 1.0)
        if far.size:
            j = idx[far[0]]
            return math.atan2(y[j] - y[idx[0]], x[j] - x[idx[0]])
    return 0.0


def replay_log(
    log: GnssLog,
    encoders: EncoderLog | None = None,
    reference: Path | None = None,
    datum: Datum | None = None,
    method: str = "proposed",
    gnss_only_q: tuple[float, float, float] = GNSS_ONLY_Q,
) -> ReplayResult:
    """Run the :class:`~orchardnav.runtime.Navigator` estimator over a log (module docstring).

    ``datum``: the ENU frame (the reference's, when ``reference`` is given); default the
    log's own :meth:`GnssLog.datum`. Raises :class:`UserError` for a log without a
    position fix, or encoders whose time stamps do not overlap the log's.
    """
    from orchardnav.evaluation.drive import log_positions
    from orchardnav.paths.routes import straight_route
    from orchardnav.runtime import Navigator
    from orchardnav.sim.methods import METHODS

    if method not in METHODS:
        raise UserError(f"unknown method {method!r} (known: {', '.join(METHODS)})")
    order = np.argsort(log.t, kind="stable")
    if np.any(np.diff(order) < 0):
        log = log.select(order)
    if datum is None and log.has_geodetic and reference is None:
        lat0, lon0, h0 = log.datum()
        datum = (lat0, lon0, h0)
    x, y = log_positions(log, datum)
    ok = log.valid & np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        raise UserError(f"{log.source or 'log'}: no position fix to replay")
    if reference is None:
        i0 = int(np.flatnonzero(ok)[0])
        reference = straight_route(
            20.0, heading=_initial_heading(log, x, y, ok), origin=(x[i0], y[i0]), ds=0.1
        )

    # events in time order; encoders before a GNSS epoch with the same stamp
    ev_t = [log.t]
    ev_kind = [np.ones(len(log), dtype=np.int8)]
    ev_i = [np.arange(len(log))]
    if encoders is not None and len(encoders):
        lo, hi = float(np.nanmin(log.t)), float(np.nanmax(log.t))
        et = encoders.t[np.isfinite(encoders.t)]
        if et.size == 0 or et.max() < lo or et.min() > hi:
            span = f"{et.min():.3f}-{et.max():.3f}" if et.size else "none"
            raise UserError(
                f"{encoders.source or 'encoders'}: encoder times ({span} s) do not overlap "
                f"the log ({lo:.3f}-{hi:.3f} s); are they on the same clock?"
            )
        ev_t.append(encoders.t)
        ev_kind.append(np.zeros(len(encoders), dtype=np.int8))
        ev_i.append(np.arange(len(encoders)))
    n_enc_total = sum(len(a) for a in ev_i[1:])
    t_all = np.concatenate(ev_t)
    kind = np.concatenate(ev_kind)
    src = np.concatenate(ev_i)
    order = np.lexsort((kind, t_all))

    meth = METHODS[method]
    if encoders is None or n_enc_total == 0:
        meth = gnss_only_method(meth, gnss_only_q)
    nav = Navigator(reference, method=meth)
    h_axis = np.asarray(log.h_acc, dtype=float) / math.sqrt(2.0)  # radial -> per axis
    rows_t: list[float] = []
    poses: list[Array] = []
    covs: list[Array] = []
    mus: list[Array] = []
    fixes: list[int] = []
    acc: list[bool] = []
    n_enc = 0
    names: list[str] = []
    for j in order:
        i = int(src[j])
        if kind[j] == 0:
            assert encoders is not None
            n_enc += bool(
                nav.add_encoders(
                    float(encoders.t[i]),
                    float(encoders.omega_left[i]),
                    float(encoders.omega_right[i]),
                )
            )
            continue
        used = nav.add_gnss(
            float(log.t[i]),
            float(x[i]),
            float(y[i]),
            heading=float(log.heading[i]),
            fix=int(log.fix[i]),
            h_acc=float(h_axis[i]),
            heading_acc=float(log.heading_acc[i]),
        )
        est = nav.estimate()
        if est is None:
            continue
        names = est.mode_names
        rows_t.append(float(log.t[i]))
        poses.append(est.pose)
        covs.append(est.covariance)
        mus.append(est.mode_probabilities)
        fixes.append(int(log.fix[i]))
        acc.append(bool(used) and bool(ok[i]))
    c = nav.counters
    counters = {
        "out_of_order": c.out_of_order,
        "duplicate": c.duplicate,
        "non_finite": c.non_finite,
        "gated_position": c.gated_position,
        "gated_heading": c.gated_heading,
        **c.extra,
    }
    r = len(names) or len(nav.estimator.model_names)
    return ReplayResult(
        t=np.array(rows_t),
        pose=np.array(poses).reshape(-1, 3),
        cov=np.array(covs).reshape(-1, 3, 3),
        fix=np.array(fixes, dtype=np.int64),
        accepted=np.array(acc, dtype=bool),
        mode_names=names or list(nav.estimator.model_names),
        mode_probs=np.array(mus).reshape(-1, r),
        datum=datum,
        log=log,
        gnss_x=np.where(ok, x, np.nan),
        gnss_y=np.where(ok, y, np.nan),
        encoders_used=n_enc,
        counters=counters,
    )


__all__ = ["ESTIMATE_COLUMNS", "ReplayResult", "read_encoder_csv", "replay_log"]
