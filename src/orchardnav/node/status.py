"""The one-line live status (rewritten in place when stdout is a TTY)."""

from __future__ import annotations

import math
from typing import Any, TextIO

_COL = {"go": "\033[32m", "slow": "\033[33m", "stop": "\033[31m"}
_RST = "\033[0m"


def status_line(
    t: float,
    fix: str,
    fix_age: float,
    e_y: float,
    mode: str,
    left: float,
    right: float,
    status: str,
    watchdog: str,
    reason: str,
    colour: bool = True,
) -> str:
    """One line: fix type and age [s], e_y [m], most likely mode, command [rad/s],
    integrity status, watchdog state (and why)."""
    age = f"{fix_age:.2f}s" if math.isfinite(fix_age) else "-"
    ey = f"{e_y:+.3f} m" if math.isfinite(e_y) else "-"
    st = f"{_COL.get(status, '')}{status}{_RST}" if colour else status
    wd = watchdog + (f" ({reason})" if reason else "")
    cmd = f"{left:+.2f}/{right:+.2f} rad/s"
    return f"fix {fix} {age} | e_y {ey} | mode {mode} | cmd {cmd} | {st} | {wd}"


class StatusLine:
    """Writes :func:`status_line` over itself (``\\r``) at most ``hz`` times a second."""

    def __init__(self, stream: TextIO, hz: float = 4.0) -> None:
        self.stream = stream
        self.period = 1.0 / hz
        self.t_last = -math.inf
        self.width = 0

    def update(self, t: float, **kw: Any) -> None:
        if t - self.t_last < self.period:
            return
        self.t_last = t
        s = status_line(t, **kw)
        pad = max(0, self.width - len(s))
        self.width = len(s)
        self.stream.write("\r" + s + " " * pad)
        self.stream.flush()

    def close(self) -> None:
        if self.width:
            self.stream.write("\n")
            self.stream.flush()
