"""Compiled scoring of one control period of the simulator (numba, ``cache=True``): what
``sim.loop._step`` does after the navigators commanded, for B simulated vehicles in one
call. The true pose (and the GNSS fix) is projected onto the path (``path_nb``'s
window search, global fallback and refinement, as ``Path.project``), the error
statistics (``metrics.AbsErrorAccumulator.add``), the safety counts
(``sim.loop._Stats.safety_step``) and the GNSS counts (``_Stats.gnss``) are updated in
place, and the trials that reached the end are marked finished. Same operations, in the
same order, as the numpy code in ``sim.loop``, which stays the reference
(tests/test_bit_identity.py compares the closed loops with ``==``).
"""

from __future__ import annotations

import math

import numpy as np

from orchardnav.kernels._numba import njit
from orchardnav.kernels.path_nb import fallback_one, refine_one, window_one

GO, SLOW, STOP = 0, 1, 2  # safety.integrity's levels
WINDOW_BACK = 1.0  # sim.loop._project_truth's window [m]
FALLBACK_DISTANCE = 1.0  # Path.project's default


@njit(cache=True, error_model="numpy", _nrt=False)
def _bounds(s_lo, s_hi, ds, m):
    """``Path.project``'s sample bounds of one leg [s_lo, s_hi] [m]."""
    k_lo = int(min(max(np.rint(s_lo / ds), 0.0), float(m - 2)))
    k_hi = int(min(max(np.rint(s_hi / ds), 0.0), float(m - 1)))
    return k_lo, max(k_hi, k_lo + 1)


@njit(cache=True, error_model="numpy", _nrt=False)
def _accumulate(acc, c, b, e, mask):
    """``AbsErrorAccumulator.add`` for channel c of trial b; ``acc`` (6, K, B) holds its
    n, s1, s2, ss, mx, mn."""
    m = mask and math.isfinite(e)
    a = abs(e) if m else 0.0
    acc[0, c, b] += 1.0 if m else 0.0
    acc[1, c, b] += a
    acc[2, c, b] += a * a
    acc[3, c, b] += e if m else 0.0
    if m:
        acc[4, c, b] = max(acc[4, c, b], a)
        acc[5, c, b] = min(acc[5, c, b], a)


@njit(cache=True, error_model="numpy")
def score_period(
    pose, z, arrived, fix, has_batch, s_true, leg, legs_on, leg_lo, leg_hi, active, status,
    at_end, t, dt, path_f, pad32, x0, y0, ds, w, m, length, sw_axis, sw_key, sw_x, sw_y,
    sw_order, acc, counts, departed, prev_status, fix_counts, finished_at, searched, g_idx,
):  # fmt: skip
    """Score control period t [s] of B vehicles (index b) whose true poses are ``pose``
    (B, 3) and, with ``has_batch``, whose GNSS epoch is ``z`` (B, 3), ``arrived``, ``fix``
    (B,). ``s_true`` (B,) is the last projection (the window's hint); ``leg`` (B,) the
    navigators' legs when ``legs_on`` (bounds ``leg_lo``, ``leg_hi`` [m]); ``active``
    (B,) the trials still driving, with the navigators' ``status`` and ``at_end`` (B,).

    Updated in place: ``acc`` (6, 4, B) the error statistics of e_y, e_theta against the
    truth and against the fix; ``counts`` (4, B) departures, stops, slow [s], stopped
    [s]; ``departed``, ``prev_status`` (B,); ``fix_counts`` (B, 5) and ``counts``' GNSS
    epochs (row 4); ``finished_at`` (B,).

    Returns (code, projection (3, 2 B): s, e_y, e_theta of the truth (first B) and the
    fix, the fix's lateral error (B,), the trials still driving after t (B,)). Code 1
    (nothing updated): the global search of some queries is a tie (``ties`` (2 B,)
    marks them; their positions are ``projection`` rows 0, 1); the caller calls again
    with ``searched`` 1 and the KD tree's sample for them in ``g_idx`` (2 B,) (-1: the
    window's; -2 elsewhere: the kernel's own search)."""
    B = pose.shape[0]
    nq = 2 * B if has_batch else B
    X, Y, H, C, S, D, CX, CY = (
        path_f[0], path_f[1], path_f[2], path_f[3], path_f[4], path_f[5], path_f[6], path_f[7]
    )  # fmt: skip
    q = np.empty((nq, 3))
    klo = np.zeros(nq, dtype=np.intp)
    khi = np.zeros(nq, dtype=np.intp)
    idx = np.zeros(nq, dtype=np.intp)
    ties = np.zeros(nq, dtype=np.bool_)
    proj = np.full((3, nq), np.nan)
    ey_m = np.full(B, np.nan)
    still = active.copy()
    need = False
    for j in range(nq):
        b = j % B
        if not active[b]:
            continue
        for c in range(3):
            v = z[b, c] if j >= B else pose[b, c]
            q[j, c] = v if math.isfinite(v) else pose[b, c]
        if legs_on:
            klo[j], khi[j] = _bounds(leg_lo[leg[b]], leg_hi[leg[b]], ds, m)
        k = window_one(
            pad32[0], pad32[1], x0, y0, q[j, 0], q[j, 1], s_true[b], WINDOW_BACK, ds, w, m,
            klo[j], khi[j], legs_on,
        )  # fmt: skip
        if searched and g_idx[j] != -2:
            g = g_idx[j]
            idx[j] = g if g >= 0 and (not legs_on or (g >= klo[j] and g <= khi[j])) else k
            continue
        g, tie = fallback_one(
            X, Y, sw_axis, sw_key, sw_x, sw_y, sw_order, k, q[j, 0], q[j, 1], s_true[b],
            FALLBACK_DISTANCE,
        )  # fmt: skip
        inside = not legs_on or (g >= klo[j] and g <= khi[j])
        idx[j] = g if g >= 0 and inside else k
        if tie:
            ties[j] = need = True
            proj[0, j], proj[1, j] = q[j, 0], q[j, 1]
    if need:
        return 1, proj, ey_m, still, ties
    for j in range(nq):
        if active[j % B]:
            sp, e_y, e_th, _, _, _, _, _, _ = refine_one(
                X, Y, H, C, S, D, CX, CY, idx[j], q[j, 0], q[j, 1], q[j, 2], klo[j], khi[j],
                legs_on,
            )  # fmt: skip
            proj[0, j], proj[1, j], proj[2, j] = sp, e_y, e_th
    end = length - 1e-6
    for b in range(B):
        act = active[b]
        if has_batch:  # _Stats.gnss
            counts[4, b] += 1.0 if act else 0.0
            fix_counts[b, min(max(fix[b], 0), 4)] += 1.0 if act else 0.0
        e_y, e_th = proj[1, b], proj[2, b]
        use = act and proj[0, b] < end
        # _Stats.safety_step
        dep = use and abs(e_y) > 0.5 and status[b] == GO
        counts[0, b] += 1.0 if dep and not departed[b] else 0.0
        departed[b] = dep
        stop_now = act and status[b] == STOP and not at_end[b]
        counts[1, b] += 1.0 if stop_now and prev_status[b] != STOP else 0.0
        counts[2, b] += dt * (1.0 if act and status[b] == SLOW else 0.0)
        counts[3, b] += dt * (1.0 if stop_now else 0.0)
        if act:
            prev_status[b] = status[b]
        # the errors against the truth and against the fix
        _accumulate(acc, np.int64(0), b, e_y, use)
        _accumulate(acc, np.int64(1), b, e_th, use)
        if has_batch:
            has = arrived[b] and fix[b] > 0 and math.isfinite(z[b, 0]) and math.isfinite(z[b, 1])
            if has:
                ey_m[b] = proj[1, B + b]
            use_m = use and has
            _accumulate(acc, np.int64(2), b, ey_m[b], use_m)
            _accumulate(acc, np.int64(3), b, proj[2, B + b], use_m and math.isfinite(z[b, 2]))
        else:
            _accumulate(acc, np.int64(2), b, math.nan, use)
            _accumulate(acc, np.int64(3), b, math.nan, use)
        if act and at_end[b]:  # the end of the path: finished
            finished_at[b] = t
            still[b] = False
    return 0, proj, ey_m, still, ties
