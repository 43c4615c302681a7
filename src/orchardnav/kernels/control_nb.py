"""Compiled improved Stanley law (numba, ``cache=True``): ``control.stanley.improved_stanley``
element by element (same operations, same gain schedule)."""

from __future__ import annotations

import math

import numpy as np

from orchardnav.kernels._numba import njit


@njit(cache=True, error_model="numpy", _nrt=False)
def _fin(a):
    return a if math.isfinite(a) else 0.0


@njit(cache=True, error_model="numpy", _nrt=False)
def improved_one(
    e_y, e_theta, v, kappa, sigma, has_sigma, k_e0, k_theta0, k_soft, dynamic, v_ref,
    sigma_ref2, gain_min, c_kappa, wheelbase_eq, feedforward, k_psi,
):  # fmt: skip
    """:func:`improved_stanley` for one vehicle (scalars)."""
    ey, eth, vk, ka = _fin(e_y), _fin(e_theta), abs(_fin(v)), _fin(kappa)
    k_e, k_th = k_e0, k_theta0
    if dynamic:
        vv = max(vk, 1e-3)
        k_th = k_th * min(1.0, v_ref / vv)
        r = v_ref / vv
        k_e = k_e * min(1.0, r * r * (k_soft + vv) / (k_soft + v_ref))
        if has_sigma:
            s = _fin(sigma)
            g = sigma_ref2 / (sigma_ref2 + s * s)
            k_e = k_e * max(gain_min, g)
        k_e = k_e / (1.0 + c_kappa * wheelbase_eq * abs(ka))
    d = -k_th * eth - math.atan(k_e * ey / (k_soft + vk))
    if feedforward:
        d = d + math.atan(k_psi * ka)
    return d


@njit(cache=True, error_model="numpy")
def improved_stanley(
    e_y, e_theta, v, kappa, sigma, has_sigma, k_e0, k_theta0, k_soft, dynamic, v_ref,
    sigma_ref2, gain_min, c_kappa, wheelbase_eq, feedforward, k_psi,
):  # fmt: skip
    """Steering angle [rad] for flat inputs (n,); ``sigma`` is read when ``has_sigma``."""
    n = e_y.size
    out = np.empty(n)
    for k in range(n):
        out[k] = improved_one(
            e_y[k], e_theta[k], v[k], kappa[k], sigma[k], has_sigma, k_e0, k_theta0, k_soft,
            dynamic, v_ref, sigma_ref2, gain_min, c_kappa, wheelbase_eq, feedforward, k_psi,
        )  # fmt: skip
    return out
