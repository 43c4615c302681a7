"""The watchdog state machine (pure: explicit time stamps, no threads)."""

from __future__ import annotations

import math

import pytest

from orchardnav.node.watchdog import (
    ARMED,
    DISARMED,
    SHUTDOWN,
    TRIPPED,
    Inputs,
    Watchdog,
    WatchdogParams,
)

P = WatchdogParams(fix_max_age=0.5, encoder_max_age=0.25, enable_timeout=0.5)


def ok(t: float, **kw) -> Inputs:
    d = {"has_estimate": True, "t_fix": t - 0.1, "t_encoders": t - 0.05, "integrity_stop": False}
    d.update(kw)
    return Inputs(t, **d)


def armed_at(t: float = 1.0) -> Watchdog:
    w = Watchdog(P)
    w.enable(t, True)
    assert w.step(ok(t)) and w.state == ARMED
    return w


def test_starts_disarmed_and_arms_only_on_an_enable_edge() -> None:
    w = Watchdog(P)
    assert not w.step(ok(1.0)) and w.state == DISARMED
    w.enable(1.0, True)
    assert w.step(ok(1.0)) and w.state == ARMED


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"has_estimate": False}, "no estimate"),
        ({"t_fix": 2.0 - 0.51}, "fix stale"),
        ({"t_fix": math.nan}, "fix stale"),
        ({"t_encoders": 2.0 - 0.26}, "encoders stale"),
        ({"integrity_stop": True}, "integrity stop"),
    ],
)
def test_each_fault_trips_and_latches(change: dict, reason: str) -> None:
    w = armed_at(1.9)
    w.enable(2.0, True)
    assert not w.step(ok(2.0, **change))
    assert w.state == TRIPPED and reason in w.reason
    # the cause goes away, the deadman is still held: stays stopped (latched)
    w.enable(2.1, True)
    assert not w.step(ok(2.1)) and w.state == TRIPPED
    # release and press again: runs
    w.enable(2.2, False)
    assert not w.step(ok(2.2))
    w.enable(2.3, True)
    assert w.step(ok(2.3)) and w.state == ARMED


def test_enable_false_or_silent_trips() -> None:
    w = armed_at(1.0)
    w.enable(1.1, False)
    assert not w.step(ok(1.1)) and "enable dropped" in w.reason
    w = armed_at(1.0)
    assert w.step(ok(1.4))  # within enable_timeout
    assert not w.step(ok(1.51)) and w.state == TRIPPED  # deadman silent > 0.5 s
    w.enable(1.6, True)  # comes back true: not an explicit enable
    assert not w.step(ok(1.6))


def test_an_edge_while_a_fault_holds_is_refused_and_counted() -> None:
    w = Watchdog(P)
    w.enable(1.0, True)
    assert not w.step(ok(1.0, has_estimate=False))
    assert w.refused == 1 and "refused" in w.reason
    assert not w.step(ok(1.1))  # the edge was used up
    w.enable(1.2, False)
    w.enable(1.3, True)
    assert w.step(ok(1.3))


def test_shutdown_is_final() -> None:
    w = armed_at(1.0)
    w.shutdown("SIGINT")
    w.enable(1.1, False)
    w.enable(1.2, True)
    assert not w.step(ok(1.2)) and w.state == SHUTDOWN


def test_without_enable_required_it_follows_the_conditions() -> None:
    w = Watchdog(WatchdogParams(require_enable=False))
    assert w.step(ok(1.0))
    assert not w.step(ok(2.0, has_estimate=False))
    assert w.step(ok(3.0))
