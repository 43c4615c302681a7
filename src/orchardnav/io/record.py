"""The common record every log reader returns: :class:`GnssLog` (and :class:`EncoderLog`).

One row per receiver epoch, as named numpy arrays (SI units, radians, ENU yaw):

============  =====================================================================
field         meaning
============  =====================================================================
t             float s. UTC seconds since the Unix epoch when a date is known
              (``time_base == "unix"``); otherwise see :attr:`GnssLog.time_base`.
lat, lon      deg, WGS-84 (NaN when unknown).
height        m, ellipsoidal when the source gives it (NMEA: GGA altitude + geoid
              separation; UBX: ``height``; NavSatFix: ``altitude``), NaN if unknown.
fix           int, :class:`~orchardnav.sensors.fix.FixType` code (0 none .. 4 RTK fixed).
h_acc         m, the receiver's own horizontal accuracy, as a 1-sigma *radial*
              (DRMS) figure: ``sqrt(sigma_e**2 + sigma_n**2)``; per-axis sigma is about
              ``h_acc / sqrt(2)``. NaN if unknown.
heading       rad, ENU yaw (counter-clockwise from east) of a dual-antenna heading,
              ``wrap(pi/2 - radians(azimuth) + mounting_offset)``; NaN when absent.
heading_acc   rad, 1-sigma heading accuracy; NaN if unknown.
n_sats        int, satellites used; -1 if unknown.
hdop          horizontal dilution of precision; NaN if unknown.
============  =====================================================================

Optional arrays (``None`` when the source has none): ``x``, ``y`` (m, ENU coordinates
given directly, e.g. by a CSV log in a local frame), ``speed`` (m/s over ground),
``course`` (rad, ENU yaw of the velocity vector).

Rows whose ``fix`` is NONE may still carry coordinates (e.g. dead reckoning, GGA
quality 6, is kept as sent); use :attr:`GnssLog.valid` to select position epochs.
Arrays are read-only; :meth:`GnssLog.select` returns a new log.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from orchardnav.errors import UserError
from orchardnav.sensors.fix import FixType

#: The core per-epoch arrays, always present, in CSV column order.
CORE_FIELDS: tuple[str, ...] = (
    "t",
    "lat",
    "lon",
    "height",
    "fix",
    "h_acc",
    "heading",
    "heading_acc",
    "n_sats",
    "hdop",
)
#: Optional per-epoch arrays (``None`` when the source has none).
OPTIONAL_FIELDS: tuple[str, ...] = ("x", "y", "speed", "course")
ARRAY_FIELDS: tuple[str, ...] = CORE_FIELDS + OPTIONAL_FIELDS
_INT_FIELDS = frozenset({"fix", "n_sats"})

#: Values of :attr:`GnssLog.time_base`.
TIME_BASES = {
    "unix": "UTC seconds since 1970-01-01",
    "time_of_day": "UTC seconds since midnight of the first day of the log (no date known)",
    "gps_week": "GPS seconds since the start of the first GPS week of the log (no UTC known)",
    "as_given": "the time column of the file, unchanged",
}


def _ro(a: NDArray[Any]) -> NDArray[Any]:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class GnssLog:
    """GNSS epochs from one log (see the module docstring for units and conventions).

    Build one with :meth:`from_columns` when only some columns are known.
    """

    t: NDArray[np.float64]
    lat: NDArray[np.float64]
    lon: NDArray[np.float64]
    height: NDArray[np.float64]
    fix: NDArray[np.int64]
    h_acc: NDArray[np.float64]
    heading: NDArray[np.float64]
    heading_acc: NDArray[np.float64]
    n_sats: NDArray[np.int64]
    hdop: NDArray[np.float64]
    source: str = ""
    bad_lines: int = 0
    skipped: dict[str, int] = field(default_factory=dict)
    time_base: str = "unix"
    x: NDArray[np.float64] | None = None
    y: NDArray[np.float64] | None = None
    speed: NDArray[np.float64] | None = None
    course: NDArray[np.float64] | None = None
    notes: tuple[str, ...] = ()
    """What the reader decided (e.g. which CSV column went to which field); printed."""
    sentences: tuple[str, ...] = ()
    """Per epoch, the sentence types that formed it (NMEA: e.g. ``"GGA+RMC"``); empty
    when the reader does not say (UBX, CSV, bags)."""

    def __post_init__(self) -> None:
        n = np.asarray(self.t).shape[0] if np.ndim(self.t) else -1
        if n < 0:
            raise ValueError("GnssLog.t must be a 1-D array")
        for name in ARRAY_FIELDS:
            value = getattr(self, name)
            if value is None:
                if name in CORE_FIELDS:
                    raise ValueError(f"GnssLog.{name} is required")
                continue
            dtype = np.int64 if name in _INT_FIELDS else np.float64
            arr = np.array(value, dtype=dtype)  # always a private copy
            if arr.shape != (n,):
                raise ValueError(f"GnssLog.{name} has shape {arr.shape}, expected ({n},)")
            object.__setattr__(self, name, _ro(arr))
        if n and (self.fix.min() < FixType.NONE or self.fix.max() > FixType.RTK_FIXED):
            raise ValueError("GnssLog.fix holds a value that is not a FixType code")
        if (self.x is None) != (self.y is None):
            raise ValueError("GnssLog.x and GnssLog.y must be given together")
        if self.time_base not in TIME_BASES:
            raise ValueError(f"GnssLog.time_base must be one of {sorted(TIME_BASES)}")
        object.__setattr__(self, "skipped", dict(self.skipped))
        object.__setattr__(self, "notes", tuple(str(n) for n in self.notes))
        object.__setattr__(self, "sentences", tuple(str(k) for k in self.sentences))
        if self.sentences and len(self.sentences) != n:
            raise ValueError(f"GnssLog.sentences has {len(self.sentences)} entries, expected {n}")
        object.__setattr__(self, "bad_lines", int(self.bad_lines))

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_columns(
        cls,
        t: ArrayLike,
        *,
        source: str = "",
        bad_lines: int = 0,
        skipped: Mapping[str, int] | None = None,
        time_base: str = "unix",
        notes: tuple[str, ...] = (),
        **columns: ArrayLike | None,
    ) -> GnssLog:
        """Build a log from the columns that are known; the others are filled.

        Missing float columns become NaN, ``fix`` becomes NONE, ``n_sats`` -1;
        missing optional columns (x, y, speed, course) stay ``None``.
        """
        unknown = set(columns) - set(ARRAY_FIELDS)
        if unknown:
            raise TypeError(f"unknown GnssLog column(s): {sorted(unknown)}")
        t_arr = np.asarray(t, dtype=float).reshape(-1)
        n = t_arr.shape[0]
        kw: dict[str, Any] = {}
        for name in CORE_FIELDS[1:]:
            value = columns.get(name)
            if value is None:
                fill = {"fix": int(FixType.NONE), "n_sats": -1}.get(name, np.nan)
                value = np.full(n, fill)
            kw[name] = value
        for name in OPTIONAL_FIELDS:
            kw[name] = columns.get(name)
        return cls(
            t=t_arr,
            source=source,
            bad_lines=bad_lines,
            skipped=dict(skipped or {}),
            time_base=time_base,
            notes=notes,
            **kw,
        )

    # ------------------------------------------------------------------ basic access
    def __len__(self) -> int:
        return int(self.t.shape[0])

    def __repr__(self) -> str:
        return (
            f"GnssLog(source={self.source!r}, epochs={len(self)}, "
            f"time_base={self.time_base!r}, bad_lines={self.bad_lines})"
        )

    @property
    def has_geodetic(self) -> bool:
        """True when at least one epoch has a finite latitude and longitude."""
        return bool(np.any(np.isfinite(self.lat) & np.isfinite(self.lon)))

    @property
    def valid(self) -> NDArray[np.bool_]:
        """Position epochs: a fix better than NONE and finite lat/lon (or x/y)."""
        pos = np.isfinite(self.lat) & np.isfinite(self.lon)
        if self.x is not None and self.y is not None:
            pos |= np.isfinite(self.x) & np.isfinite(self.y)
        return pos & (self.fix > FixType.NONE)

    def select(self, mask: ArrayLike) -> GnssLog:
        """A new log with the rows picked by a boolean mask or an index array."""
        idx = np.asarray(mask)
        if idx.dtype == bool and idx.shape != (len(self),):
            raise ValueError(f"mask has shape {idx.shape}, expected ({len(self)},)")
        kw: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ARRAY_FIELDS and value is not None:
                value = value[idx]
            elif f.name == "sentences" and value:
                value = tuple(np.asarray(value, dtype=object)[idx])
            kw[f.name] = value
        return GnssLog(**kw)

    # ------------------------------------------------------------------ geometry
    def datum(self) -> tuple[float, float, float]:
        """(lat0, lon0, h0) of the first RTK-fixed epoch, else of the first valid epoch.

        ``h0`` is 0.0 when that epoch has no height. Raises :class:`UserError` when the
        log has no geodetic position epoch.
        """
        geo = np.isfinite(self.lat) & np.isfinite(self.lon) & (self.fix > FixType.NONE)
        for candidates in (geo & (self.fix == FixType.RTK_FIXED), geo):
            idx = np.flatnonzero(candidates)
            if idx.size:
                i = int(idx[0])
                h = float(self.height[i])
                return float(self.lat[i]), float(self.lon[i]), h if math.isfinite(h) else 0.0
        raise UserError(f"{self.source or 'log'}: no geodetic position epoch to use as datum")

    def to_enu(
        self,
        lat0: float | None = None,
        lon0: float | None = None,
        h0: float | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """ENU coordinates (e, n, u) [m] of every epoch about the datum (lat0, lon0, h0).

        The datum defaults to :meth:`datum`. Conversion goes through pymap3d
        (:func:`orchardnav.geometry.frames.geodetic_to_enu`). Epochs without a height
        are converted at ``h0`` (their horizontal position is still right to well below a
        millimetre over a field) and get ``u = NaN``. A log that carries only ``x``/``y``
        (already ENU, no lat/lon) returns ``(x, y, height)`` and ignores the datum.
        """
        if not self.has_geodetic:
            if self.x is not None and self.y is not None:
                return self.x.copy(), self.y.copy(), self.height.copy()
            raise UserError(f"{self.source or 'log'}: no position to convert to ENU")
        if lat0 is None or lon0 is None:
            d_lat, d_lon, d_h = self.datum()
            lat0 = d_lat if lat0 is None else lat0
            lon0 = d_lon if lon0 is None else lon0
            h0 = d_h if h0 is None else h0
        h0 = 0.0 if h0 is None else float(h0)
        from orchardnav.geometry.frames import geodetic_to_enu

        h = np.where(np.isfinite(self.height), self.height, h0)
        e, n, u = geodetic_to_enu(self.lat, self.lon, h, float(lat0), float(lon0), h0)
        e = np.atleast_1d(np.asarray(e, dtype=float))
        n = np.atleast_1d(np.asarray(n, dtype=float))
        u = np.where(np.isfinite(self.height), np.atleast_1d(np.asarray(u, dtype=float)), np.nan)
        return e, n, u

    # ------------------------------------------------------------------ output
    def columns(self) -> dict[str, NDArray[Any]]:
        """All present arrays by name (core first, then optional ones that are not None)."""
        out: dict[str, NDArray[Any]] = {}
        for name in ARRAY_FIELDS:
            value = getattr(self, name)
            if value is not None:
                out[name] = value
        return out

    def to_csv(self, path: str | os.PathLike[str]) -> Path:
        """Write one row per epoch, with a header of field names, in SI units.

        ``fix`` is written as its FixType code, unknown values as ``nan`` (``-1`` for
        ``n_sats``); floats with full precision (``repr``) so :func:`read_csv` gives the
        same numbers back.
        """
        path = Path(path)
        cols = self.columns()
        names = list(cols)
        try:
            with path.open("w", newline="", encoding="utf-8") as fh:
                w = csv.writer(fh)
                w.writerow(names)
                for i in range(len(self)):
                    w.writerow([_fmt(cols[c][i]) for c in names])
        except OSError as exc:
            raise UserError(f"{path}: cannot write ({exc.strerror or exc})") from None
        return path

    def summary(self) -> dict[str, Any]:
        """What is in the log, as JSON-ready plain Python values (NaN becomes None).

        Keys: ``source``, ``epochs``, ``position_epochs``, ``fix_types`` (counts keyed
        ``rtk_fixed``, ``rtk_float``, ``dgps``, ``single``, ``none``, always all five),
        ``heading_epochs``, ``rate_hz`` (1 / median of the positive epoch time steps),
        ``time_span_s`` (last minus first epoch, gaps included), ``max_gap_s``,
        ``start``/``end`` (``t`` of the first/last epoch), ``start_utc``/``end_utc``
        (ISO 8601, only for ``time_base == "unix"``), ``time_base``, ``bad_lines``,
        ``skipped``; ``epoch_sentences`` (epochs per combination of the sentences that
        formed them, most first, e.g. ``{"GGA+RMC": 118, "GGA": 2}``) when the reader
        says (NMEA).
        """
        n = len(self)
        counts = {ft.key: int(np.count_nonzero(self.fix == ft)) for ft in reversed(FixType)}
        t = self.t[np.isfinite(self.t)]
        dt = np.diff(np.sort(t)) if t.size > 1 else np.empty(0)
        pos_dt = dt[dt > 0]
        rate = float(1.0 / np.median(pos_dt)) if pos_dt.size else None
        out: dict[str, Any] = {
            "source": self.source,
            "epochs": n,
            "position_epochs": int(np.count_nonzero(self.valid)),
            "fix_types": counts,
            "heading_epochs": int(np.count_nonzero(np.isfinite(self.heading))),
            "rate_hz": rate,
            "time_span_s": float(t.max() - t.min()) if t.size else 0.0,
            "max_gap_s": float(dt.max()) if dt.size else 0.0,
            "start": float(t.min()) if t.size else None,
            "end": float(t.max()) if t.size else None,
            "time_base": self.time_base,
            "bad_lines": int(self.bad_lines),
            "skipped": {str(k): int(v) for k, v in sorted(self.skipped.items())},
        }
        if self.sentences:
            from collections import Counter

            by = Counter(self.sentences).most_common()  # most first, ties as first seen
            out["epoch_sentences"] = {k: int(v) for k, v in by}
        if self.notes:
            out["notes"] = list(self.notes)
        if self.time_base == "unix" and t.size:
            from datetime import UTC, datetime

            out["start_utc"] = datetime.fromtimestamp(float(t.min()), UTC).isoformat()
            out["end_utc"] = datetime.fromtimestamp(float(t.max()), UTC).isoformat()
        return out


def _fmt(v: Any) -> str:
    if isinstance(v, np.integer):
        return str(int(v))
    f = float(v)
    return "nan" if math.isnan(f) else repr(f)


@dataclass(frozen=True, eq=False)
class EncoderLog:
    """Sprocket/wheel angular speeds [rad/s] of the left and right side, one row per sample.

    ``t`` follows the same convention as :attr:`GnssLog.t` (``time_base``).
    """

    t: NDArray[np.float64]
    omega_left: NDArray[np.float64]
    omega_right: NDArray[np.float64]
    source: str = ""
    left_joint: str = ""
    right_joint: str = ""
    skipped: dict[str, int] = field(default_factory=dict)
    time_base: str = "unix"

    def __post_init__(self) -> None:
        t = _ro(np.array(self.t, dtype=float).reshape(-1))
        object.__setattr__(self, "t", t)
        for name in ("omega_left", "omega_right"):
            arr = np.array(getattr(self, name), dtype=float)
            if arr.shape != t.shape:
                raise ValueError(f"EncoderLog.{name} has shape {arr.shape}, expected {t.shape}")
            object.__setattr__(self, name, _ro(arr))
        object.__setattr__(self, "skipped", dict(self.skipped))

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def summary(self) -> dict[str, Any]:
        """Samples, joints, time span and rate (as :meth:`GnssLog.summary`)."""
        dt = np.diff(self.t) if len(self) > 1 else np.empty(0)
        pos_dt = dt[dt > 0]
        return {
            "source": self.source,
            "samples": len(self),
            "left_joint": self.left_joint,
            "right_joint": self.right_joint,
            "rate_hz": float(1.0 / np.median(pos_dt)) if pos_dt.size else None,
            "time_span_s": float(self.t[-1] - self.t[0]) if len(self) else 0.0,
            "skipped": dict(sorted(self.skipped.items())),
        }


def require_position(log: GnssLog, name: str | os.PathLike[str] | None = None) -> GnssLog:
    """Return ``log``, or raise :class:`UserError` naming the file if it has no position epoch."""
    if not np.any(log.valid):
        label = str(name) if name is not None else (log.source or "log")
        what = f"{len(log)} epoch(s)" if len(log) else "no epochs"
        extra = f", {log.bad_lines} bad line(s)" if log.bad_lines else ""
        raise UserError(f"{label}: no position fix in the log ({what}{extra})")
    return log


__all__ = [
    "ARRAY_FIELDS",
    "CORE_FIELDS",
    "OPTIONAL_FIELDS",
    "TIME_BASES",
    "EncoderLog",
    "GnssLog",
    "require_position",
]
