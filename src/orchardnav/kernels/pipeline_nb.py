"""Compiled parts of the navigation pipeline's glue (numba, ``cache=True``): the
integrity monitor's step (``safety.integrity.integrity_step``), the encoder check's
drive model (``NavigationPipeline._drive_expected``), the end of the command
(``_track_command``) and the whole command of the improved Stanley controller on a path
without stops (``command_improved``), one vehicle at a time with the same operations as
the numpy reference.

The helpers called once per vehicle (or query) inside another kernel's loop allocate
nothing and return no array; they are compiled without reference counting
(``_nrt=False``) and most are ``forceinline``: numba counts a reference of every array
argument on entry and releases it on exit (atomic operations), and once inlined into a
loop those pairs were no longer pruned (``kernels/world_nb.py``, docs/speed.md).
"""

from __future__ import annotations

import math

import numpy as np

from orchardnav.kernels._numba import njit
from orchardnav.kernels.control_nb import improved_one
from orchardnav.kernels.imm_nb import (
    _scratch,
    combine_row,
    mixed_slip_row,
    predict_range,
    predict_steps_into,
    update_flags,
    update_into,
    wrap,
)
from orchardnav.kernels.path_nb import (
    curv_at,
    curvature_limit_one,
    fallback_one,
    refine_one,
    window_one,
)

GO, SLOW, STOP = 0, 1, 2
REASON_SIGMA, REASON_FIX_AGE, REASON_OFF_PATH, REASON_HEADING = 1, 2, 4, 8


@njit(cache=True, error_model="numpy", _nrt=False)
def _level(x, has_slow, slow, stop, prev, k):
    """``safety.integrity._level`` for one value."""
    lvl = GO
    if has_slow:
        if x > slow:
            lvl = SLOW
        if prev >= SLOW and x > k * slow:
            lvl = max(lvl, SLOW)
    if x > stop:
        lvl = STOP
    if prev == STOP and x > k * stop:
        lvl = STOP
    return lvl


@njit(cache=True, error_model="numpy", forceinline=True, _nrt=False)
def integrity_one(
    prev, t_last_fix, t, sigma_lat, fix_used, e_y, e_theta, slow_sigma3, stop_sigma3,
    slow_fix_age, stop_fix_age, stop_lateral, stop_heading, k,
):  # fmt: skip
    """:func:`integrity_step` for one vehicle: (status, reason bits, time of the last fix)."""
    tf = t if fix_used else t_last_fix
    yes, no = np.bool_(True), np.bool_(False)  # not literals: one compiled _level
    sig3 = 3.0 * (sigma_lat if math.isfinite(sigma_lat) else math.inf)
    age = t - tf
    ey = abs(e_y if math.isfinite(e_y) else math.inf)
    eth = abs(e_theta if math.isfinite(e_theta) else math.pi)
    l0 = _level(sig3, yes, slow_sigma3, stop_sigma3, prev, k)
    l1 = _level(age, yes, slow_fix_age, stop_fix_age, prev, k)
    l2 = _level(ey, no, 0.0, stop_lateral, prev, k)
    l3 = _level(eth, no, 0.0, stop_heading, prev, k)
    s = max(max(l0, l1), max(l2, l3))
    r = 0
    if s > GO:
        r |= REASON_SIGMA if l0 == s else 0
        r |= REASON_FIX_AGE if l1 == s else 0
        r |= REASON_OFF_PATH if l2 == s else 0
        r |= REASON_HEADING if l3 == s else 0
    return s, r, tf


@njit(cache=True, error_model="numpy")
def integrity_step(
    status, t_last_fix, t, sigma_lat, fix_used, e_y, e_theta, slow_sigma3, stop_sigma3,
    slow_fix_age, stop_fix_age, stop_lateral, stop_heading, k,
):  # fmt: skip
    """Status, reason bits and time of the last fix (N,) of an enabled monitor."""
    n = sigma_lat.size
    st_o = np.empty(n, dtype=np.int64)
    re_o = np.empty(n, dtype=np.int64)
    tf_o = np.empty(n)
    for i in range(n):
        st_o[i], re_o[i], tf_o[i] = integrity_one(
            status[i], t_last_fix[i], t[i], sigma_lat[i], fix_used[i], e_y[i], e_theta[i],
            slow_sigma3, stop_sigma3, slow_fix_age, stop_fix_age, stop_lateral, stop_heading, k,
        )  # fmt: skip
    return st_o, re_o, tf_o


@njit(cache=True, error_model="numpy", _nrt=False)
def _target(cmd_t, cmd_u, latency, tau, max_speed, side):
    """The command in effect at tau (the newest issued ``latency`` before; 0 before the
    first), non-finite as 0, saturated (``_targets`` + ``DriveModel.response``)."""
    for j in range(cmd_t.size - 1, -1, -1):
        eff = cmd_t[j] + latency
        if math.isfinite(eff) and eff <= tau + 1e-9:
            v = cmd_u[j, side]
            v = v if math.isfinite(v) else 0.0
            return min(max(v, -max_speed), max_speed)
    return 0.0


@njit(cache=True, error_model="numpy", _nrt=False)
def _ramp(om, tgt, left):
    """One sample of ``DriveModel.response``: ``left`` [rad/s] of ramp done."""
    gap = om - tgt
    sg = 1.0 if gap > 0.0 else (-1.0 if gap < 0.0 else gap)  # np.sign
    return tgt + sg * max(abs(gap) - left, 0.0)


@njit(cache=True, error_model="numpy", forceinline=True, _nrt=False)
def drive_row(t0, t1, cmd_t, cmd_u, omega0, k, latency, max_accel, max_speed, mean, end):
    """:func:`drive_expected` for one vehicle: ``cmd_t`` (H,), ``cmd_u`` (H, 2), ``omega0``
    (2,) its rows; k sub-steps; writes mean (2,) and end (2,)."""
    hist = cmd_t.size
    h = t1 - t0
    changes = False
    for j in range(hist):
        eff = cmd_t[j] + latency
        if math.isfinite(eff) and eff > t0 + 1e-9 and eff < t1 - 1e-9:
            changes = True
    for side in range(2):
        if not changes:  # one command over the interval: the closed form
            tgt = _target(cmd_t, cmd_u, latency, t0, max_speed, side)
            acc, val = 0.0, 0.0
            for q in range(1, k + 1):
                val = _ramp(omega0[side], tgt, max_accel * (h / k) * q)
                acc += val
            mean[side], end[side] = acc / k, val
        else:  # a command took effect inside the interval: step by step
            step = h / k
            om, acc = omega0[side], 0.0
            for q in range(k):
                tau = t0 + q * step
                tgt = _target(cmd_t, cmd_u, latency, tau, max_speed, side)
                om = _ramp(om, tgt, max_accel * (step / 1) * 1)
                acc += om
            mean[side], end[side] = acc / k, om


@njit(cache=True, error_model="numpy")
def drive_expected(t0, t1, cmd_t, cmd_u, omega0, n_sub, latency, max_accel, max_speed):
    """Mean drive-model sprocket speeds (m, 2) over [t0, t1] and the model's speeds at
    t1 (m, 2) for m vehicles (``NavigationPipeline._drive_expected``)."""
    m = t0.size
    mean = np.empty((m, 2))
    end = np.empty((m, 2))
    for i in range(m):
        drive_row(
            t0[i], t1[i], cmd_t[i], cmd_u[i], omega0[i], n_sub[i], latency, max_accel,
            max_speed, mean[i], end[i],
        )  # fmt: skip
    return mean, end


# counter rows of encoder_event (navigation.pipeline.COUNTER_NAMES)
C_OUT_OF_ORDER, C_DUPLICATE, C_NON_FINITE, C_IMPLAUSIBLE, C_TIME_JUMP = 0, 1, 2, 5, 6


@njit(cache=True, error_model="numpy")
def encoder_event(
    t, u, m, t_enc, cmd_t, cmd_u, drive, t_filter, has_est, u_held, check, tol, latency,
    max_accel, max_speed, drive_step, max_gap, max_step,
):  # fmt: skip
    """``NavigationPipeline.encoders`` but for the prediction, N vehicles (``m``: the
    readings that arrived): the non-finite, duplicate and out-of-order checks, the drive
    model's check of the readings (``check``: ``_drive_expected``, ``check_speeds`` with
    ``tol`` [rad/s]; ``drive`` (N, 2) updated in place), and the first part of ``_advance``
    (out of order against the filter time, long jumps that drop the estimate).

    Returns (u (N, 2) the readings as checked, ok (N,) taken, go (N,) to predict, dt (N,)
    [s] to predict over, the number of steps when all predict over one interval (else 0,
    ``max_step`` [s] the longest), counts (7, N) to add to the counters (rows in
    ``COUNTER_NAMES`` order), any count, has_estimate (N,), jump (N,) the dropped
    estimates, t_filter (N,), held reading (N, 2), t_enc (N,) after the event)."""
    n = t.size
    uo = u.copy()
    ok = np.zeros(n, dtype=np.bool_)
    go = np.zeros(n, dtype=np.bool_)
    jump = np.zeros(n, dtype=np.bool_)
    dt = np.zeros(n)
    cnt = np.zeros((7, n), dtype=np.int64)
    hes = has_est.copy()
    tf_o = t_filter.copy()
    uh_o = u_held.copy()
    te_o = t_enc.copy()
    mean = np.empty(2)
    end = np.empty(2)
    counted = False
    for i in range(n):
        if not m[i]:
            continue
        ti = t[i]
        if not math.isfinite(ti) or not (math.isfinite(u[i, 0]) and math.isfinite(u[i, 1])):
            cnt[C_NON_FINITE, i] += 1
            counted = True
            continue
        if ti <= t_enc[i]:  # stale
            cnt[C_DUPLICATE if ti == t_enc[i] else C_OUT_OF_ORDER, i] += 1
            counted = True
            continue
        if check and math.isfinite(t_enc[i]) and math.isfinite(cmd_t[i, -1]):
            h = ti - t_enc[i]
            k = max(1, int(np.rint(h / drive_step)))
            drive_row(
                t_enc[i], ti, cmd_t[i], cmd_u[i], drive[i], k, latency, max_accel, max_speed,
                mean, end,
            )  # fmt: skip
            drive[i, 0], drive[i, 1] = end[0], end[1]
            bad0 = not (abs(u[i, 0] - mean[0]) <= tol)  # NaN: implausible
            bad1 = not (abs(u[i, 1] - mean[1]) <= tol)
            if bad0 != bad1:  # one side: a sensor fault, replaced by the model
                if bad0:
                    uo[i, 0] = mean[0]
                else:
                    uo[i, 1] = mean[1]
                cnt[C_IMPLAUSIBLE, i] += 1
                counted = True
        if not _advance_one(i, ti, t_filter, hes, max_gap, ok, go, jump, dt, cnt):
            counted = True
            continue
        counted = counted or jump[i]
        tf_o[i] = ti
        uh_o[i, 0], uh_o[i, 1] = uo[i, 0], uo[i, 1]
        te_o[i] = ti
    k_all = _uniform_steps(go, dt, max_step)
    return uo, ok, go, dt, k_all, cnt, counted, hes, jump, tf_o, uh_o, te_o


@njit(cache=True, error_model="numpy", _nrt=False)
def _uniform_steps(go, dt, max_step):
    """The number of prediction steps when every vehicle predicts over one interval (the
    common case: ``_predict_rows`` then makes one call per step), else 0."""
    for i in range(go.size):
        if not go[i] or dt[i] != dt[0]:
            return 0
    return math.ceil(dt[0] / max_step - 1e-9)


@njit(cache=True, error_model="numpy", forceinline=True, _nrt=False)
def _advance_one(i, ti, t_filter, hes, max_gap, ok, go, jump, dt, cnt):
    """The first part of ``NavigationPipeline._advance`` for vehicle i with time stamp ti:
    False (counted) when ti is older than the filter time, else sets ok, dt, go and, for
    a forward jump longer than ``max_gap``, drops the estimate (``hes``, ``jump``,
    counted) and returns True."""
    tf = t_filter[i]
    if math.isfinite(tf) and ti < tf:  # older than the estimate
        cnt[C_OUT_OF_ORDER, i] += 1
        return False
    ok[i] = True
    d = ti - tf if math.isfinite(tf) else 0.0
    if hes[i] and d > max_gap:  # do not dead-reckon across a long jump
        hes[i] = False
        jump[i] = True
        cnt[C_TIME_JUMP, i] += 1
        d = 0.0
    dt[i] = d
    go[i] = hes[i] and d > 0
    return True


@njit(cache=True, error_model="numpy")
def gnss_event(t, arrived, t_gnss, t_filter, has_est, late_tolerance, max_gap, max_step):
    """The checks of ``NavigationPipeline.gnss`` before the prediction, N vehicles: the
    non-finite, duplicate and out-of-order time stamps, a slightly late epoch moved to the
    filter time, and the first part of ``_advance`` (as in :func:`encoder_event`).

    Returns (t (N,) as applied, ok, go, dt, steps (as encoder_event), counts (7, N),
    any count, has_estimate, jump, t_filter (N,), t_gnss (N,) after the event)."""
    n = t.size
    ta = t.copy()
    ok = np.zeros(n, dtype=np.bool_)
    go = np.zeros(n, dtype=np.bool_)
    jump = np.zeros(n, dtype=np.bool_)
    dt = np.zeros(n)
    cnt = np.zeros((7, n), dtype=np.int64)
    hes = has_est.copy()
    tf_o = t_filter.copy()
    tg_o = t_gnss.copy()
    counted = False
    for i in range(n):
        if not arrived[i]:
            continue
        ti = t[i]
        if not math.isfinite(ti):
            cnt[C_NON_FINITE, i] += 1
            counted = True
            continue
        if ti <= t_gnss[i]:  # stale
            cnt[C_DUPLICATE if ti == t_gnss[i] else C_OUT_OF_ORDER, i] += 1
            counted = True
            continue
        tf = t_filter[i]
        if math.isfinite(tf) and tf - late_tolerance <= ti and ti < tf:
            ti = tf  # slightly late epoch: applied now
        ta[i] = ti
        if not _advance_one(i, ti, t_filter, hes, max_gap, ok, go, jump, dt, cnt):
            counted = True
            continue
        counted = counted or jump[i]
        tf_o[i] = ti
        tg_o[i] = ti
    k_all = _uniform_steps(go, dt, max_step)
    return ta, ok, go, dt, k_all, cnt, counted, hes, jump, tf_o, tg_o


@njit(cache=True, error_model="numpy")
def gnss_masks(ok, has_est, z, fix, arrived):
    """After the prediction of a GNSS epoch: (position present (N,), invalid position of
    an epoch taken (N,), start (N,) a filter starts, update (N,) an estimate is updated,
    any invalid, any start, any update)."""
    n = ok.size
    pos = np.zeros(n, dtype=np.bool_)
    inv = np.zeros(n, dtype=np.bool_)
    start = np.zeros(n, dtype=np.bool_)
    upd = np.zeros(n, dtype=np.bool_)
    a_inv, a_start, a_upd = False, False, False
    for i in range(n):
        finite = math.isfinite(z[i, 0]) and math.isfinite(z[i, 1])
        pos[i] = arrived[i] and fix[i] > 0 and finite
        inv[i] = ok[i] and fix[i] > 0 and not finite
        start[i] = ok[i] and not has_est[i] and pos[i]
        upd[i] = ok[i] and has_est[i] and not start[i]
        a_inv = a_inv or inv[i]
        a_start = a_start or start[i]
        a_upd = a_upd or upd[i]
    return pos, inv, start, upd, a_inv, a_start, a_upd


C_GATED_POSITION, C_GATED_HEADING = 3, 4


@njit(cache=True, error_model="numpy", _nrt=False)
def _add_counts(counts, cnt, counted):
    """counts[:7] += cnt (the events' counters, in place) when anything was counted."""
    if counted:
        for r in range(cnt.shape[0]):
            for i in range(cnt.shape[1]):
                counts[r, i] += cnt[r, i]


@njit(cache=True, error_model="numpy")
def bank_views(cf):
    """The prediction's constants packed by ``kernels.estimator.FusedEvents`` (``pred``):
    (sprocket radius, track gauge, mode floor, transition rates' eigen-decomposition lam,
    left, right, the model bank's slip, skid, turn, turn_a, sigma_u^2, q_add) as views."""
    r = int(cf[3])
    nl = int(cf[4])
    o = 5
    lam = cf[o : o + nl]
    o += nl
    left = cf[o : o + r * r].reshape((r, r))
    o += r * r
    right = cf[o : o + r * r].reshape((r, r))
    o += r * r
    slip = cf[o : o + r]
    skid = cf[o + r : o + 2 * r]
    turn = cf[o + 2 * r : o + 3 * r]
    turn_a = cf[o + 3 * r : o + 4 * r]
    o += 4 * r
    sigu2 = cf[o : o + 2 * r].reshape((r, 2))
    o += 2 * r
    q_add = cf[o : o + 3 * r].reshape((r, 3))
    return cf[0], cf[1], cf[2], lam, left, right, slip, skid, turn, turn_a, sigu2, q_add


@njit(cache=True, error_model="numpy")
def _predict_into(x, P, mu, u, dt, go, max_step, cf):
    """``imm_nb.predict_steps_into`` with the constants packed in cf (:func:`bank_views`)."""
    rs, B, floor, lam, left, right, slip, skid, turn, turn_a, sigu2, q_add = bank_views(cf)
    predict_steps_into(
        x, P, mu, u, dt, go, max_step, lam, left, right, slip, skid, turn, turn_a, sigu2,
        q_add, rs, B, floor,
    )  # fmt: skip


@njit(cache=True, error_model="numpy")
def estimator_predict(x, P, mu, u, dt, Pi, cf, xo, Po, muo):
    """``PoseEstimator.predict``'s kernel: one IMM prediction over dt [s] with the
    transition matrix Pi (r, r), the constants packed in cf (:func:`bank_views`), into
    xo, Po, muo (shaped as x, P, mu).

    It returns nothing: numba boxes each returned array through a call into Python
    (about 0.4 us), more than one vehicle's prediction costs; the caller allocates."""
    rs, B, floor, _, _, _, slip, skid, turn, turn_a, sigu2, q_add = bank_views(cf)
    x0, P0, w, c, e, A, G, FP, Q, M = _scratch(x.shape[1])
    predict_range(
        np.int64(0), x.shape[0], x, P, mu, u, dt, Pi, slip, skid, turn, turn_a, sigu2,
        q_add, rs, B, floor, xo, Po, muo, x0, P0, w, c, e, A, G, FP, Q, M,
    )  # fmt: skip


@njit(cache=True, error_model="numpy")
def estimator_update(
    x, P, mu, run, last_fix, z, fix, h_acc, heading_acc, arrived, cf, cu, tab,
    xo, Po, muo, runo, lfo, rej_p, rej_h, invalid, nis, dof,
):  # fmt: skip
    """``PoseEstimator.update``'s kernel (``imm_nb.update_into``) with the constants packed
    as for :func:`gnss_step` (``cf``: the mode floor, ``cu`` and ``tab``), into the
    caller's arrays (shaped as x ... last_fix and as ``imm_nb.update_flags``' outputs,
    any contents); returns nothing, as :func:`estimator_predict`."""
    xo[...] = x
    Po[...] = P
    muo[...] = mu
    runo[...] = run
    lfo[...] = last_fix
    rej_p[:] = False
    rej_h[:] = False
    invalid[:] = False
    nis[:] = np.nan
    dof[:] = 0.0
    update_into(
        x, P, mu, run, last_fix, z, fix, h_acc, heading_acc, arrived, cu[0] != 0.0, cu[1],
        cu[2], tab[0], tab[1], tab[2], cu[3] != 0.0, cu[4] != 0.0, cu[5], cu[6], int(cu[7]),
        cf[2], xo, Po, muo, runo, lfo, rej_p, rej_h, invalid, nis, dof,
    )  # fmt: skip


@njit(cache=True, error_model="numpy")
def encoder_step(
    t, u, m, t_enc, cmd_t, cmd_u, drive, t_filter, has_est, u_held, s_hint, counts, x, P, mu,
    ce, cf,
):  # fmt: skip
    """``NavigationPipeline.encoders`` whole, for an estimate held (``PoseEstimator``'s
    IMM state x, P, mu): :func:`encoder_event` and the prediction of the vehicles that go
    (``imm_nb.predict_steps_into``). ``ce`` holds encoder_event's constants (check, tol,
    latency, max_accel, max_speed, drive_step, max_gap, max_step), ``cf`` the
    prediction's (:func:`bank_views`).

    In place: the pipeline's arrays t_enc, drive, t_filter, has_est, u_held, s_hint (NaN
    where the estimate is dropped), counts (8, N) and x, P, mu. Returns ok (N,), the
    readings taken."""
    uo, ok, go, dt, _, cnt, counted, hes, jump, tf, uh, te = encoder_event(
        t, u, m, t_enc, cmd_t, cmd_u, drive, t_filter, has_est, u_held, ce[0] != 0.0, ce[1],
        ce[2], ce[3], ce[4], ce[5], ce[6], ce[7],
    )  # fmt: skip
    _add_counts(counts, cnt, counted)
    for i in range(t.size):
        t_filter[i], has_est[i], t_enc[i] = tf[i], hes[i], te[i]
        u_held[i, 0], u_held[i, 1] = uh[i, 0], uh[i, 1]
        if jump[i]:
            s_hint[i] = math.nan
    _predict_into(x, P, mu, uo, dt, go, ce[7], cf)
    return ok


@njit(cache=True, error_model="numpy")
def reference_point(z, hes, x, P, mu, lf, ll, off):
    """``NavigationPipeline._to_reference_point``: the receiver heading + the mounting
    offset ``off`` [rad], the antenna position moved by the lever arm (lf, ll) [m] to the
    reference point along the corrected heading, else the estimate's (``hes``)."""
    zo = z.copy()
    n = z.shape[0]
    if lf == 0.0 and ll == 0.0 and off == 0.0:
        return zo
    r = x.shape[1]
    xc = np.empty((n, 3))
    Pc = np.empty((n, 3, 3))
    d = np.empty((r, 3))
    M = np.empty((3, 3))
    for i in range(n):
        zo[i, 2] = wrap(z[i, 2] + off) if math.isfinite(z[i, 2]) else math.nan
        if lf != 0.0 or ll != 0.0:
            th = zo[i, 2]
            if not (math.isfinite(th) or not hes[i]):
                combine_row(x, P, mu, i, xc, Pc, d, M)
                th = xc[i, 2]
            th = th if math.isfinite(th) else 0.0
            c, s = math.cos(th), math.sin(th)
            zo[i, 0] = z[i, 0] - lf * c + ll * s
            zo[i, 1] = z[i, 1] - lf * s - ll * c
    return zo


@njit(cache=True, error_model="numpy")
def gnss_step(
    t, z, fix, h_acc, heading_acc, arrived, t_gnss, t_filter, has_est, u_held, s_hint,
    counts, x, P, mu, run, last_fix, last_nis, last_dof, cg, cf, cu, tab,
):  # fmt: skip
    """``NavigationPipeline.gnss`` for an estimate held (``PoseEstimator``'s state x, P,
    mu, run, last_fix) but for the filters it starts: :func:`gnss_event`, the prediction
    of the vehicles that go (as in :func:`encoder_step`), :func:`reference_point`,
    :func:`gnss_masks` and the update of the estimates (``imm_nb.update_into``). ``cg``
    holds the event's constants (late tolerance, max_gap, max_step, lever arm forward,
    left [m], heading offset [rad]), ``cf`` the prediction's (:func:`bank_views`), ``cu``
    and ``tab`` (3, 5) the update's (``FusedEvents``).

    In place: the pipeline's arrays t_gnss, t_filter, has_est, s_hint, counts and the
    state, last_nis, last_dof. Returns (used (N,) positions used by an update, start (N,)
    filters to start, any start, z at the reference point (N, 3))."""
    n = t.size
    _, ok, go, dt, _, cnt, counted, hes, jump, tf, tg = gnss_event(
        t, arrived, t_gnss, t_filter, has_est, cg[0], cg[1], cg[2]
    )  # fmt: skip
    _add_counts(counts, cnt, counted)
    for i in range(n):
        t_filter[i], t_gnss[i], has_est[i] = tf[i], tg[i], hes[i]
        if jump[i]:
            s_hint[i] = math.nan
        last_nis[i], last_dof[i] = math.nan, 0.0
    _predict_into(x, P, mu, u_held, dt, go, cg[2], cf)
    zr = reference_point(z, has_est, x, P, mu, cg[3], cg[4], cg[5])
    pos, inv, start, upd, a_inv, a_start, a_upd = gnss_masks(ok, has_est, zr, fix, arrived)
    used = np.zeros(n, dtype=np.bool_)
    if a_inv:
        for i in range(n):
            counts[C_NON_FINITE, i] += inv[i]
    if not a_upd:
        return used, start, a_start, zr
    arr_u = arrived & upd
    rp, rh, invu, nis_u, dof_u = update_flags(n)
    update_into(
        x, P, mu, run, last_fix, zr, fix, h_acc, heading_acc, arr_u, cu[0] != 0.0, cu[1],
        cu[2], tab[0], tab[1], tab[2], cu[3] != 0.0, cu[4] != 0.0, cu[5], cu[6], int(cu[7]),
        cf[2], x, P, mu, run, last_fix, rp, rh, invu, nis_u, dof_u,
    )  # fmt: skip
    for i in range(n):
        if upd[i]:
            counts[C_GATED_POSITION, i] += rp[i]
            counts[C_GATED_HEADING, i] += rh[i]
            used[i] = pos[i] and not rp[i] and not invu[i]
            last_nis[i] = nis_u[i]
            last_dof[i] = dof_u[i]
    return used, start, a_start, zr


@njit(cache=True, error_model="numpy")
def speed_factor(status, slow):
    """``safety.integrity.speed_factor``: 1 (go), ``slow`` (slow), 0 (stop)."""
    out = np.empty(status.size)
    for i in range(status.size):
        out[i] = 1.0 if status[i] == GO else (slow if status[i] == SLOW else 0.0)
    return out


@njit(cache=True, error_model="numpy", forceinline=True, _nrt=False)
def track_one(
    i, w, omega_prev, v, pivot_go, dirn, slip, has_slip, act, t, cmd_t, cmd_u, step,
    max_yaw_rate, r, gauge, cap, max_speed, u,
):  # fmt: skip
    """:func:`track_command` for vehicle i (scalars but for the slip (N, 3), the command
    history (shifted in place when ``act``) and the output u (N, 2)); returns (v, omega)."""
    hist = cmd_t.shape[1]
    wi = min(max(w, omega_prev - step), omega_prev + step)
    wi = min(max(wi, -max_yaw_rate), max_yaw_rate)
    moving = v > 0 or pivot_go
    wi = wi if moving else 0.0
    vi = v * dirn
    for side in range(2):
        out = (vi - 0.5 * wi * gauge if side == 0 else vi + 0.5 * wi * gauge) / r
        if has_slip:
            s = slip[i, side]
            s = 0.0 if math.isnan(s) else s  # np.nan_to_num, then the cap
            out = out / (1.0 - min(max(s, -cap), cap))
        out = min(max(out, -max_speed), max_speed)
        u[i, side] = out if (moving and math.isfinite(out)) else 0.0
    if act:
        for j in range(hist - 1):
            cmd_t[i, j] = cmd_t[i, j + 1]
            cmd_u[i, j, 0], cmd_u[i, j, 1] = cmd_u[i, j + 1, 0], cmd_u[i, j + 1, 1]
        cmd_t[i, hist - 1] = t
        cmd_u[i, hist - 1, 0], cmd_u[i, hist - 1, 1] = u[i, 0], u[i, 1]
    return vi, wi


@njit(cache=True, error_model="numpy")
def track_command(
    w, omega_prev, v, pivot_go, dirn, slip, has_slip, act, t, t_cmd, cmd_t, cmd_u, step,
    max_yaw_rate, r, gauge, cap, max_speed,
):  # fmt: skip
    """The end of ``NavigationPipeline.command`` for N vehicles: the yaw-rate limits
    (``control.tracks.limit_yaw_rate``, ``step`` = max_yaw_accel x dt [rad/s]), no yaw
    rate when stopped, the direction of the leg, the sprocket mapping with slip
    compensation (``control.tracks.sprocket_speeds``), and the command bookkeeping of
    the vehicles in ``act`` (``cmd_t``, ``cmd_u`` shifted in place). Returns (u (N, 2),
    v, omega, omega_prev, t_cmd)."""
    n = w.size
    u = np.empty((n, 2))
    v_o = np.empty(n)
    w_o = np.empty(n)
    prev_o = np.empty(n)
    tc_o = np.empty(n)
    for i in range(n):
        v_o[i], w_o[i] = track_one(
            i, w[i], omega_prev[i], v[i], pivot_go[i], dirn[i], slip, has_slip, act[i], t[i],
            cmd_t, cmd_u, step, max_yaw_rate, r, gauge, cap, max_speed, u,
        )  # fmt: skip
        prev_o[i] = w_o[i] if act[i] else omega_prev[i]
        tc_o[i] = t[i] if act[i] else t_cmd[i]
    return u, v_o, w_o, prev_o, tc_o


# the float and integer parameters of command_compiled, by position (kernels.command)
F_PARAMS = (
    "x0", "y0", "ds", "length", "window_back", "fallback_distance", "end_margin", "speed",
    "control_period", "slow_speed_factor", "slow_sigma3", "stop_sigma3", "slow_fix_age",
    "stop_fix_age", "stop_lateral", "stop_heading", "resume_factor", "max_yaw_rate",
    "max_yaw_accel", "max_steer", "max_slip_comp", "sprocket_radius", "track_gauge",
    "max_sprocket_speed", "wheelbase_eq", "k_e", "k_theta", "k_soft", "v_ref", "sigma_ref2",
    "gain_min", "c_kappa", "k_psi", "preview_time", "curv_margin", "curv_horizon",
    "front_distance", "front_back", "k_yaw_damping",
)  # fmt: skip
I_PARAMS = (
    "w", "m", "integrity", "curvature_speed", "slip_estimate", "slip_compensation",
    "slip_common", "dynamic", "feedforward", "controller", "w_front",
)  # fmt: skip
#: the controllers of command_compiled (``I_PARAMS`` "controller")
CONTROLLERS = ("improved", "stanley-front")
#: rows of command_compiled's float output
F_OUT = (
    "s", "e_y", "e_theta", "curvature", "x_p", "y_p", "heading_p", "distance", "sigma_lat",
    "v", "omega", "s_hint", "s_last", "omega_prev", "t_cmd", "t_last_fix",
)  # fmt: skip
#: rows of command_compiled's integer output
I_OUT = ("index", "status", "reason", "integ_status", "integ_reason")
#: rows of command_compiled's boolean output
B_OUT = ("est", "at_end", "fix_used")


@njit(cache=True, error_model="numpy")
def command_compiled(
    x, P, mu, u_held, slip, skid, turn, turn_a, path_f, pad32, pad32_f, t, active, has_est,
    t_filter, s_hint, s_last, t_cmd, omega_prev, fix_used, i_status, i_reason, i_tfix, cmd_t, cmd_u,
    fp, ip, sw_axis, sw_key, sw_x, sw_y, sw_order, searched, g_idx, gf_idx,
):  # fmt: skip
    """``NavigationPipeline.command`` after the prediction to t, for a path without stops
    or geofence and the improved Stanley (``ip`` "controller" 0) or the front-axle Stanley
    (1) controller (no traction control), N vehicles in one call: the fused estimate
    (``imm_nb.combine``), the windowed projection (``path_nb.window_one``, ``refine_one``),
    the lateral std, the end of the path, the integrity step, the speed (integrity
    factor, curvature speed limit), the slip estimate (``imm_nb.mixed_slip``), the
    controller (curvature preview, or the front point's projection) and the steering to
    yaw-rate mapping, and the track command (``track_one``; command history shifted in
    place). ``path_f`` (8, M) holds the path's x, y, heading, curvature, s, direction and
    tangent (cos, sin); ``pad32``, ``pad32_f`` (2, M + 2 w) its padded float32 samples for
    the two windows; ``fp`` and ``ip`` the parameters named by ``F_PARAMS`` and
    ``I_PARAMS``.

    The global search of ``Path.project`` (no finite hint, or farther than the fallback
    distance from the window's nearest sample) is ``path_nb.fallback_one`` over the
    samples sorted by ``sw_axis`` (``kernels.paths.sweep``: the KD tree's nearest sample).

    ``active`` are the vehicles commanded (those with a finite t); the others are not
    projected (index -1, NaN), get zero and keep their state. Code 3 (nothing changed,
    nothing else returned) when one of them has an estimate older than t (``t_filter``):
    the caller predicts to t first.

    Returns (code, float outputs (len(F_OUT), N), integer outputs (len(I_OUT), N),
    boolean outputs (len(B_OUT), N), u (N, 2)). Code 1 or 2 (nothing changed): for some
    vehicles the nearest sample is a tie (a path over itself), where the KD tree's choice
    is the reference's, for the projection of the estimate (1) or of the front point
    (2): ``bo[0]`` marks them, ``fo[4]``, ``fo[5]`` hold the query positions, ``fo[7]``
    the distance to the window's nearest sample and ``fo[3]`` the hint; the caller calls
    again with ``searched`` = the code and, in ``g_idx`` (1) or ``gf_idx`` (2) (N,), the
    KD tree's sample for those vehicles (-1: the window's; -2 elsewhere: the sweep's)."""
    n = t.size
    r_m = x.shape[1]
    X, Y, H, C, S, D, CX, CY = (
        path_f[0], path_f[1], path_f[2], path_f[3], path_f[4], path_f[5], path_f[6], path_f[7]
    )  # fmt: skip
    x0, y0, ds, length = fp[0], fp[1], fp[2], fp[3]
    w, m = ip[0], ip[1]
    front = ip[9] == 1
    # constant arguments typed as variables, not literals: one compiled copy of the window
    # search, the refinement, the controller and the track mapping serves every caller
    k0, unbounded, yes, no = np.int64(0), np.bool_(False), np.bool_(True), np.bool_(False)
    fo = np.empty((16, n))
    io = np.empty((5, n), dtype=np.int64)
    bo = np.zeros((3, n), dtype=np.bool_)
    u = np.zeros((n, 2))
    xc = np.empty((n, 3))
    Pc = np.empty((n, 3, 3))
    d_s = np.empty((r_m, 3))
    M_s = np.empty((3, 3))
    idx = np.empty(n, dtype=np.intp)
    act = np.empty(n, dtype=np.bool_)
    for i in range(n):
        act[i] = active[i] and math.isfinite(t[i])
        if act[i] and has_est[i] and t[i] > t_filter[i]:
            return 3, fo, io, bo, u
    # the fused estimate and the window search, with the global fallback (ties: the
    # caller's KD tree)
    need = False
    for i in range(n):
        if not act[i]:  # not commanded: nothing to project (index -1)
            idx[i] = -1
            continue
        combine_row(x, P, mu, i, xc, Pc, d_s, M_s)
        k = window_one(
            pad32[0], pad32[1], x0, y0, xc[i, 0], xc[i, 1], s_hint[i], fp[4], ds, w, m, k0, k0,
            unbounded,
        )  # fmt: skip
        if searched >= 1 and g_idx[i] != -2:
            idx[i] = g_idx[i] if g_idx[i] >= 0 else k
            continue
        g, tie = fallback_one(
            X, Y, sw_axis, sw_key, sw_x, sw_y, sw_order, k, xc[i, 0], xc[i, 1], s_hint[i],
            fp[5],
        )  # fmt: skip
        idx[i] = g if g >= 0 else k
        if tie:
            bo[0, i] = need = True
            wd = math.hypot(X[k] - xc[i, 0], Y[k] - xc[i, 1])
            fo[3, i], fo[4, i], fo[5, i], fo[7, i] = s_hint[i], xc[i, 0], xc[i, 1], wd
    if need:
        return 1, fo, io, bo, u
    pr = np.empty((8, n))  # the projection: s, e_y, e_theta, curvature, x_p, y_p, h_p, dist
    p_idx = np.empty(n, dtype=np.intp)
    for i in range(n):
        if not act[i]:
            p_idx[i] = -1
            continue
        sp, e_y, e_th, kp, xp, yp, hp, dist, index = refine_one(
            X, Y, H, C, S, D, CX, CY, idx[i], xc[i, 0], xc[i, 1], xc[i, 2], k0, k0, unbounded
        )  # fmt: skip
        pr[0, i], pr[1, i], pr[2, i], pr[3, i] = sp, e_y, e_th, kp
        pr[4, i], pr[5, i], pr[6, i], pr[7, i] = xp, yp, hp, dist
        p_idx[i] = index
    # the front point's projection (stanley-front), windowed about s + d
    d_f = fp[36]
    if front:
        w_f = ip[10]
        for i in range(n):
            if not act[i]:
                continue
            qx = xc[i, 0] + d_f * math.cos(xc[i, 2])
            qy = xc[i, 1] + d_f * math.sin(xc[i, 2])
            guess = pr[0, i] + d_f
            k = window_one(
                pad32_f[0], pad32_f[1], x0, y0, qx, qy, guess, fp[37], ds, w_f, m, k0, k0,
                unbounded,
            )  # fmt: skip
            if searched >= 2 and gf_idx[i] != -2:
                idx[i] = gf_idx[i] if gf_idx[i] >= 0 else k
                continue
            g, tie = fallback_one(
                X, Y, sw_axis, sw_key, sw_x, sw_y, sw_order, k, qx, qy, guess, fp[5]
            )  # fmt: skip
            idx[i] = g if g >= 0 else k
            if tie:
                bo[0, i] = need = True
                wd = math.hypot(X[k] - qx, Y[k] - qy)
                fo[3, i], fo[4, i], fo[5, i], fo[7, i] = guess, qx, qy, wd
        if need:
            return 2, fo, io, bo, u
    # the time since the last command (rate limits), shared by the batch
    dt_cmd = -math.inf
    for i in range(n):
        if act[i] and math.isfinite(t_cmd[i]):
            dt_cmd = max(dt_cmd, max(t[i] - t_cmd[i], 1e-3))
    if dt_cmd == -math.inf:
        dt_cmd = fp[8]
    e_s = np.empty((r_m, 3))
    sl = np.zeros((n, 3))
    nan = math.nan
    for i in range(n):
        if not act[i]:  # zero, the state kept (what the loop below gives, without the work)
            u[i, 0], u[i, 1] = 0.0, 0.0
            for j in range(9):
                fo[j, i] = nan
            fo[9, i], fo[10, i] = 0.0, 0.0
            fo[11, i], fo[12, i], fo[13, i] = s_hint[i], s_last[i], omega_prev[i]
            fo[14, i], fo[15, i] = t_cmd[i], i_tfix[i]
            io[0, i], io[1, i], io[2, i], io[3, i], io[4, i] = -1, STOP, 0, i_status[i], i_reason[i]
            bo[0, i], bo[1, i], bo[2, i] = False, False, fix_used[i]
            continue
        est = has_est[i]
        sp, e_y, e_th, kp, xp, yp, hp, dist = (
            pr[0, i], pr[1, i], pr[2, i], pr[3, i], pr[4, i], pr[5, i], pr[6, i], pr[7, i]
        )  # fmt: skip
        nx, ny = -math.sin(hp), math.cos(hp)
        var = nx * nx * Pc[i, 0, 0] + 2 * nx * ny * Pc[i, 0, 1] + ny * ny * Pc[i, 1, 1]
        sig = math.sqrt(max(var, 0.0))
        at_end = est and sp >= length - fp[6]
        run = est and not at_end
        st, re, tf = i_status[i], i_reason[i], i_tfix[i]
        if run:
            if ip[2]:
                st, re, tf = integrity_one(
                    st, tf, t[i], sig, fix_used[i], e_y, e_th, fp[10], fp[11], fp[12], fp[13],
                    fp[14], fp[15], fp[16],
                )  # fmt: skip
            else:
                st, re = 0, 0
                tf = t[i] if fix_used[i] else tf
        status = st if run else STOP
        reason = re if run else 0
        f_int = 1.0 if status == GO else (fp[9] if status == SLOW else 0.0)
        v = fp[7] * f_int if run else 0.0
        if ip[3]:
            v = curvature_limit_one(C, ds, length, v, sp, fp[17], fp[34], fp[35]) if v > 0 else 0.0
        if ip[4]:
            mixed_slip_row(mu, u_held, i, slip, skid, turn, turn_a, fp[21], fp[22], e_s, sl)
            if ip[6]:
                mean = (sl[i, 0] + sl[i, 1]) / 2.0
                sl[i, 0], sl[i, 1] = mean, mean
        if front:  # control.registry._stanley_front, control.stanley.front_axle_stanley
            qx = xc[i, 0] + d_f * math.cos(xc[i, 2])
            qy = xc[i, 1] + d_f * math.sin(xc[i, 2])
            _, f_ey, f_eth, f_k, _, _, _, _, _ = refine_one(
                X, Y, H, C, S, D, CX, CY, idx[i], qx, qy, xc[i, 2], k0, k0, unbounded
            )  # fmt: skip
            vk = abs(_fin(v))
            delta = -_fin(f_eth) - math.atan(fp[25] * _fin(f_ey) / (fp[27] + vk))
            if fp[38] != 0.0:
                delta = delta - fp[38] * (_fin(omega_prev[i]) - _fin(v * f_k))
        else:
            ka = curv_at(C, ds, length, sp + fp[33] * abs(v))
            delta = improved_one(
                e_y, e_th, v, ka, sig, yes, fp[25], fp[26], fp[27], ip[7], fp[28], fp[29],
                fp[30], fp[31], fp[24], ip[8], fp[32],
            )  # fmt: skip
        delta = min(max(delta, -fp[19]), fp[19])
        om = v * math.tan(delta) / fp[24]
        om = om if math.isfinite(om) else 0.0
        vi, wi = track_one(
            i, om, omega_prev[i], v, no, 1.0, sl, ip[5] != 0, act[i], t[i], cmd_t, cmd_u,
            fp[18] * dt_cmd, fp[17], fp[21], fp[22], fp[20], fp[23], u,
        )  # fmt: skip
        fo[0, i] = sp if est else nan
        fo[1, i] = e_y if est else nan
        fo[2, i] = e_th if est else nan
        fo[3, i] = kp if est else nan
        fo[4, i] = xp if est else nan
        fo[5, i] = yp if est else nan
        fo[6, i] = hp if est else nan
        fo[7, i] = dist if est else nan
        fo[8, i] = sig if est else nan
        fo[9, i] = vi
        fo[10, i] = wi
        fo[11, i] = sp if est else s_hint[i]
        fo[12, i] = sp if est else s_last[i]
        fo[13, i] = wi
        fo[14, i] = t[i]
        fo[15, i] = tf
        io[0, i] = p_idx[i]
        io[1, i] = status
        io[2, i] = reason
        io[3, i] = st
        io[4, i] = re
        bo[0, i] = est
        bo[1, i] = at_end
        bo[2, i] = False
    return 0, fo, io, bo, u


@njit(cache=True, error_model="numpy")
def _fin(a):
    return a if math.isfinite(a) else 0.0
