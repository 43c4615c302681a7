"""A reduced terramechanics model of a skid-steered tracked vehicle (the world's slip).

Slip is not drawn: it follows from the thrust each track must develop and from what the
soil under it can give. Quasi-static, per world step and per track (Wong, Theory of
Ground Vehicles, ch. 2 and 4; docs/world-parameters.md has every parameter's source):

Shear strength and thrust (Janosi & Hanamoto 1961). With the shear displacement growing
along the contact as j = i x, tau = tau_max (1 - exp(-j/K)) and tau_max = c + p tan(phi),
the thrust of a track of contact length L and area A = b L carrying W_t is

    F(i) = F_max (1 - K / (i L) (1 - exp(-i L / K))),    F_max = A c + W_t tan(phi),

monotone in i. The slip that produces a demanded thrust is its inverse (a precomputed
monotone table plus one Newton step, batched), odd in F (a braking track skids, i < 0).
A demand beyond F_max spins the track (i clipped at 0.95).

Thrust demand per track (outer +, inner -):

    F_l,r = f_r W_l,r - (W/2) sin(beta) cos(psi_d - theta) + m a / 2 -/+ M_r / B,
    M_r = mu_t W cos(beta) L / 4   (skid-steer turning resistance moment, Wong 4.x),
    mu_t = mu_max / (0.925 + 0.15 R / B)   (Nikitin & Sergeev's empirical law in Wong:
                                          lateral resistance falls with turning radius R),

R = |v / omega| from the sprocket speeds (quasi-static). On a cross slope the downhill
track carries more load: W_l,r = W cos(beta) / 2 +/- W sin(beta_lat) h / B.

Side slip. The tracks must supply the lateral force F_y = m v omega - W sin(beta_lat)
(centripetal minus the lateral gravity component, left positive). A side-slip angle alpha
makes the lateral shear displacement grow as j_y = x tan(alpha) along the contact, so the
same Janosi-Hanamoto form gives the lateral force against tan(alpha) with
F_y,max = 2 A c + W cos(beta) tan(phi); tan(alpha) is its inverse, opposite to F_y.

Everything works on arrays with any leading shape; nothing is tuned to a method.
"""

from __future__ import annotations

import numpy as np

from orchardnav._types import Array

G = 9.81  # [m/s^2]
MAX_SLIP = 0.95
MIN_SLIP = -0.5
MAX_SLIP_ANGLE = 0.5  # [rad]


def jh_fraction(x: Array) -> Array:
    """F / F_max = 1 - (1 - exp(-x)) / x of the Janosi-Hanamoto relation at x = |i| L / K >= 0
    (x/2 - x^2/6 near 0)."""
    x = np.asarray(x, dtype=float)
    small = x < 1e-4
    xs = np.where(small, 1.0, x)
    return np.where(small, x / 2.0 - x * x / 6.0, 1.0 - (1.0 - np.exp(-xs)) / xs)


def _jh_derivative(x: Array) -> Array:
    small = x < 1e-4
    xs = np.where(small, 1.0, x)
    return np.where(small, 0.5 - x / 3.0, (1.0 - np.exp(-xs) * (1.0 + xs)) / (xs * xs))


_X = np.concatenate([[0.0], np.geomspace(1e-6, 400.0, 800)])
_F = jh_fraction(_X)


def jh_table() -> tuple[Array, Array]:
    """The Janosi-Hanamoto table (thrust fraction, slip variable) that ``jh_inverse``
    interpolates (the compiled kernels use the same one)."""
    return _F, _X


def jh_inverse(rho: Array) -> Array:
    """x >= 0 with jh_fraction(x) = rho for rho in [0, 1); the table's end (x = 400) beyond."""
    rho = np.clip(np.asarray(rho, dtype=float), 0.0, _F[-1])
    x = np.interp(rho, _F, _X)
    x = x - (jh_fraction(x) - rho) / np.maximum(_jh_derivative(x), 1e-12)  # one Newton step
    return np.clip(x, 0.0, _X[-1])


def thrust_for_slip(i: Array, f_max: Array, K: Array, L: float) -> Array:
    """Janosi-Hanamoto thrust [N] of a track at slip i (odd in i)."""
    i = np.asarray(i, dtype=float)
    return np.sign(i) * f_max * jh_fraction(np.abs(i) * L / K)


def slip_for_thrust(F: Array, f_max: Array, K: Array, L: float) -> Array:
    """The slip i at which a track develops thrust F [N] (inverse of :func:`thrust_for_slip`),
    clipped to [-0.5, 0.95] (a demand beyond F_max spins the track)."""
    F = np.asarray(F, dtype=float)
    rho = np.abs(F) / np.maximum(f_max, 1e-9)
    i = np.sign(F) * jh_inverse(rho) * K / L
    return np.clip(np.where(rho >= _F[-1], np.sign(F) * MAX_SLIP, i), MIN_SLIP, MAX_SLIP)


def lateral_coefficient(mu_max: Array, v: Array, w: Array, B: float) -> Array:
    """Signed mu_t = mu_max / (0.925 + 0.15 R / B) with R = |v / w| (sign of w), written
    mu_max B w / (0.925 B |w| + 0.15 |v|): 0 on a straight line, mu_max / 0.925 in a pivot."""
    den = 0.925 * B * np.abs(w) + 0.15 * np.abs(v)
    return np.where(den > 1e-12, mu_max * B * w / np.maximum(den, 1e-12), 0.0)


def slip_from_physics(
    v: Array,
    w: Array,
    a: Array,
    slope_lat: Array,
    slope_lon: Array,
    soil: Array,
    strength: Array,
    mass: float,
    gauge: float,
    contact_length: float,
    track_width: float,
    cg_height: float,
    cos_slope: float = 1.0,
) -> Array:
    """Slip [i_l, i_r, alpha] (..., 3) from the motion and the soil.

    Args:
        v, w, a: nominal speed [m/s], yaw rate [rad/s] and acceleration [m/s^2] (from the
            sprocket speeds), shape (...).
        slope_lat: sin of the lateral slope, + when downhill is to the vehicle's left (...).
        slope_lon: sin of the longitudinal slope, + when heading downhill (...).
        soil: (..., 5) parameters in the order of ``soil.SOIL_PARAM_NAMES``
            (c [kPa], phi [deg], K [m], f_r, mu_max).
        strength: (..., 2) multiplicative variation of each track's shear strength [-].
        mass [kg], gauge B [m], contact_length L [m], track_width b [m], cg_height h [m].
        cos_slope: cos of the slope angle (normal load).
    """
    c = soil[..., 0] * 1e3
    tan_phi = np.tan(np.radians(soil[..., 1]))
    K = soil[..., 2]
    f_r = soil[..., 3]
    mu_max = soil[..., 4]
    W = mass * G
    L, B = contact_length, gauge
    A = track_width * L
    shift = W * slope_lat * cg_height / B  # load moved to the downhill track
    Wl = np.maximum(0.5 * W * cos_slope + shift, 0.05 * W)
    Wr = np.maximum(0.5 * W * cos_slope - shift, 0.05 * W)
    mu_t = lateral_coefficient(mu_max, v, w, B)
    turn = mu_t * W * cos_slope * L / 4.0 / B  # M_r / B, signed: + for a left turn
    common = -0.5 * W * slope_lon + 0.5 * mass * a
    Fl = f_r * Wl + common - turn
    Fr = f_r * Wr + common + turn
    fmax_l = strength[..., 0] * (A * c + Wl * tan_phi)
    fmax_r = strength[..., 1] * (A * c + Wr * tan_phi)
    Fy = mass * v * w - W * slope_lat
    fy_max = 0.5 * (strength[..., 0] + strength[..., 1]) * (2.0 * A * c + W * cos_slope * tan_phi)
    # the three Janosi-Hanamoto inversions at once: left, right, lateral
    F = np.stack(np.broadcast_arrays(Fl, Fr, Fy), axis=-1)
    fmax = np.stack(np.broadcast_arrays(fmax_l, fmax_r, fy_max), axis=-1)
    rho = np.abs(F) / np.maximum(fmax, 1e-9)
    inv = jh_inverse(rho)
    Kb = np.asarray(K)[..., None]
    sgn = np.sign(F)
    sgn[..., 2] = -sgn[..., 2]  # the side slip opposes the lateral force
    x = sgn * inv * Kb / L  # same operation order as slip_for_thrust
    out = np.empty(F.shape)
    spin = rho[..., :2] >= _F[-1]
    out[..., :2] = np.clip(
        np.where(spin, np.sign(F[..., :2]) * MAX_SLIP, x[..., :2]), MIN_SLIP, MAX_SLIP
    )
    out[..., 2] = np.clip(np.arctan(x[..., 2]), -MAX_SLIP_ANGLE, MAX_SLIP_ANGLE)
    return out


def steady_slip(soil: Array, thrust_per_track: Array, vehicle) -> Array:
    """Closed-form steady slip of a track on flat ground (no turn, no slope variation)
    carrying half the weight and developing ``thrust_per_track`` [N]; ``soil`` (..., 5)."""
    W_t = 0.5 * vehicle.mass * G
    f_max = vehicle.track_width * vehicle.contact_length * soil[..., 0] * 1e3 + W_t * np.tan(
        np.radians(soil[..., 1])
    )
    return slip_for_thrust(thrust_per_track, f_max, soil[..., 2], vehicle.contact_length)


def cruise_slip_range(cls, vehicle, extra_thrust_ratio: float = 0.0) -> tuple[float, float]:
    """Range of the steady straight-line slip [lo, hi] on soil class ``cls`` over its
    published parameter box: thrust (f_r + extra_thrust_ratio) x the track load. The slip
    grows with f_r and K and falls with c and phi, so the extremes are two corners."""
    r = cls.ranges()  # (5, 2): c, phi, K, f_r, mu
    W_t = 0.5 * vehicle.mass * G
    strong = np.array([r[0, 1], r[1, 1], r[2, 0], r[3, 0], r[4, 0]])
    weak = np.array([r[0, 0], r[1, 0], r[2, 1], r[3, 1], r[4, 1]])
    lo = steady_slip(strong, (strong[3] + extra_thrust_ratio) * W_t, vehicle)
    hi = steady_slip(weak, (weak[3] + extra_thrust_ratio) * W_t, vehicle)
    return float(lo), float(hi)
