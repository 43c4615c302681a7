"""The wall time of this process since it started [s], for the time a command prints.

On Linux the origin is the process's start as the kernel records it (``/proc/self/stat``
field 22, in clock ticks of 10 ms since boot, against ``CLOCK_BOOTTIME``): the
interpreter's start-up and every import count. Elsewhere (or if ``/proc`` cannot be read)
the origin is the import of the ``orchardnav`` package.
"""

from __future__ import annotations

import os
import time

from orchardnav import _IMPORTED

#: field 22 of /proc/PID/stat (starttime) as an index into the fields after ``comm``
_STARTTIME = 22 - 3


def process_start_age() -> float | None:
    """Seconds since the kernel started this process, or None where it cannot be read
    (no ``/proc``, no ``CLOCK_BOOTTIME``)."""
    try:
        with open("/proc/self/stat", encoding="ascii") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()  # comm may hold spaces and ')'
        ticks = int(fields[_STARTTIME])
        now = time.clock_gettime(time.CLOCK_BOOTTIME)
        age = now - ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError, AttributeError):
        return None
    return age if age >= 0.0 else None


def since_start() -> float:
    """Wall time [s] since this process started (:func:`process_start_age`), else since
    the package's import."""
    age = process_start_age()
    return time.monotonic() - _IMPORTED if age is None else age


__all__ = ["process_start_age", "since_start"]
