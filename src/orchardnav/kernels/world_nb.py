"""Compiled world step (numba, ``cache=True``): the terramechanics slip of
``world.terramechanics.slip_from_physics`` element by element (same operations; the
Janosi-Hanamoto inverse is the same table lookup, as ``np.interp``, plus one Newton step),
and the whole control period of ``world.truth.advance`` (OU noise, soil lookup, actuator,
slip, kinematics) per vehicle.

The slip of a step, the inverse and its table lookup are ``forceinline`` (LLVM inlines
them into their callers) and compiled without reference counting (``_nrt=False``: they
allocate nothing and return scalars). A compiled function increments the reference count
of every array argument on entry and decrements it on exit (atomic operations); inlined
into the loops of ``advance`` these pairs were not pruned: 99 per vehicle and control
period, none now (``benchmarks/refcounts.py``, docs/speed.md). The same operations.
"""

from __future__ import annotations

import math

import numpy as np

from orchardnav.kernels._numba import njit
from orchardnav.kernels.imm_nb import wrap

G = 9.81
MAX_SLIP = 0.95
MIN_SLIP = -0.5
MAX_SLIP_ANGLE = 0.5


@njit(cache=True, error_model="numpy", forceinline=True, _nrt=False)
def _interp(x, xp, fp, xb):
    """np.interp for one x strictly inside (xp[0], xp[-1]) (xp increasing, inside [0, 1):
    the Janosi-Hanamoto fractions; the caller takes the ends). ``xb`` (nb + 1,): for each
    of nb (a power of two) equal buckets of [0, 1), the last index i with xp[i] <= its
    left edge (``kernels.world.bucket_index``): the bisection runs inside x's bucket
    only (x * nb is exact, so is the bucket), mostly no step at all instead of ten, and
    ends at np.interp's interval. There x equal to xp[lo] gives fp[lo] exactly as
    np.interp's own case for it (the slope is finite: 0 x slope + fp[lo])."""
    n = xp.size
    k = int(x * (xb.size - 1))
    lo, hi = xb[k], min(xb[k + 1] + 1, n - 1)  # xp[lo] <= x < xp[hi]
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    slope = (fp[lo + 1] - fp[lo]) / (xp[lo + 1] - xp[lo])
    return slope * (x - xp[lo]) + fp[lo]


@njit(cache=True, error_model="numpy", forceinline=True, _nrt=False)
def _inverse(rho, tab_f, tab_x, tab_b):
    f_last = tab_f[tab_f.size - 1]
    r = min(max(rho, 0.0), f_last) if not math.isnan(rho) else rho
    if r > 0.0 and r < f_last:  # np.interp over the table (its ends and NaN as it does)
        x = _interp(r, tab_f, tab_x, tab_b)
    elif r >= f_last:
        x = tab_x[tab_x.size - 1]
    elif r <= 0.0:
        x = tab_x[0]
    else:
        x = r
    # one Newton step on jh_fraction (world.terramechanics), value and derivative sharing
    # their exp(-x)
    if x < 1e-4:
        f = x / 2.0 - x * x / 6.0
        d = 0.5 - x / 3.0
    else:
        e = math.exp(-x)
        f = 1.0 - (1.0 - e) / x
        d = (1.0 - e * (1.0 + x)) / (x * x)
    x = x - (f - r) / max(d, 1e-12)
    return min(max(x, 0.0), tab_x[tab_x.size - 1])


@njit(cache=True, error_model="numpy", _nrt=False)
def _tan_phi(phi_deg):
    """tan of the friction angle ``phi_deg`` [deg] (``np.tan(np.radians(phi))``)."""
    return math.tan(phi_deg * (math.pi / 180.0))


@njit(cache=True, error_model="numpy", _nrt=False)
def _sign(a):
    return 1.0 if a > 0.0 else (-1.0 if a < 0.0 else a)  # np.sign (0 and NaN kept)


@njit(cache=True, error_model="numpy", forceinline=True, _nrt=False)
def _slip_one(
    v, w, a, slope_lat, slope_lon, c_kpa, tan_phi, K, f_r, mu_max, s0, s1, mass, gauge,
    contact_length, track_width, cg_height, cos_slope, tab_f, tab_x, tab_b,
):  # fmt: skip
    """Slip (i_l, i_r, alpha) of one element (the soil's five parameters as scalars, the
    friction angle as ``_tan_phi`` of it)."""
    W = mass * G
    L, B = contact_length, gauge
    A = track_width * L
    f_last = tab_f[tab_f.size - 1]
    c = c_kpa * 1e3
    shift = W * slope_lat * cg_height / B
    Wl = max(0.5 * W * cos_slope + shift, 0.05 * W)
    Wr = max(0.5 * W * cos_slope - shift, 0.05 * W)
    den = 0.925 * B * abs(w) + 0.15 * abs(v)
    mu_t = mu_max * B * w / max(den, 1e-12) if den > 1e-12 else 0.0
    turn = mu_t * W * cos_slope * L / 4.0 / B
    common = -0.5 * W * slope_lon + 0.5 * mass * a
    Fl = f_r * Wl + common - turn
    Fr = f_r * Wr + common + turn
    fmax_l = s0 * (A * c + Wl * tan_phi)
    fmax_r = s1 * (A * c + Wr * tan_phi)
    Fy = mass * v * w - W * slope_lat
    fy_max = 0.5 * (s0 + s1) * (2.0 * A * c + W * cos_slope * tan_phi)
    out0, out1, out2 = 0.0, 0.0, 0.0
    for t in range(3):
        F = Fl if t == 0 else (Fr if t == 1 else Fy)
        fm = fmax_l if t == 0 else (fmax_r if t == 1 else fy_max)
        rho = abs(F) / max(fm, 1e-9)
        if t < 2 and rho >= f_last:  # beyond the table: full slip (the inverse unused)
            i = min(max(_sign(F) * MAX_SLIP, MIN_SLIP), MAX_SLIP)
            if t == 0:
                out0 = i
            else:
                out1 = i
            continue
        sg = _sign(F) if t < 2 else -_sign(F)
        x = sg * _inverse(rho, tab_f, tab_x, tab_b) * K / L
        if t < 2:
            i = x
            i = min(max(i, MIN_SLIP), MAX_SLIP)
            if t == 0:
                out0 = i
            else:
                out1 = i
        else:
            out2 = min(max(math.atan(x), -MAX_SLIP_ANGLE), MAX_SLIP_ANGLE)
    return out0, out1, out2


@njit(cache=True, error_model="numpy")
def slip_from_physics(
    v, w, a, slope_lat, slope_lon, soil, strength, mass, gauge, contact_length, track_width,
    cg_height, cos_slope, tab_f, tab_x, tab_b,
):  # fmt: skip
    """Slip [i_l, i_r, alpha] (n, 3) for flat inputs (n,), soil (n, 5), strength (n, 2)."""
    n = v.size
    out = np.empty((n, 3))
    for k in range(n):
        out[k, 0], out[k, 1], out[k, 2] = _slip_one(
            v[k], w[k], a[k], slope_lat[k], slope_lon[k], soil[k, 0], _tan_phi(soil[k, 1]),
            soil[k, 2], soil[k, 3], soil[k, 4], strength[k, 0], strength[k, 1], mass, gauge,
            contact_length, track_width, cg_height, cos_slope, tab_f, tab_x, tab_b,
        )  # fmt: skip
    return out


@njit(cache=True, error_model="numpy")
def advance(
    pose, omega, phi, ou, soil, target, normals, ou_a, ou_c, patch_box, downhill, sin_slope,
    cos_slope, dt, decay, lag, a_max, w_max, r, gauge, mass, contact_length, track_width,
    cg_height, tab_f, tab_x, tab_b,
):  # fmt: skip
    """One control period of the world for B vehicles (``world.truth.advance``, same
    operations per vehicle): OU step (``ou_a`` x + ``ou_c`` n), soil under the vehicle
    (last containing patch, else the ground), slopes, the actuator's n_sub steps (closed
    form, or stepped where the rate limit binds), the slip of every step and the Euler
    integration; ``decay`` (n_sub,): (1 - lag)^(j + 1); ``tab_b``: the
    Janosi-Hanamoto table's bucket index (``_interp``). Returns (pose, omega, phi, ou,
    mean slip (B, 3))."""
    nb = pose.shape[0]
    n_sub = decay.size
    n_patch = patch_box.shape[0]
    pose_o = np.empty((nb, 3))
    omega_o = np.empty((nb, 2))
    phi_o = np.empty((nb, 2))
    ou_o = np.empty((nb, 5))
    slip_o = np.empty((nb, 3))
    seq = np.empty((n_sub, 2))
    eta = np.empty((n_sub, 3))
    for b in range(nb):
        for j in range(5):
            ou_o[b, j] = ou_a[j] * ou[b, j] + ou_c[j] * normals[b, j]
        x, y, th = pose[b, 0], pose[b, 1], pose[b, 2]
        ks = 0
        for k in range(n_patch - 1, -1, -1):
            if (
                x >= patch_box[k, 0] and x <= patch_box[k, 1]
                and y >= patch_box[k, 2] and y <= patch_box[k, 3]
            ):  # fmt: skip
                ks = k + 1
                break
        rel = downhill - th
        slope_lat = sin_slope * math.sin(rel)
        slope_lon = sin_slope * math.cos(rel)
        s0 = math.exp(ou_o[b, 0] + ou_o[b, 1])
        s1 = math.exp(ou_o[b, 0] + ou_o[b, 2])
        # the actuator (world.actuator.actuator_response)
        o0, o1 = omega[b, 0], omega[b, 1]
        t0 = target[b, 0] if math.isfinite(target[b, 0]) else 0.0
        t1 = target[b, 1] if math.isfinite(target[b, 1]) else 0.0
        t0 = min(max(t0, -w_max), w_max)
        t1 = min(max(t1, -w_max), w_max)
        if lag * abs(t0 - o0) > a_max or lag * abs(t1 - o1) > a_max:
            m0, m1 = o0, o1
            for j in range(n_sub):
                m0 = min(max(m0 + min(max(lag * (t0 - m0), -a_max), a_max), -w_max), w_max)
                m1 = min(max(m1 + min(max(lag * (t1 - m1), -a_max), a_max), -w_max), w_max)
                seq[j, 0], seq[j, 1] = m0, m1
        else:
            for j in range(n_sub):
                seq[j, 0] = t0 + (o0 - t0) * decay[j]
                seq[j, 1] = t1 + (o1 - t1) * decay[j]
        # the slip of every step (nominal speed, yaw rate, acceleration)
        v_prev = 0.5 * r * (o0 + o1)
        tan_phi = _tan_phi(soil[b, ks, 1])  # the same soil for the whole period
        for j in range(n_sub):
            wn = r * (seq[j, 1] - seq[j, 0]) / gauge
            vn = 0.5 * r * (seq[j, 0] + seq[j, 1])
            an = (vn - v_prev) / dt
            v_prev = vn
            eta[j, 0], eta[j, 1], eta[j, 2] = _slip_one(
                vn, wn, an, slope_lat, slope_lon, soil[b, ks, 0], tan_phi, soil[b, ks, 2],
                soil[b, ks, 3], soil[b, ks, 4], s0, s1, mass, gauge,
                contact_length, track_width, cg_height, cos_slope, tab_f, tab_x, tab_b,
            )  # fmt: skip
            eta[j, 2] += ou_o[b, 3]
        # the kinematics (vehicle.kinematics.integrate)
        cum, sx, sy = 0.0, 0.0, 0.0
        for j in range(n_sub):
            vl = r * seq[j, 0] * (1.0 - eta[j, 0])
            vr = r * seq[j, 1] * (1.0 - eta[j, 1])
            v = 0.5 * (vl + vr)
            w = (vr - vl) / gauge + ou_o[b, 4]
            dth = dt * w
            cum += dth
            th_s = th + cum - dth
            ta = math.tan(eta[j, 2])
            c, s = math.cos(th_s), math.sin(th_s)
            sx += v * (c - s * ta)
            sy += v * (s + c * ta)
        pose_o[b, 0] = x + dt * sx
        pose_o[b, 1] = y + dt * sy
        pose_o[b, 2] = wrap(th + cum)
        p0, p1 = 0.0, 0.0
        for j in range(n_sub):
            p0 += seq[j, 0]
            p1 += seq[j, 1]
        phi_o[b, 0] = phi[b, 0] + dt * p0
        phi_o[b, 1] = phi[b, 1] + dt * p1
        omega_o[b, 0], omega_o[b, 1] = seq[n_sub - 1, 0], seq[n_sub - 1, 1]
        for t in range(3):
            acc = 0.0
            for j in range(n_sub):
                acc += eta[j, t]
            slip_o[b, t] = acc / n_sub
    return pose_o, omega_o, phi_o, ou_o, slip_o
