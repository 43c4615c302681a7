"""Tracked-vehicle kinematics with slip (specification §2), pure and batched.

State x = [x, y, theta] (ENU m, m, rad), input u = [omega_l, omega_r] (sprocket
angular velocities, rad/s), slip eta = [i_l, i_r, alpha] (longitudinal slip ratios,
slip angle rad). Every function broadcasts over leading axes: ``x`` (..., 3),
``u`` (..., 2), ``eta`` (..., 3).

    v_l = r w_l (1 - i_l)     v_r = r w_r (1 - i_r)
    v = (v_l + v_r) / 2       w = (v_r - v_l) / B
    x+ = x + T v (cos th - sin th tan a)
    y+ = y + T v (sin th + cos th tan a)
    th+ = th + T w

The Jacobians carry the time step T that the paper's (7)-(8) omit.
"""

from __future__ import annotations

import numpy as np

from orchardnav._types import Array
from orchardnav.geometry.angles import wrap_angle


def body_velocity(u: Array, eta: Array, r: float, B: float) -> tuple[Array, Array]:
    """Forward speed v [m/s] and yaw rate omega [rad/s] of the chassis."""
    vl = r * u[..., 0] * (1.0 - eta[..., 0])
    vr = r * u[..., 1] * (1.0 - eta[..., 1])
    return 0.5 * (vl + vr), (vr - vl) / B


def _direction(theta: Array, alpha: Array) -> tuple[Array, Array]:
    ta = np.tan(alpha)
    c, s = np.cos(theta), np.sin(theta)
    return c - s * ta, s + c * ta


def step(x: Array, u: Array, eta: Array, T: float, r: float, B: float) -> Array:
    """One Euler step of length T [s]; theta wrapped to (-pi, pi]."""
    v, w = body_velocity(u, eta, r, B)
    cx, cy = _direction(x[..., 2], eta[..., 2])
    out = np.empty(np.broadcast_shapes(x.shape, (*v.shape, 3)))
    out[..., 0] = x[..., 0] + T * v * cx
    out[..., 1] = x[..., 1] + T * v * cy
    out[..., 2] = wrap_angle(x[..., 2] + T * w)
    return out


def jac_state(x: Array, u: Array, eta: Array, T: float, r: float, B: float) -> Array:
    """A = df/dx (..., 3, 3): identity with A[0,2] = -T v (sin th + cos th tan a),
    A[1,2] = T v (cos th - sin th tan a) (specification §2)."""
    return step_with_jacobians(x, u, eta, T, r, B)[1]


def jac_input(x: Array, u: Array, eta: Array, T: float, r: float, B: float) -> Array:
    """G = df/du (..., 3, 2) at fixed slip: G[0:2, j] = T r (1 - i_j) / 2 * direction,
    G[2, l] = -T r (1 - i_l) / B, G[2, r] = T r (1 - i_r) / B."""
    return step_with_jacobians(x, u, eta, T, r, B)[2]


def step_with_jacobians(
    x: Array, u: Array, eta: Array, T: float, r: float, B: float
) -> tuple[Array, Array, Array]:
    """:func:`step`, :func:`jac_state` and :func:`jac_input` in one pass (shared terms)."""
    kl = r * (1.0 - eta[..., 0])
    kr = r * (1.0 - eta[..., 1])
    vl = kl * u[..., 0]
    vr = kr * u[..., 1]
    v = 0.5 * (vl + vr)
    w = (vr - vl) / B
    cx, cy = _direction(x[..., 2], eta[..., 2])
    shape = np.broadcast_shapes(x.shape[:-1], v.shape)
    xp = np.empty((*shape, 3))
    xp[..., 0] = x[..., 0] + T * v * cx
    xp[..., 1] = x[..., 1] + T * v * cy
    xp[..., 2] = wrap_angle(x[..., 2] + T * w)
    A = np.zeros((*shape, 3, 3))
    A[..., 0, 0] = A[..., 1, 1] = A[..., 2, 2] = 1.0
    A[..., 0, 2] = -T * v * cy
    A[..., 1, 2] = T * v * cx
    G = np.empty((*shape, 3, 2))
    G[..., 0, 0] = 0.5 * T * kl * cx
    G[..., 0, 1] = 0.5 * T * kr * cx
    G[..., 1, 0] = 0.5 * T * kl * cy
    G[..., 1, 1] = 0.5 * T * kr * cy
    G[..., 2, 0] = -T * kl / B
    G[..., 2, 1] = T * kr / B
    return xp, A, G


def integrate(
    x: Array, u_seq: Array, eta_seq: Array, T: float, r: float, B: float, yaw_rate_extra: Array
) -> Array:
    """K Euler steps at once: x (N, 3), u_seq (N, K, 2), eta_seq (N, K, 3) -> final pose (N, 3).

    Equal to K calls of :func:`step` (each with heading at the start of its step), with an
    extra yaw rate ``yaw_rate_extra`` (N,) [rad/s] (a disturbance) added to every step.
    """
    v, w = body_velocity(u_seq, eta_seq, r, B)  # (N, K)
    w = w + yaw_rate_extra[:, None]
    dth = T * w
    th_start = x[:, 2:3] + np.cumsum(dth, axis=1) - dth  # heading at the start of each step
    cx, cy = _direction(th_start, eta_seq[..., 2])
    out = np.empty_like(x)
    out[:, 0] = x[:, 0] + T * np.sum(v * cx, axis=1)
    out[:, 1] = x[:, 1] + T * np.sum(v * cy, axis=1)
    out[:, 2] = wrap_angle(x[:, 2] + np.sum(dth, axis=1))
    return out
