"""Compiled GNSS receiver epoch (numba, ``cache=True``): ``sensors.gnss.gnss_epoch``
(fix-type chain, biases, heading dropouts, multipath, reported accuracies) one vehicle at
a time with the same operations as the numpy reference.
"""

from __future__ import annotations

import math

import numpy as np

from orchardnav.kernels._numba import njit
from orchardnav.kernels.imm_nb import wrap

NONE, DGPS, RTK_FLOAT, RTK_FIXED = 0, 2, 3, 4


@njit(cache=True, error_model="numpy", forceinline=True, _nrt=False)
def _next_fix(fix, u, c, dt, n_out, dest, base, slope, min_rate):
    """``sensors.gnss.step_fix_chain`` for one vehicle: the destinations of ``fix`` with
    rates max(min_rate, base + slope c) partition [0, p_leave); u beyond: stay. The rates
    are computed twice (the same operations) instead of kept in an array: no allocation
    per vehicle, no reference counts (``_nrt=False``, docs/speed.md)."""
    k = n_out[fix]
    if k == 0:
        return fix
    total = 0.0
    for j in range(k):
        total += max(min_rate, base[fix, j] + slope[fix, j] * c)
    p_leave = 1.0 - math.exp(-total * dt)
    safe = total if total > 0 else 1.0
    cum = 0.0
    idx = 0
    for j in range(k):
        cum += max(min_rate, base[fix, j] + slope[fix, j] * c)
        if u >= cum / safe * p_leave:
            idx += 1
    return dest[fix, idx] if idx < k else fix


@njit(cache=True, error_model="numpy")
def gnss_epoch(
    fix0, bias_float, bias_dgps, heading_ok, pose, density, normals, uniforms, n_out, dest,
    base, slope, min_rate, dt, forced_all, forced_head, ou, sigma, hsig, nominal, drop,
    p_rec, mp_prob, mp_jump, lever, heading_offset, spread,
):  # fmt: skip
    """One epoch for B vehicles. ``ou`` (a_float, c_float, a_dgps, c_dgps): the biases'
    OU step a x + c n; ``sigma``/``hsig``/``nominal`` (5,): position, heading and
    reported sigma per fix code (NaN: none); ``drop``, ``mp_prob``, ``mp_jump``: (base,
    slope) of the heading-drop rate and multipath probability, jump size range [m].
    Returns fix, both biases, heading_ok, z (B, 3), h_acc and heading_acc."""
    nb = fix0.size
    fix_o = np.empty(nb, dtype=np.int64)
    bf_o = np.empty((nb, 2))
    bd_o = np.empty((nb, 2))
    hok_o = np.empty(nb, dtype=np.bool_)
    z = np.empty((nb, 3))
    h_acc = np.empty(nb)
    head_acc = np.empty(nb)
    lf, ll = lever[0], lever[1]
    for b in range(nb):
        c = density[b]
        f = _next_fix(fix0[b], uniforms[b, 0], c, dt, n_out, dest, base, slope, min_rate)
        if forced_all:
            f = NONE
        fix_o[b] = f
        for j in range(2):
            bf_o[b, j] = ou[0] * bias_float[b, j] + ou[1] * normals[b, j]
            bd_o[b, j] = ou[2] * bias_dgps[b, j] + ou[3] * normals[b, 2 + j]
        p_drop = 1.0 - math.exp(-max(0.0, drop[0] + drop[1] * c) * dt)
        h_ok = uniforms[b, 1] >= p_drop if heading_ok[b] else uniforms[b, 1] < p_rec
        hok_o[b] = h_ok
        th = pose[b, 2]
        ax = pose[b, 0] + lf * math.cos(th) - ll * math.sin(th)
        ay = pose[b, 1] + lf * math.sin(th) + ll * math.cos(th)
        bx, by = 0.0, 0.0
        if f == RTK_FLOAT:
            bx, by = bf_o[b, 0], bf_o[b, 1]
        elif f == DGPS:
            bx, by = bd_o[b, 0], bd_o[b, 1]
        mp = min(max(mp_prob[0] + mp_prob[1] * c, 0.0), 1.0)
        jx, jy = 0.0, 0.0
        if uniforms[b, 2] < mp:
            ang = 2.0 * math.pi * uniforms[b, 3]
            mag = mp_jump[0] + (mp_jump[1] - mp_jump[0]) * uniforms[b, 4]
            jx, jy = mag * math.cos(ang), mag * math.sin(ang)
        sig = sigma[f]
        has_head = h_ok and f != NONE and not forced_head
        hs = hsig[f]
        if f == NONE:
            z[b, 0], z[b, 1], h_acc[b] = np.nan, np.nan, np.nan
        else:
            z[b, 0] = ax + bx + sig * normals[b, 4] + jx
            z[b, 1] = ay + by + sig * normals[b, 5] + jy
            h_acc[b] = nominal[f] * math.exp(spread * normals[b, 7])
        if has_head:
            z[b, 2] = wrap(th - heading_offset + hs * normals[b, 6])
            head_acc[b] = hs * math.exp(spread * normals[b, 8])
        else:
            z[b, 2], head_acc[b] = np.nan, np.nan
    return fix_o, bf_o, bd_o, hok_o, z, h_acc, head_acc
