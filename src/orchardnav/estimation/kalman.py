"""Batched (extended) Kalman filter primitives: pure functions on arrays.

Shapes: state ``x`` (..., n), covariance ``P`` (..., n, n), measurement ``z`` (..., m),
``H`` (..., m, n), ``R`` (..., m, m). Leading axes are batch axes (trials, models).

Partial measurements use a boolean ``mask`` (..., m): a component that is False is
dropped exactly (its innovation, its row of H and its cross-covariances are zeroed and
its variance set to 1, so it adds nothing to the gain and a model-independent constant
to the log-likelihood, which cancels in IMM mode probabilities).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from orchardnav._types import Array
from orchardnav.estimation.ordered import inv_det, matmul, osum
from orchardnav.geometry.angles import wrap_angle

LOG_2PI = float(np.log(2.0 * np.pi))


def symmetrize(P: Array) -> Array:
    """(P + P^T) / 2 over the last two axes."""
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def predict_covariance(P: Array, F: Array, Q: Array, ordered: bool = False) -> Array:
    """P+ = F P F^T + Q, kept symmetric (``ordered``: see :func:`update`)."""
    mm = matmul if ordered else np.matmul
    return symmetrize(mm(mm(F, P), np.swapaxes(F, -1, -2)) + Q)


def innovation(z: Array, z_pred: Array, angle_mask: Array | None) -> Array:
    """z - z_pred with angle components wrapped."""
    nu = z - z_pred
    if angle_mask is not None and np.any(angle_mask):
        nu = np.where(angle_mask, wrap_angle(nu), nu)
    return nu


class UpdateResult(NamedTuple):
    """Posterior and diagnostics of a batched measurement update."""

    x: Array  # (..., n)
    P: Array  # (..., n, n)
    nu: Array  # (..., m) innovation (masked components 0)
    S: Array  # (..., m, m) innovation covariance (masked rows/cols identity)
    nis: Array  # (...,) normalised innovation squared
    loglik: Array  # (...,) log N(nu; 0, S)
    dof: Array  # (...,) number of components used


def apply_mask(nu: Array, H: Array, R: Array, mask: Array | None) -> tuple[Array, Array, Array]:
    """Zero masked components so that they drop out of the update exactly."""
    if mask is None:
        return nu, H, R
    m = mask.astype(float)
    nu = nu * m
    H = H * m[..., :, None]
    outer = m[..., :, None] * m[..., None, :]
    eye = np.eye(R.shape[-1])
    R = R * outer + eye * (1.0 - m)[..., None, :]
    return nu, H, R


def update(
    x: Array,
    P: Array,
    nu: Array,
    H: Array,
    R: Array,
    mask: Array | None = None,
    state_angle_mask: Array | None = None,
    ordered: bool = False,
) -> UpdateResult:
    """EKF update with innovation ``nu`` = z - h(x); Joseph form keeps P SPD.

    ``state_angle_mask`` (n,) marks state components to wrap after the update.
    ``ordered``: every product, sum and the inverse in the compiled kernels' order
    (``estimation.ordered``; the IMM pose estimator, whose kernels give the same bits);
    False: numpy's ``@`` and LAPACK (the estimators without a compiled twin, whose
    published results were computed so).
    """
    nu, H, R = apply_mask(nu, H, R, mask)
    mm = matmul if ordered else np.matmul
    Ht = np.swapaxes(H, -1, -2)
    PHt = mm(P, Ht)
    S = symmetrize(mm(H, PHt) + R)
    # small (m x m) and SPD: one inverse serves gain and NIS
    S_inv, det = inv_det(S) if ordered else (np.linalg.inv(S), np.linalg.det(S))
    K = mm(PHt, S_inv)
    x_new = x + mm(K, nu[..., None])[..., 0]
    if state_angle_mask is not None:
        x_new = np.where(state_angle_mask, wrap_angle(x_new), x_new)
    n = x.shape[-1]
    IKH = np.eye(n) - mm(K, H)
    IKHt, Kt = np.swapaxes(IKH, -1, -2), np.swapaxes(K, -1, -2)
    if ordered:  # Joseph form as one product [IKH P, K R] [IKH, K]^T: one sum, as the kernel
        left = np.concatenate([mm(IKH, P), mm(K, R)], axis=-1)
        P_new = symmetrize(mm(left, np.concatenate([IKHt, Kt], axis=-2)))
        nis = osum(nu * mm(S_inv, nu[..., None])[..., 0])
    else:
        P_new = symmetrize(IKH @ P @ IKHt + K @ R @ Kt)
        nis = (nu[..., None, :] @ S_inv @ nu[..., :, None])[..., 0, 0]
    logdet = np.log(det)
    dof = np.full(nis.shape, nu.shape[-1], dtype=float) if mask is None else np.sum(mask, axis=-1)
    loglik = -0.5 * (nis + logdet + nu.shape[-1] * LOG_2PI)
    return UpdateResult(x_new, P_new, nu, S, nis, loglik, dof.astype(float))
