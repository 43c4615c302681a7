"""The command watchdog: a pure state machine that decides whether the tracks may move.

No clock, no I/O: every call takes the time stamp ``t`` [s] of the node's clock, so the
state machine is tested without threads or sleeps.

States: ``disarmed`` (start; waits for an enable), ``armed`` (commands pass), ``tripped``
(latched after a fault; waits for a new enable), ``shutdown`` (final). A trip is latched
even when its cause goes away: the vehicle never starts by itself. Arming takes an enable
*edge* (a true enable after a false one, or the first true after start) while every
condition holds; an edge while a condition fails is refused (counted) and must be
repeated. A deadman that goes silent and comes back true is not an edge: after a trip the
operator releases (false) and presses (true) again.

=================  ==================================================  ==================
condition          trips when                                          reason
=================  ==================================================  ==================
estimate           the navigator has no estimate                       ``no estimate``
fix age            last accepted fix older than ``fix_max_age`` [s]   ``fix stale``
encoder age        last encoder reading older than                     ``encoders stale``
                   ``encoder_max_age`` [s]
integrity          the integrity monitor says ``stop`` (also           ``integrity stop``
                   end of path, no path)
enable / deadman   enable false, or no enable message for              ``enable dropped``
                   ``enable_timeout`` [s]
shutdown           SIGINT, SIGTERM, end of ``duration``                ``shutdown``
=================  ==================================================  ==================

With ``require_enable = False`` (simulation / SIL only) the machine arms itself whenever
every condition holds, and trips are not latched.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

DISARMED = "disarmed"
ARMED = "armed"
TRIPPED = "tripped"
SHUTDOWN = "shutdown"


@dataclass(frozen=True)
class WatchdogParams:
    """Ages [s] after which an input is stale; ``enable_timeout`` [s] for the deadman."""

    fix_max_age: float = 0.5
    encoder_max_age: float = 0.25
    enable_timeout: float = 0.5
    require_enable: bool = True


@dataclass(frozen=True)
class Inputs:
    """What the watchdog looks at, at time ``t`` [s] (NaN stamps: never seen)."""

    t: float
    has_estimate: bool
    t_fix: float = math.nan  # last accepted fix [s]
    t_encoders: float = math.nan  # last encoder reading [s]
    integrity_stop: bool = False


@dataclass
class Watchdog:
    """Decides, at each control tick, whether the command passes or is zeroed."""

    params: WatchdogParams = field(default_factory=WatchdogParams)
    state: str = DISARMED
    reason: str = "waiting for enable"
    trips: int = 0
    refused: int = 0
    _enable: bool = False
    _last: bool | None = None  # last enable value seen (None: none yet)
    _t_enable: float = math.nan
    _edge: bool = False

    # --- enable input -------------------------------------------------------------------
    def enable(self, t: float, value: bool) -> None:
        """An enable/deadman message at ``t`` [s] from the configured source."""
        if value and self._last is not True:
            self._edge = True  # false (or nothing yet) -> true: an explicit enable
        if not value:
            self._edge = False
        self._last = bool(value)
        self._enable = bool(value)
        self._t_enable = float(t)

    def _enable_alive(self, t: float) -> bool:
        return (
            self._enable
            and math.isfinite(self._t_enable)
            and t - self._t_enable <= self.params.enable_timeout
        )

    # --- conditions ---------------------------------------------------------------------
    def faults(self, x: Inputs) -> list[str]:
        """Reasons the tracks must not move now (empty: all conditions hold)."""
        p = self.params
        out = []
        if not x.has_estimate:
            out.append("no estimate")
        if not (math.isfinite(x.t_fix) and x.t - x.t_fix <= p.fix_max_age):
            out.append("fix stale")
        if not (math.isfinite(x.t_encoders) and x.t - x.t_encoders <= p.encoder_max_age):
            out.append("encoders stale")
        if x.integrity_stop:
            out.append("integrity stop")
        if p.require_enable and not self._enable_alive(x.t):
            out.append("enable dropped")
        return out

    def step(self, x: Inputs) -> bool:
        """Advance the state at a control tick; True when the command may pass."""
        if self.state == SHUTDOWN:
            return False
        faults = self.faults(x)
        if not self.params.require_enable:
            self.state = ARMED if not faults else DISARMED
            self.reason = ", ".join(faults)
            return not faults
        if self.state == ARMED:
            if faults:
                self.state = TRIPPED
                self.trips += 1
                self.reason = ", ".join(faults)
                self._edge = False
                return False
            return True
        # disarmed or tripped: only an enable edge with every condition holding arms
        if self._edge:
            self._edge = False
            if faults:
                self.refused += 1
                self.reason = "enable refused: " + ", ".join(faults)
                return False
            self.state = ARMED
            self.reason = ""
            return True
        if self.state == DISARMED and not math.isfinite(self._t_enable):
            self.reason = "waiting for enable" + (f" ({', '.join(faults)})" if faults else "")
        return False

    def shutdown(self, why: str = "shutdown") -> None:
        """Final state: every later command is zero."""
        self.state = SHUTDOWN
        self.reason = why
