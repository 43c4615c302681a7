"""Reader options from the command line: ``--columns``, CSV units, a time window.

* :func:`parse_columns` reads ``"t=time,fix=fix_quality,heading=heading_deg"`` into the
  ``columns`` mapping of :func:`orchardnav.io.csvlog.read_csv`.
* :func:`reader_options` gathers the CSV options that were given (``None`` = not given,
  so :func:`orchardnav.io.detect.read_log` can refuse an option that does not apply to
  the log's format).
* :func:`time_window` keeps the epochs in ``[from, until]``; either bound is seconds (in
  the log's own time base) or an ISO 8601 time (only for a log in UTC Unix time).
* :class:`LogOptions` holds the log options of one command line (``inspect``,
  ``evaluate``, ``replay``) and :func:`read_track` reads a log with them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from orchardnav.errors import UserError
from orchardnav.io.record import GnssLog


def parse_columns(spec: str | None) -> dict[str, str] | None:
    """``"field=column,..."`` -> ``{field: column}``; None for None or an empty string."""
    if spec is None or not spec.strip():
        return None
    out: dict[str, str] = {}
    for part in spec.split(","):
        if not part.strip():
            continue
        field, sep, col = part.partition("=")
        if not sep or not field.strip() or not col.strip():
            raise UserError(f"--columns: {part.strip()!r} is not FIELD=COLUMN (e.g. t=time)")
        out[field.strip()] = col.strip()
    return out


def reader_options(
    columns: str | None = None,
    fix_codes: str | None = None,
    heading_unit: str | None = None,
    time_base: str | None = None,
    crs: str | None = None,
) -> dict[str, Any]:
    """Keyword options for :func:`~orchardnav.io.detect.read_log` (only those given)."""
    opts = {
        "columns": parse_columns(columns),
        "fix_codes": fix_codes,
        "heading_unit": heading_unit,
        "time_base": time_base,
        "crs": crs,
    }
    return {k: v for k, v in opts.items() if v is not None}


def _bound(text: str, log: GnssLog, flag: str) -> float:
    from orchardnav.io.csvlog import iso_to_unix

    s = text.strip()
    try:
        return float(s)
    except ValueError:
        pass
    try:
        v = iso_to_unix(s)
    except ValueError:
        raise UserError(f"{flag} {text!r}: not seconds or an ISO 8601 time") from None
    if log.time_base != "unix":
        raise UserError(
            f"{flag} {text!r}: an ISO time needs a log in UTC time, but {log.source} is in "
            f"{log.time_base!r} time; give seconds"
        )
    return v


def time_window(log: GnssLog, start: str | None = None, until: str | None = None) -> GnssLog:
    """The epochs of ``log`` with ``start <= t <= until`` (a bound that is None is open).

    A window without any epoch is a :class:`UserError` naming the log's time span.
    """
    if start is None and until is None:
        return log
    import numpy as np

    lo = -math.inf if start is None else _bound(start, log, "--from")
    hi = math.inf if until is None else _bound(until, log, "--until")
    keep = (log.t >= lo) & (log.t <= hi)
    if not keep.any():
        span = f"{log.t.min():.3f} .. {log.t.max():.3f} s" if len(log) else "empty"
        raise UserError(f"{log.source}: no epoch between --from and --until (the log: {span})")
    out = log.select(np.flatnonzero(keep))
    note = f"time window: {int(keep.sum())} of {len(log)} epochs kept"
    return GnssLog(**{**{f: getattr(out, f) for f in out.__dataclass_fields__},
                      "notes": (*out.notes, note)})  # fmt: skip


@dataclass(frozen=True)
class LogOptions:
    """The log-reading options of one command line (None = not given)."""

    columns: str | None = None
    fix_codes: str | None = None
    heading_unit: str | None = None
    time_base: str | None = None
    start: str | None = None
    until: str | None = None
    crs: str | None = None

    def reader(self, fmt: str | None) -> dict[str, Any]:
        """Keyword options for read_log; CSV-only options refused for other formats."""
        opts = reader_options(
            self.columns, self.fix_codes, self.heading_unit, self.time_base, self.crs
        )
        if fmt is not None and fmt != "csv" and "crs" in opts:
            opts.pop("crs")  # --crs then applies to the reference only
        return opts


def read_track(path: Path, fmt: str | None, opts: LogOptions) -> GnssLog:
    """Read a log (``fmt``: its format, None = detected) with the command-line options and
    the time window. The reader's notes (which CSV column went where, what was ignored:
    ``log.notes``) are printed by the command with its result, so that an error stays
    one line."""
    from orchardnav.io.detect import detect_format, read_log

    found = fmt.lower() if fmt else detect_format(path)
    log = read_log(path, fmt=found, **opts.reader(found))
    return time_window(log, opts.start, opts.until)


__all__ = ["LogOptions", "parse_columns", "read_track", "reader_options", "time_window"]
