"""Writing the recorded time series as CSV files (full precision, ``%.17g``), optionally
in one worker process while the caller goes on.

Formatting floats is the cost: the default ``orchardnav run`` records 12 series of 9,685
rows x 48 columns, about 0.4 s a file, 5 s in all (docs/speed.md). :func:`start` hands
them to one joblib (loky) worker process, a task per file, and returns at once; the
caller makes its plots and report meanwhile and then calls :meth:`Pending.wait`, which
writes the files the worker has not started and re-raises what the worker raised (an
``OSError`` such as a full disk). The files are the same either way.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

#: fewer files than this are written here (a worker's start would cost more than it saves)
MIN_BACKGROUND = 4

Job = tuple[str, str, np.ndarray]  # (path, header line, (K, C) values)


#: rows formatted per ``%`` operation (one format string for the block: no per-row call)
_BLOCK_ROWS = 256


def write_csv(path: str, header: str, values: np.ndarray) -> None:
    """One CSV file: the header line, then the rows of the (K, C) ``values`` at full
    precision (``%.17g``). The bytes of ``np.savetxt(path, values, fmt="%.17g",
    delimiter=",", header=header, comments="")``, in three quarters of its time: the
    values go to Python floats at once and a block of rows is one formatting operation."""
    k, c = values.shape
    line = ",".join(["%.17g"] * c) + "\n"
    flat = values.ravel().tolist()
    with open(path, "w", encoding="utf-8") as fh:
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
