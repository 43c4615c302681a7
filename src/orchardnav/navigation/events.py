"""The numpy reference of the event steps of ``NavigationPipeline`` (the checks of the
``encoders`` and ``gnss`` events before the estimator runs).

Each event of the pipeline is written once (navigation/pipeline.py); the numeric steps it
calls come from the backend (``kernels.backends``): :class:`ReferenceEvents` here, or the
compiled ``kernels.events.CompiledEvents`` with the same calls and the same results
(``kernels.pipeline_nb.encoder_event``, ``gnss_event``, ``gnss_masks``). A backend may
also offer the whole event in one call for an estimator it runs (``encoder_step``,
``gnss_step``; None here: the pipeline composes the steps). tests/test_kernels.py
compares both backends.

The tuples returned (as the kernels'): ``encoder_event`` (u (N, 2) the readings as
checked, ok (N,) taken, go (N,) to predict, dt (N,) [s] to predict over, k_all the number
of prediction steps when every vehicle predicts over one interval (else 0), counts (7, N)
by ``COUNTER_NAMES`` row, any count, has_estimate (N,), jump (N,) estimates dropped by a
time jump, t_filter (N,), held reading (N, 2), t_enc (N,) after the event);
``gnss_event`` (t (N,) as applied, ok, go, dt, k_all, counts, any count, has_estimate,
jump, t_filter, t_gnss); ``gnss_masks`` (position present, invalid position of an epoch
taken, start, update (N,) each, any invalid, any start, any update).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from orchardnav._types import Array, BoolArray
from orchardnav.sensors.encoders import check_speeds

if TYPE_CHECKING:
    from orchardnav.navigation.pipeline import NavigationPipeline
    from orchardnav.sensors.measurements import GnssBatch

# rows of the event counts (navigation.pipeline.COUNTER_NAMES; pipeline_nb's C_* rows)
OUT_OF_ORDER, DUPLICATE, NON_FINITE, IMPLAUSIBLE, TIME_JUMP = 0, 1, 2, 5, 6
N_EVENT_COUNTS = 7  # every counter but the gyro's (last)


class Advance(NamedTuple):
    """The checks of a prediction to t (before it runs), N vehicles."""

    ok: BoolArray  # the time of the estimate moves to t
    go: BoolArray  # the estimate is predicted
    dt: Array  # [s] the interval predicted over (0: none)
    k_all: int  # prediction steps when every vehicle predicts over one interval, else 0
    has_estimate: BoolArray  # after the checks (a long jump drops the estimate)
    jump: BoolArray  # the estimates dropped
    back: BoolArray  # t older than the filter time (out of order)


def advance_checks(
    t: Array, mask: BoolArray, t_filter: Array, has_estimate: BoolArray, max_gap: float,
    max_step: float,
) -> Advance:  # fmt: skip
    """The checks of a prediction of the vehicles in ``mask`` to t [s]: out of order
    against ``t_filter`` [s], no dead-reckoning across a forward jump longer than
    ``max_gap`` [s] (the estimate is dropped), the intervals and (``max_step`` [s] the
    longest step) the common number of steps."""
    back = mask & np.isfinite(t_filter) & (t < t_filter)
    ok = mask & ~back
    fin = np.isfinite(t_filter)
    dt = np.where(ok & fin, t - np.where(fin, t_filter, t), 0.0)
    jump = ok & has_estimate & (dt > max_gap)
    if jump.any():
        has_estimate = has_estimate & ~jump
        dt = np.where(jump, 0.0, dt)
    go = ok & has_estimate & (dt > 0)
    k_all = 0
    if go.size and go.all() and (dt == dt[0]).all():
        k_all = int(np.ceil(dt[0] / max_step - 1e-9))
    return Advance(ok, go, dt, k_all, has_estimate, jump, back)


def stale(t: Array, last: Array, mask: BoolArray, counts: Array) -> BoolArray:
    """The elements of ``mask`` whose t is not after ``last`` (counted in ``counts``:
    duplicate or out of order)."""
    old = mask & (t <= last)
    counts[DUPLICATE] += old & (t == last)
    counts[OUT_OF_ORDER] += old & (t < last)
    return old


class ReferenceEvents:
    """The event steps of one pipeline by numpy (read from the pipeline at each call)."""

    #: the whole events in one call: none (the pipeline composes the steps)
    encoder_step: Any = None
    gnss_step: Any = None

    def __init__(self, pipe: NavigationPipeline) -> None:
        self._pipe = pipe

    def _advance(self, t: Array, m: BoolArray, counts: Array) -> Advance:
        p = self._pipe
        adv = advance_checks(t, m, p.t_filter, p.has_estimate, p.params.max_gap, p.params.max_step)
        counts[OUT_OF_ORDER] += adv.back
        counts[TIME_JUMP] += adv.jump
        return adv

    def encoder_event(self, t: Array, u: Array, m: BoolArray) -> tuple:
        """The checks of sprocket speeds u (N, 2) [rad/s] at t (N,) [s] for the vehicles
        ``m`` (``pipeline_nb.encoder_event``; the drive model's state is updated)."""
        p = self._pipe
        counts = np.zeros((N_EVENT_COUNTS, p.n), dtype=np.int64)
        bad = m & ~(np.isfinite(t) & np.all(np.isfinite(u), axis=1))
        counts[NON_FINITE] += bad
        m = m & ~bad
        m = m & ~stale(t, p.t_enc, m, counts)
        tol = p.method.estimator.encoder_tolerance
        if tol is not None:
            chk = m & np.isfinite(p.t_enc) & np.isfinite(p.cmd_t[:, -1])
            if chk.any():
                exp = np.zeros((p.n, 2))
                exp[chk] = p._drive_expected(p.t_enc, t, chk)
                checked, implausible = check_speeds(u, exp, tol)
                one = chk & (np.sum(implausible, axis=1) == 1)
                u = np.where(one[:, None], checked, u)
                counts[IMPLAUSIBLE] += one
        a = self._advance(t, m, counts)
        t_filter = np.where(a.ok, t, p.t_filter)
        held = np.where(a.ok[:, None], u, p.u)
        t_enc = np.where(a.ok, t, p.t_enc)
        return (u, a.ok, a.go, a.dt, a.k_all, counts, bool(counts.any()), a.has_estimate,
                a.jump, t_filter, held, t_enc)  # fmt: skip

    def gnss_event(self, t: Array, arrived: BoolArray) -> tuple:
        """The checks of a GNSS epoch at t (N,) [s] for the vehicles ``arrived``
        (``pipeline_nb.gnss_event``): a slightly late epoch is applied at the filter time."""
        p = self._pipe
        counts = np.zeros((N_EVENT_COUNTS, p.n), dtype=np.int64)
        m = np.asarray(arrived, dtype=bool)
        bad = m & ~np.isfinite(t)
        counts[NON_FINITE] += bad
        m = m & ~bad
        m = m & ~stale(t, p.t_gnss, m, counts)
        tf = p.t_filter
        late = m & np.isfinite(tf) & (tf - p.params.late_tolerance <= t) & (t < tf)
        t = np.where(late, tf, t)  # slightly late epoch: applied now
        a = self._advance(t, m, counts)
        return (t, a.ok, a.go, a.dt, a.k_all, counts, bool(counts.any()), a.has_estimate,
                a.jump, np.where(a.ok, t, tf), np.where(a.ok, t, p.t_gnss))  # fmt: skip

    def gnss_masks(self, ok: BoolArray, batch: GnssBatch) -> tuple:
        """The masks of an epoch after its prediction (``pipeline_nb.gnss_masks``)."""
        has = self._pipe.has_estimate
        pos = batch.position_present()
        finite = np.all(np.isfinite(batch.z[:, :2]), axis=1)
        invalid = ok & (batch.fix > 0) & ~finite
        start = ok & ~has & pos
        upd = ok & has & ~start
        return pos, invalid, start, upd, invalid.any(), start.any(), upd.any()


__all__ = ["Advance", "ReferenceEvents", "advance_checks", "stale"]
