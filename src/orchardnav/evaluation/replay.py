"""Replay recorded inputs through the on-vehicle pipeline (:class:`orchardnav.runtime.Navigator`).

Replay = vehicle: the inputs are fed to one ``Navigator`` in time order, exactly as the
vehicle loop does (inputs with one stamp: encoders, GNSS, command).

* A **navigation record** (a bag from ``orchardnav run --bag`` or the node's ``--record``,
  :func:`replay_record`): the navigator is configured from the record's metadata, follows
  the record's path (rebuilt from its route, or ``--reference``) and commands at the
  record's command stamps; the largest differences to the recorded commands and
  estimates are reported (a simulated trial replays to ~1e-8).
* A **GNSS log** (NMEA, UBX, CSV, a foreign bag; :func:`replay_log`) with optional encoder
  samples: encoders through ``add_encoders``, fixes through ``add_gnss`` with the ENU
  position about the datum, the receiver heading, the fix type and the accuracy converted
  from the log's *radial* figure to the estimator's *per-axis* sigma (``h_acc / sqrt(2)``).
  With a reference path the navigator also commands at the control rate (20 Hz), as on
  the vehicle; without one it only estimates. After each GNSS epoch (once the filter has
  started at the first fix) one row is recorded: the fused pose, its covariance and the
  mode probabilities.

Without encoders the sprocket input is zero, so the tracked-vehicle model cannot move the
vehicle; a replay without encoders therefore raises every motion model's additive process
noise to :data:`GNSS_ONLY_Q` (a random walk that follows the fixes; see
:func:`gnss_only_method`). The estimator then filters the fixes (fix-aware noise, gating)
but cannot observe the heading without a receiver heading: theta stays at its initial
value and its variance grows.

Positions: ENU about the reference's datum when one is given, else about the log's own
datum (first RTK-fixed epoch), converted at the datum's height like
:mod:`orchardnav.evaluation.drive`. Without a reference a filter without a receiver
heading starts along the first known direction (course over ground, or the direction of
the first 1 m of motion, else east).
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

from orchardnav._types import Array
from orchardnav.errors import UserError
from orchardnav.geometry.datum import Datum, to_geodetic
from orchardnav.io.record import EncoderLog, GnssLog
from orchardnav.io.wheel_csv import read_encoder_csv  # re-exported (moved to io/)
from orchardnav.navigation.setup import GNSS_ONLY_Q, gnss_only_method  # re-exported
from orchardnav.paths.path import Path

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
    commands: Array | None = None  # (K, 3) t, left, right [s, rad/s] when a path was given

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
            "commands": 0 if self.commands is None else int(self.commands.shape[0]),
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
    control_hz: float = 20.0,
    vehicle: Any = None,
) -> ReplayResult:
    """Run the :class:`~orchardnav.runtime.Navigator` over a log (module docstring).

    ``datum``: the ENU frame (the reference's, when ``reference`` is given); default the
    log's own :meth:`GnssLog.datum`. With a ``reference`` the Navigator also commands at
    ``control_hz`` as on the vehicle (``ReplayResult.commands``); without one it only
    estimates. ``vehicle``: a :class:`~orchardnav.vehicle.file.VehicleFile` (vehicle
    parameters, lever arm, heading offset for the navigator). Raises :class:`UserError`
    for a log without a position fix, or encoders whose time stamps do not overlap the
    log's.
    """
    from orchardnav.evaluation.drive import log_positions
    from orchardnav.navigation.methods import METHODS
    from orchardnav.runtime import Navigator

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

    # events in time order; encoders, then a GNSS epoch, then a command of the same stamp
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
    ticks = np.zeros(0)
    if reference is not None:
        finite = np.concatenate([a[np.isfinite(a)] for a in ev_t])
        t0, t1 = float(finite.min()), float(finite.max())
        ticks = t0 + np.arange(int(np.floor((t1 - t0) * control_hz + 1e-9)) + 1) / control_hz
        ev_t.append(ticks)
        ev_kind.append(np.full(ticks.size, 2, dtype=np.int8))
        ev_i.append(np.arange(ticks.size))
    t_all = np.concatenate(ev_t)
    kind = np.concatenate(ev_kind)
    src = np.concatenate(ev_i)
    order = np.lexsort((kind, t_all))

    meth = METHODS[method]
    if encoders is None or n_enc_total == 0:
        meth = gnss_only_method(meth, gnss_only_q)
    if vehicle is not None:
        from orchardnav.navigation.pipeline import PipelineParams

        nav = Navigator(
            reference,
            method=meth,
            vehicle=vehicle.vehicle,
            params=PipelineParams(
                lever_arm=(vehicle.lever_forward, vehicle.lever_left),
                heading_offset=vehicle.heading_offset,
            ),
        )
    else:
        nav = Navigator(reference, method=meth)
    if reference is None:  # no path: the filter starts along the first known heading
        nav.pipeline.default_heading[:] = _initial_heading(log, x, y, ok)
    cmds: list[tuple[float, float, float]] = []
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
        if kind[j] == 2:
            c = nav.command(float(ticks[i]))
            cmds.append((float(ticks[i]), c.omega_left, c.omega_right))
            continue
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
    counters = nav.counters.as_dict()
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
        commands=np.array(cmds).reshape(-1, 3) if reference is not None else None,
    )


# ------------------------------------------------------------------ navigation records
@dataclass(frozen=True, eq=False)
class RecordReplay:
    """A navigation record replayed through a fresh :class:`~orchardnav.runtime.Navigator`.

    ``t`` (K,) the command stamps; ``commands`` (K, 2) [rad/s] what the replay sent;
    ``pose`` (K, 3), ``cov`` (K, 3, 3), ``mode_probs`` (K, r) the estimate at each stamp
    (NaN before the first fix); ``max_command_diff`` [rad/s] and ``max_pose_diff`` [m or
    rad] the largest differences to the record's own commands and estimates at the same
    stamps (NaN when the record has none).
    """

    record: Any
    t: Array
    commands: Array
    pose: Array
    cov: Array
    mode_names: list[str]
    mode_probs: Array
    max_command_diff: float
    max_pose_diff: float
    compared: int
    method: str
    path_source: str
    counters: dict[str, int] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        def f(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "source": self.record.source,
            "kind": "navigation record",
            "method": self.method,
            "path": self.path_source,
            "gnss_epochs": int(self.record.gnss.shape[0]),
            "encoder_samples": int(self.record.encoders.shape[0]),
            "commands": int(self.t.size),
            "compared": int(self.compared),
            "max_command_diff": f(self.max_command_diff),
            "max_pose_diff": f(self.max_pose_diff),
            "mode_names": list(self.mode_names),
            "rejected": dict(self.counters),
        }


def _navigator_from_meta(
    meta: dict[str, Any], path: Path | None, method: str | None, vehicle: Any = None
) -> Any:
    from orchardnav.control.tracks import CommandLimits
    from orchardnav.navigation.methods import METHODS
    from orchardnav.navigation.pipeline import PipelineParams
    from orchardnav.runtime import Navigator
    from orchardnav.safety.integrity import IntegrityParams
    from orchardnav.vehicle.params import TrackedVehicleParams

    if vehicle is not None:  # a vehicle file replaces the recorded vehicle and antenna
        meta = {k: v for k, v in meta.items() if k != "vehicle"}
        pipe = dict(meta.get("pipeline", {}))
        pipe["lever_arm"] = (vehicle.lever_forward, vehicle.lever_left)
        pipe["heading_offset"] = vehicle.heading_offset
        meta["pipeline"] = pipe
    name = method or meta.get("method", "proposed")
    if name not in METHODS:
        raise UserError(f"unknown method {name!r} (known: {', '.join(METHODS)})")
    try:
        return Navigator(
            path,
            name,
            vehicle=vehicle.vehicle
            if vehicle is not None
            else (TrackedVehicleParams(**meta["vehicle"]) if "vehicle" in meta else None),
            limits=CommandLimits(**meta["limits"]) if "limits" in meta else None,
            integrity=IntegrityParams(**meta["integrity"]) if "integrity" in meta else None,
            params=PipelineParams(**meta["pipeline"]) if "pipeline" in meta else None,
        )
    except (TypeError, ValueError) as exc:
        raise UserError(f"/orchardnav/meta: invalid navigator settings: {exc}") from None


def record_path(record: Any, reference: Path | None = None) -> tuple[Path | None, str]:
    """The path to follow: ``reference``, else the record's route (rebuilt exactly from
    its metadata), else its ``/orchardnav/path`` samples, else None (estimate only)."""
    if reference is not None:
        return reference, "--reference"
    meta = record.meta
    if "route" in meta:
        from orchardnav.sim.build import build_path
        from orchardnav.sim.scenario import RouteSpec

        try:
            spec = RouteSpec(**meta["route"])
        except (TypeError, ValueError) as exc:
            raise UserError(f"/orchardnav/meta: invalid route: {exc}") from None
        return build_path(spec, meta.get("route_dir", ".")), "meta route"
    if record.path is not None and record.path.shape[0] >= 2:
        p = record.path
        return Path.from_samples(p[:, 0], p[:, 1], heading=p[:, 2]), "/orchardnav/path"
    return None, "none (estimate only)"


def replay_record(
    record: Any,
    reference: Path | None = None,
    method: str | None = None,
    control_hz: float | None = None,
    vehicle: Any = None,
) -> RecordReplay:
    """Run a fresh Navigator over a record's inputs as the vehicle ran them.

    Inputs with one stamp go in the order encoders, GNSS, command. Commands are issued at
    the record's command stamps (or, without any, at ``control_hz`` / the record's control
    rate from the first input on, when a path is known); without a path the Navigator only
    estimates. The commands and estimates are compared with the record's own.
    """
    from orchardnav.geometry.angles import wrap_angle

    path, source = record_path(record, reference)
    nav = _navigator_from_meta(record.meta, path, method, vehicle)
    g, e = record.gnss, record.encoders
    if record.commands.shape[0]:
        ticks = record.commands[:, 0]
    elif path is not None:
        hz = control_hz or 1.0 / nav.params.control_period
        starts = [a[0, 0] for a in (g, e) if a.shape[0]]
        ends = [a[-1, 0] for a in (g, e) if a.shape[0]]
        t0, t1 = min(starts), max(ends)
        ticks = t0 + np.arange(int(np.floor((t1 - t0) * hz + 1e-9)) + 1) / hz
    else:
        ticks = g[:, 0]  # estimate only: one estimate per epoch
    ev_t = np.concatenate([e[:, 0], g[:, 0], ticks])
    kind = np.concatenate(
        [np.zeros(e.shape[0]), np.ones(g.shape[0]), np.full(ticks.size, 2)]
    ).astype(np.int8)
    src = np.concatenate([np.arange(e.shape[0]), np.arange(g.shape[0]), np.arange(ticks.size)])
    order = np.lexsort((kind, ev_t))
    r = nav.estimator.n_models
    K = ticks.size
    cmds = np.zeros((K, 2))
    pose = np.full((K, 3), np.nan)
    cov = np.full((K, 3, 3), np.nan)
    mus = np.full((K, r), np.nan)
    for j in order:
        i = int(src[j])
        if kind[j] == 0:
            nav.add_encoders(float(e[i, 0]), float(e[i, 1]), float(e[i, 2]))
        elif kind[j] == 1:
            t, x, y, hd, fx, hacc, hdacc = (float(v) for v in g[i])
            nav.add_gnss(t, x, y, heading=hd, fix=int(fx), h_acc=hacc, heading_acc=hdacc)
        else:
            c = nav.command(float(ticks[i]))
            cmds[i] = (c.omega_left, c.omega_right)
            est = nav.estimate()
            if est is not None:
                pose[i], cov[i], mus[i] = est.pose, est.covariance, est.mode_probabilities
    cmd_diff = pose_diff = math.nan
    compared = 0
    if record.commands.shape[0]:
        cmd_diff = float(np.max(np.abs(cmds - record.commands[:, 1:]))) if K else math.nan
        compared = K
    if record.odometry.shape[0] and K:
        at = {round(float(t) * 1e9): k for k, t in enumerate(ticks)}
        rows = [(at[round(float(o[0]) * 1e9)], o) for o in record.odometry
                if round(float(o[0]) * 1e9) in at]  # fmt: skip
        if rows:
            ks = np.array([k for k, _ in rows])
            rec = np.array([o[1:] for _, o in rows])
            d = pose[ks] - rec
            d[:, 2] = wrap_angle(d[:, 2])
            pose_diff = float(np.nanmax(np.abs(d)))
    counters = nav.counters.as_dict()
    return RecordReplay(
        record, ticks, cmds, pose, cov, list(nav.estimator.model_names), mus, cmd_diff,
        pose_diff, compared, nav.method.name, source, counters,
    )  # fmt: skip


__all__ = [
    "ESTIMATE_COLUMNS",
    "RecordReplay",
    "ReplayResult",
    "read_encoder_csv",
    "record_path",
    "replay_log",
    "replay_record",
]
