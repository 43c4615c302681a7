"""Writing the recorded time series as CSV files (``.csv`` or gzip ``.csv.gz``, 10
significant digits), optionally in one worker process while the caller goes on.

Formatting floats is the cost: the default ``orchardnav run`` writes 12 series of about
4,800 rows (10 Hz) x 47 columns, 0.07 s a file (0.28 s at 20 Hz and 17 digits).
:func:`start` hands them to one joblib (loky) worker process, a task per file, and
returns at once; the caller makes its plots and report meanwhile and then calls
:meth:`Pending.wait`, which writes the files the worker has not started and re-raises
what the worker raised (an ``OSError`` such as a full disk). The files are the same
either way.
"""

from __future__ import annotations

import contextlib
import gzip
import io
import math
from collections.abc import Iterator, Sequence
from typing import Any, TextIO

import numpy as np

from orchardnav.errors import UserError

#: fewer files than this are written here (a worker's start would cost more than it saves)
MIN_BACKGROUND = 4

#: significant digits of a value: a relative rounding error of at most 5e-10 (0.5 um at
#: 1 km, 5e-13 rad on 1 mrad), far below any simulated noise; integers up to 1e10 exact
DIGITS = 10

#: the series file formats (file name endings)
FORMATS = ("csv", "csv.gz")

#: gzip level of ``.csv.gz`` files: 10 % bigger than level 6 in a seventh of its time
GZIP_LEVEL = 1

Job = tuple[str, str, np.ndarray]  # (path, header line, (K, C) values)


#: rows formatted per ``%`` operation (one format string for the block: no per-row call)
_BLOCK_ROWS = 256


def series_every(control_hz: float, rate_hz: float, option: str = "--series-rate") -> int:
    """The k of a series rate [Hz]: every k-th control period is written (the first one
    included). ``rate_hz`` must be ``control_hz`` / k for a whole k >= 1 (to 1e-4),
    else :class:`UserError` naming ``option``."""
    k = control_hz / rate_hz if rate_hz > 0 else math.nan  # NaN rate: NaN
    if not (math.isfinite(k) and round(k) >= 1 and abs(k - round(k)) <= 1e-4 * k):
        rates = ", ".join(f"{control_hz / j:.4g}" for j in range(1, 6))
        raise UserError(
            f"{option} {rate_hz:g}: give the control rate {control_hz:g} Hz divided by a "
            f"whole number ({rates}, ... Hz)"
        )
    return round(k)


def check_format(fmt: str, option: str = "--series-format") -> str:
    """``fmt`` if it is one of :data:`FORMATS`, else :class:`UserError` naming ``option``."""
    if fmt not in FORMATS:
        raise UserError(f"{option} {fmt}: give one of {', '.join(FORMATS)}")
    return fmt


@contextlib.contextmanager
def _text_file(path: str) -> Iterator[TextIO]:
    """``path`` open for writing text; ending in ``.gz``: gzip at :data:`GZIP_LEVEL`,
    with neither a time stamp nor a name in its header (the same bytes on every run)."""
    if not path.endswith(".gz"):
        with open(path, "w", encoding="utf-8") as fh:
            yield fh
        return
    with (
        open(path, "wb") as raw,
        gzip.GzipFile("", "wb", GZIP_LEVEL, fileobj=raw, mtime=0) as gz,
        io.TextIOWrapper(gz, encoding="utf-8") as fh,
    ):
        yield fh


def write_csv(path: str, header: str, values: np.ndarray, digits: int = DIGITS) -> None:
    """One CSV file (gzip-compressed if ``path`` ends in ``.gz``): the header line, then
    the rows of the (K, C) ``values`` at ``digits`` significant digits (17: exact). The
    bytes of ``np.savetxt(path, values, fmt=f"%.{digits}g", delimiter=",",
    header=header, comments="")``, in three quarters of its time: the values go to Python
    floats at once and a block of rows is one formatting operation."""
    k, c = values.shape
    line = ",".join([f"%.{digits}g"] * c) + "\n"
    flat = values.ravel().tolist()
    with _text_file(path) as fh:
        fh.write(header + "\n")
        for r0 in range(0, k, _BLOCK_ROWS):
            r1 = min(k, r0 + _BLOCK_ROWS)
            fh.write((line * (r1 - r0)) % tuple(flat[r0 * c : r1 * c]))


def write_all(jobs: Sequence[Job]) -> None:
    for path, header, values in jobs:
        write_csv(path, header, values)


class Pending:
    """CSV files handed to a worker, one task each (none: written already)."""

    def __init__(self, tasks: Sequence[tuple[Any, Job]] = ()) -> None:
        self._tasks = list(tasks)

    def wait(self) -> None:
        """Write here the files the worker has not started (from the last one back), wait
        for the others; re-raises the worker's exception."""
        tasks, self._tasks = self._tasks, []
        for fut, job in reversed(tasks):
            if fut.cancel():
                write_csv(*job)
        for fut, _ in tasks:
            if not fut.cancelled():
                fut.result()


def start(jobs: Sequence[Job], background: bool = True) -> Pending:
    """Write ``jobs``: by one worker process when ``background`` and there are at least
    :data:`MIN_BACKGROUND` of them and more than one core (until :meth:`Pending.wait`, which
    takes over the files not started), else here, now."""
    import os

    if not background or len(jobs) < MIN_BACKGROUND or (os.cpu_count() or 1) < 2:
        write_all(jobs)
        return Pending()
    from joblib.externals.loky import get_reusable_executor

    ex = get_reusable_executor(max_workers=1)
    return Pending([(ex.submit(write_csv, *job), job) for job in jobs])
