"""Compiled parts of the navigation pipeline's glue (numba, ``cache=True``): the
integrity monitor's step (``safety.integrity.integrity_step``) and the encoder check's
drive model (``NavigationPipeline._drive_expected``), one vehicle at a time with the same
operations as the numpy reference.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

GO, SLOW, STOP = 0, 1, 2
REASON_SIGMA, REASON_FIX_AGE, REASON_OFF_PATH, REASON_HEADING = 1, 2, 4, 8


@njit(cache=True, error_model="numpy")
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
        tf = t[i] if fix_used[i] else t_last_fix[i]
        tf_o[i] = tf
        prev = status[i]
        sig3 = 3.0 * (sigma_lat[i] if math.isfinite(sigma_lat[i]) else math.inf)
        age = t[i] - tf
        ey = abs(e_y[i] if math.isfinite(e_y[i]) else math.inf)
        eth = abs(e_theta[i] if math.isfinite(e_theta[i]) else math.pi)
        l0 = _level(sig3, True, slow_sigma3, stop_sigma3, prev, k)
        l1 = _level(age, True, slow_fix_age, stop_fix_age, prev, k)
        l2 = _level(ey, False, 0.0, stop_lateral, prev, k)
        l3 = _level(eth, False, 0.0, stop_heading, prev, k)
        s = max(max(l0, l1), max(l2, l3))
        r = 0
        if s > GO:
            r |= REASON_SIGMA if l0 == s else 0
            r |= REASON_FIX_AGE if l1 == s else 0
            r |= REASON_OFF_PATH if l2 == s else 0
            r |= REASON_HEADING if l3 == s else 0
        st_o[i] = s
        re_o[i] = r
    return st_o, re_o, tf_o


@njit(cache=True, error_model="numpy")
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


@njit(cache=True, error_model="numpy")
def _ramp(om, tgt, left):
    """One sample of ``DriveModel.response``: ``left`` [rad/s] of ramp done."""
    gap = om - tgt
    sg = 1.0 if gap > 0.0 else (-1.0 if gap < 0.0 else gap)  # np.sign
    return tgt + sg * max(abs(gap) - left, 0.0)


@njit(cache=True, error_model="numpy")
def drive_expected(t0, t1, cmd_t, cmd_u, omega0, n_sub, latency, max_accel, max_speed):
    """Mean drive-model sprocket speeds (m, 2) over [t0, t1] and the model's speeds at
    t1 (m, 2) for m vehicles (``NavigationPipeline._drive_expected``)."""
    m = t0.size
    mean = np.empty((m, 2))
    end = np.empty((m, 2))
    hist = cmd_t.shape[1]
    for i in range(m):
        h = t1[i] - t0[i]
        k = n_sub[i]
        changes = False
        for j in range(hist):
            eff = cmd_t[i, j] + latency
            if math.isfinite(eff) and eff > t0[i] + 1e-9 and eff < t1[i] - 1e-9:
                changes = True
        for side in range(2):
            if not changes:  # one command over the interval: the closed form
                tgt = _target(cmd_t[i], cmd_u[i], latency, t0[i], max_speed, side)
                acc, val = 0.0, 0.0
                for q in range(1, k + 1):
                    val = _ramp(omega0[i, side], tgt, max_accel * (h / k) * q)
                    acc += val
                mean[i, side], end[i, side] = acc / k, val
            else:  # a command took effect inside the interval: step by step
                step = h / k
                om, acc = omega0[i, side], 0.0
                for q in range(k):
                    tau = t0[i] + q * step
                    tgt = _target(cmd_t[i], cmd_u[i], latency, tau, max_speed, side)
                    om = _ramp(om, tgt, max_accel * (step / 1) * 1)
                    acc += om
                mean[i, side], end[i, side] = acc / k, om
    return mean, end


@njit(cache=True, error_model="numpy")
def speed_factor(status, slow):
    """``safety.integrity.speed_factor``: 1 (go), ``slow`` (slow), 0 (stop)."""
    out = np.empty(status.size)
    for i in range(status.size):
        out[i] = 1.0 if status[i] == GO else (slow if status[i] == SLOW else 0.0)
    return out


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
    hist = cmd_t.shape[1]
    u = np.empty((n, 2))
    v_o = np.empty(n)
    w_o = np.empty(n)
    prev_o = np.empty(n)
    tc_o = np.empty(n)
    for i in range(n):
        wi = min(max(w[i], omega_prev[i] - step), omega_prev[i] + step)
        wi = min(max(wi, -max_yaw_rate), max_yaw_rate)
        moving = v[i] > 0 or pivot_go[i]
        wi = wi if moving else 0.0
        vi = v[i] * dirn[i]
        for side in range(2):
            out = (vi - 0.5 * wi * gauge if side == 0 else vi + 0.5 * wi * gauge) / r
            if has_slip:
                s = slip[i, side]
                s = 0.0 if math.isnan(s) else s  # np.nan_to_num, then the cap
                out = out / (1.0 - min(max(s, -cap), cap))
            out = min(max(out, -max_speed), max_speed)
            u[i, side] = out if (moving and math.isfinite(out)) else 0.0
        v_o[i], w_o[i] = vi, wi
        prev_o[i] = wi if act[i] else omega_prev[i]
        tc_o[i] = t[i] if act[i] else t_cmd[i]
        if act[i]:
            for j in range(hist - 1):
                cmd_t[i, j] = cmd_t[i, j + 1]
                cmd_u[i, j, 0], cmd_u[i, j, 1] = cmd_u[i, j + 1, 0], cmd_u[i, j + 1, 1]
            cmd_t[i, hist - 1] = t[i]
            cmd_u[i, hist - 1, 0], cmd_u[i, hist - 1, 1] = u[i, 0], u[i, 1]
    return u, v_o, w_o, prev_o, tc_o
