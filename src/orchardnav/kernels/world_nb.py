"""Compiled world step part (numba, ``cache=True``): the terramechanics slip of
``world.terramechanics.slip_from_physics`` element by element (same operations; the
Janosi-Hanamoto inverse is the same table lookup, as ``np.interp``, plus one Newton step).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

G = 9.81
MAX_SLIP = 0.95
MIN_SLIP = -0.5
MAX_SLIP_ANGLE = 0.5


@njit(cache=True, error_model="numpy")
def _fraction(x):
    if x < 1e-4:
        return x / 2.0 - x * x / 6.0
    return 1.0 - (1.0 - math.exp(-x)) / x


@njit(cache=True, error_model="numpy")
def _derivative(x):
    if x < 1e-4:
        return 0.5 - x / 3.0
    return (1.0 - math.exp(-x) * (1.0 + x)) / (x * x)


@njit(cache=True, error_model="numpy")
def _interp(x, xp, fp):
    """np.interp for one x inside [xp[0], xp[-1]] (xp increasing)."""
    n = xp.size
    if x >= xp[n - 1]:
        return fp[n - 1]
    if x <= xp[0]:
        return fp[0]
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    if xp[lo] == x:
        return fp[lo]
    slope = (fp[lo + 1] - fp[lo]) / (xp[lo + 1] - xp[lo])
    return slope * (x - xp[lo]) + fp[lo]


@njit(cache=True, error_model="numpy")
def _inverse(rho, tab_f, tab_x):
    f_last = tab_f[tab_f.size - 1]
    r = min(max(rho, 0.0), f_last) if not math.isnan(rho) else rho
    x = _interp(r, tab_f, tab_x)
    x = x - (_fraction(x) - r) / max(_derivative(x), 1e-12)
    return min(max(x, 0.0), tab_x[tab_x.size - 1])


@njit(cache=True, error_model="numpy")
def _sign(a):
    return 1.0 if a > 0.0 else (-1.0 if a < 0.0 else a)  # np.sign (0 and NaN kept)


@njit(cache=True, error_model="numpy")
def slip_from_physics(
    v, w, a, slope_lat, slope_lon, soil, strength, mass, gauge, contact_length, track_width,
    cg_height, cos_slope, tab_f, tab_x,
):  # fmt: skip
    """Slip [i_l, i_r, alpha] (n, 3) for flat inputs (n,), soil (n, 5), strength (n, 2)."""
    n = v.size
    out = np.empty((n, 3))
    W = mass * G
    L, B = contact_length, gauge
    A = track_width * L
    f_last = tab_f[tab_f.size - 1]
    for k in range(n):
        c = soil[k, 0] * 1e3
        tan_phi = math.tan(soil[k, 1] * (math.pi / 180.0))
        K = soil[k, 2]
        f_r = soil[k, 3]
        mu_max = soil[k, 4]
        shift = W * slope_lat[k] * cg_height / B
        Wl = max(0.5 * W * cos_slope + shift, 0.05 * W)
        Wr = max(0.5 * W * cos_slope - shift, 0.05 * W)
        den = 0.925 * B * abs(w[k]) + 0.15 * abs(v[k])
        mu_t = mu_max * B * w[k] / max(den, 1e-12) if den > 1e-12 else 0.0
        turn = mu_t * W * cos_slope * L / 4.0 / B
        common = -0.5 * W * slope_lon[k] + 0.5 * mass * a[k]
        Fl = f_r * Wl + common - turn
        Fr = f_r * Wr + common + turn
        s0, s1 = strength[k, 0], strength[k, 1]
        fmax_l = s0 * (A * c + Wl * tan_phi)
        fmax_r = s1 * (A * c + Wr * tan_phi)
        Fy = mass * v[k] * w[k] - W * slope_lat[k]
        fy_max = 0.5 * (s0 + s1) * (2.0 * A * c + W * cos_slope * tan_phi)
        for t in range(3):
            F = Fl if t == 0 else (Fr if t == 1 else Fy)
            fm = fmax_l if t == 0 else (fmax_r if t == 1 else fy_max)
            rho = abs(F) / max(fm, 1e-9)
            sg = _sign(F) if t < 2 else -_sign(F)
            x = sg * _inverse(rho, tab_f, tab_x) * K / L
            if t < 2:
                i = _sign(F) * MAX_SLIP if rho >= f_last else x
                out[k, t] = min(max(i, MIN_SLIP), MAX_SLIP)
            else:
                out[k, t] = min(max(math.atan(x), -MAX_SLIP_ANGLE), MAX_SLIP_ANGLE)
    return out
