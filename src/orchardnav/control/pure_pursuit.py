"""Regulated pure pursuit (a peer of the improved Stanley controller), batched.

The goal point is the first point on the path, searched forward from the estimate's foot
point, at Euclidean distance L_d from the vehicle; with alpha its bearing in the vehicle
frame the arc through it has curvature 2 sin(alpha) / L_d, so

    omega = v * 2 sin(alpha) / L_d.

Look-ahead (Nav2 Regulated Pure Pursuit's velocity-scaled look-ahead, AgOpenGPS's
speed x look-ahead gain):  L_d = clamp(k_la * |v|, L_min, L_max).

Regulation near high curvature. Nav2 RPP scales the *speed* by R / R_reg when the radius
of curvature R falls below R_reg; here the speed is set by the mission (and the integrity
monitor), so the same law scales the *look-ahead* instead, which is what AgOpenGPS does in
tight curves (a shorter goal distance cuts the corner less):

    L_d <- max(L_min, L_d * min(1, R_ahead / R_reg)),

with R_ahead = 1 / max |kappa| over the next L_d metres of path. Pure pursuit has no
curvature feed-forward and no heading term: it is the law most field robots and
AgOpenGPS users run, which is why it is a peer here.
"""

from __future__ import annotations

import numpy as np
from pydantic.dataclasses import dataclass as pdataclass

from orchardnav._types import Array
from orchardnav.control.registry import ControlInput, register
from orchardnav.control.stanley import GAINS_CONFIG, NonNeg, Pos
from orchardnav.geometry.angles import wrap_angle

_N_SEARCH = 48  # goal-point search samples along the path


@pdataclass(frozen=True, config=GAINS_CONFIG)
class PurePursuitGains:
    """Regulated pure pursuit parameters.

    Attributes:
        k_la: look-ahead time [s] (L_d = k_la * v before clamping).
        l_min, l_max: look-ahead bounds [m].
        r_reg: radius of curvature below which the look-ahead is shortened [m]
            (0 disables the regulation).
    """

    k_la: Pos = 1.0
    l_min: Pos = 0.5
    l_max: Pos = 5.0
    r_reg: NonNeg = 4.0


def lookahead_distance(gains: PurePursuitGains, v: Array, kappa_max: Array | None = None) -> Array:
    """Look-ahead distance [m]: speed-scaled, clamped, shortened near high curvature."""
    ld = np.clip(gains.k_la * np.abs(np.asarray(v, dtype=float)), gains.l_min, gains.l_max)
    if kappa_max is not None and gains.r_reg > 0:
        radius = 1.0 / np.maximum(np.abs(kappa_max), 1e-9)
        ld = np.maximum(gains.l_min, ld * np.minimum(1.0, radius / gains.r_reg))
    return ld


def goal_points(inp: ControlInput, ld: Array) -> tuple[Array, Array]:
    """First path point at distance ``ld`` (N,) from each pose, searched forward along s."""
    pose = inp.pose
    frac = np.linspace(0.0, 1.0, _N_SEARCH)
    # the path chord is never longer than the arc: searching 2 L_d of arc suffices unless
    # the vehicle is far off the path, where the foot point plus a margin is searched
    span = 2.0 * ld + np.abs(np.nan_to_num(inp.proj.e_y))
    s = np.nan_to_num(inp.proj.s)[:, None] + span[:, None] * frac[None, :]
    px, py, _, _ = inp.path.sample(s)
    d = np.hypot(px - pose[:, :1], py - pose[:, 1:2])
    beyond = d >= ld[:, None]
    j = np.where(beyond.any(axis=1), np.argmax(beyond, axis=1), _N_SEARCH - 1)
    jp = np.maximum(j - 1, 0)
    rows = np.arange(pose.shape[0])
    d0, d1 = d[rows, jp], d[rows, j]
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(d1 > d0, (ld - d0) / (d1 - d0), 1.0)
    w = np.clip(np.nan_to_num(w, nan=1.0), 0.0, 1.0)
    gx = px[rows, jp] + w * (px[rows, j] - px[rows, jp])
    gy = py[rows, jp] + w * (py[rows, j] - py[rows, jp])
    return gx, gy


def _max_curvature_ahead(inp: ControlInput, distance: Array, n: int = 12) -> Array:
    frac = np.linspace(0.0, 1.0, n)
    k = inp.path.curvature_ahead(
        np.nan_to_num(inp.proj.s)[:, None], distance[:, None] * frac[None, :]
    )
    return np.max(np.abs(k), axis=1)


@register("pure-pursuit")
def pure_pursuit(gains: PurePursuitGains, inp: ControlInput) -> Array:
    """Yaw-rate command [rad/s] of regulated pure pursuit (limits applied by the caller)."""
    v = np.nan_to_num(np.asarray(inp.v, dtype=float))
    ld0 = lookahead_distance(gains, v)
    ld = lookahead_distance(gains, v, _max_curvature_ahead(inp, ld0))
    gx, gy = goal_points(inp, ld)
    pose = inp.pose
    alpha = wrap_angle(np.arctan2(gy - pose[:, 1], gx - pose[:, 0]) - pose[:, 2])
    dist = np.maximum(np.hypot(gx - pose[:, 0], gy - pose[:, 1]), 1e-3)
    # the goal can be nearer than L_d only at the end of the path; use its real distance
    ell = np.minimum(ld, np.maximum(dist, gains.l_min))
    omega = v * 2.0 * np.sin(alpha) / ell
    return np.where(np.isfinite(omega), omega, 0.0)
