"""The compiled twin of ``control.stanley.improved_stanley`` (broadcasting wrapper); the
numpy function stays the reference (tests/test_kernels.py compares both)."""

from __future__ import annotations

import numpy as np

from orchardnav.kernels.paths import same_shape_floats


def improved_stanley(e_y, e_theta, v, kappa_ahead, gains, wheelbase_eq, sigma_lat=None):
    """Same arguments and result as the reference."""
    from orchardnav.kernels import control_nb

    arrs = [e_y, e_theta, v, kappa_ahead] + ([] if sigma_lat is None else [sigma_lat])
    b = same_shape_floats(arrs)
    if b is None:
        b = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in arrs))
    flat = [np.ascontiguousarray(a).reshape(-1) for a in b]
    sig = flat[4] if sigma_lat is not None else flat[0]
    k_psi = wheelbase_eq if gains.k_psi is None else gains.k_psi
    out = control_nb.improved_stanley(
        flat[0], flat[1], flat[2], flat[3], sig, sigma_lat is not None, float(gains.k_e),
        float(gains.k_theta), float(gains.k_soft), bool(gains.dynamic), float(gains.v_ref),
        float(gains.sigma_ref**2), float(gains.gain_min), float(gains.c_kappa),
        float(wheelbase_eq), bool(gains.feedforward), float(k_psi),
    )  # fmt: skip
    shape = b[0].shape
    return out[0] if shape == () else out.reshape(shape)
