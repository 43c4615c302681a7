"""Compiled IMM-EKF step of the tracked-vehicle pose estimator (numba, ``cache=True``).

Loops over vehicles ``k`` and models ``j`` of the same quantities as the numpy reference
(``estimation.imm``, ``estimation.kalman``, ``estimation.gating``,
``estimation.tracked.PoseEstimator``): state ``x`` (N, r, 3) [m, m, rad], covariance
``P`` (N, r, 3, 3), mode probabilities ``mu`` (N, r). Component 2 (heading) is the only
angle. A function allocates its outputs and never modifies its inputs, but for the
``_into`` ones, which write into arrays the caller gives.

The helpers called once per vehicle (or query) inside another kernel's loop allocate
nothing and return no array; they are compiled without reference counting
(``_nrt=False``) and most are ``forceinline``: numba counts a reference of every array
argument on entry and releases it on exit (atomic operations), and once inlined into a
loop those pairs were no longer pruned (``kernels/world_nb.py``, docs/speed.md).
"""

from __future__ import annotations

import math

import numpy as np

from orchardnav.kernels._numba import njit

PI = math.pi
TWO_PI = 2.0 * math.pi
LOG_2PI = math.log(2.0 * math.pi)


@njit(cache=True, error_model="numpy")
def wrap(a: float) -> float:
    """(-pi, pi], as ``geometry.angles.wrap_angle`` (same operations)."""
    w = a - TWO_PI * math.floor((a + PI) / TWO_PI)
    if w <= -PI:
        w += TWO_PI
    return w


@njit(cache=True, error_model="numpy", _nrt=False)
def _floor_probs(mu: np.ndarray, floor: float) -> None:
    if floor <= 0.0:
        return
    s = 0.0
    for j in range(mu.size):
        if mu[j] < floor:
            mu[j] = floor
        s += mu[j]
    for j in range(mu.size):
        mu[j] /= s


@njit(cache=True, error_model="numpy", _nrt=False)
def eta(u0: float, u1: float, slip, skid, turn, turn_a, rs: float, B: float, out) -> None:
    """Slip [i_l, i_r, alpha] of every model (r, 3) for sprocket speeds u0, u1 [rad/s]."""
    wn = rs * (u1 - u0) / B
    vn = 0.5 * rs * (u0 + u1)
    half = 0.5 * B * wn / max(abs(vn), 0.1)
    half = min(max(half, -1.0), 1.0)
    for j in range(slip.size):
        diff = skid[j] * half + turn[j] * wn
        out[j, 0] = slip[j] - diff
        out[j, 1] = slip[j] + diff
        out[j, 2] = -turn_a[j] * (vn * wn)


@njit(cache=True, error_model="numpy")
def predict_range(
    k0, k1, x, P, mu, u, dt, Pi, slip, skid, turn, turn_a, sigu2, q_add, rs, B, mu_floor,
    xo, Po, muo, x0, P0, w, c, e, A, G, FP, Q, M,
):  # fmt: skip
    """``PoseEstimator.predict`` of vehicles k0 .. k1 - 1 over dt with the transition
    matrix Pi: IMM interaction (mixing, about model 0 as chart origin), model-conditioned
    EKF prediction (kinematics + Jacobians, Q = G diag(sigma_u^2) G^T + diag(q_add) dt),
    floored predicted mode probabilities (non-finite sprocket speeds: 0), into
    xo, Po, muo (which may be x, P, mu: each vehicle is read before it is written;
    x0 ... M: scratch, ``A`` zero off its diagonal and its third column). One call per
    run of vehicles, not per vehicle: a call passes 30 arrays, with their reference
    counts."""
    r = x.shape[1]
    for k in range(k0, k1):
        u0 = u[k, 0] if math.isfinite(u[k, 0]) else 0.0
        u1 = u[k, 1] if math.isfinite(u[k, 1]) else 0.0
        if r == 1:
            for a in range(3):
                x0[0, a] = x[k, 0, a]
                for b in range(3):
                    P0[0, a, b] = P[k, 0, a, b]
            c[0] = mu[k, 0]
        else:
            for j in range(r):
                s = 0.0
                for i in range(r):
                    s += mu[k, i] * Pi[i, j]
                c[j] = s
            for j in range(r):  # w[j]: the mixing weights mu_{i|j} of model j's start
                for i in range(r):
                    w[j, i] = mu[k, i] * Pi[i, j] / c[j]
            for j in range(r):
                mixture_into(x[k], P[k], w[j], x0[j], P0[j], e, M)
        # model-conditioned prediction
        wn = rs * (u1 - u0) / B
        vn = 0.5 * rs * (u0 + u1)
        half = 0.5 * B * wn / max(abs(vn), 0.1)
        half = min(max(half, -1.0), 1.0)
        for j in range(r):
            diff = skid[j] * half + turn[j] * wn
            kl = rs * (1.0 - (slip[j] - diff))
            kr = rs * (1.0 - (slip[j] + diff))
            alpha = -turn_a[j] * (vn * wn)
            vl = kl * u0
            vr = kr * u1
            v = 0.5 * (vl + vr)
            om = (vr - vl) / B
            th = x0[j, 2]
            ta = math.tan(alpha)
            ct, st = math.cos(th), math.sin(th)
            cx = ct - st * ta
            cy = st + ct * ta
            xo[k, j, 0] = x0[j, 0] + dt * v * cx
            xo[k, j, 1] = x0[j, 1] + dt * v * cy
            xo[k, j, 2] = wrap(wrap(th + dt * om))
            A[0, 0] = A[1, 1] = A[2, 2] = 1.0
            A[0, 2] = -dt * v * cy
            A[1, 2] = dt * v * cx
            G[0, 0] = 0.5 * dt * kl * cx
            G[0, 1] = 0.5 * dt * kr * cx
            G[1, 0] = 0.5 * dt * kl * cy
            G[1, 1] = 0.5 * dt * kr * cy
            G[2, 0] = -dt * kl / B
            G[2, 1] = dt * kr / B
            for a in range(3):
                for b in range(3):
                    Q[a, b] = G[a, 0] * sigu2[j, 0] * G[b, 0] + G[a, 1] * sigu2[j, 1] * G[b, 1]
                Q[a, a] += q_add[j, a] * dt
            for a in range(3):
                for b in range(3):
                    FP[a, b] = A[a, 0] * P0[j, 0, b] + A[a, 1] * P0[j, 1, b] + A[a, 2] * P0[j, 2, b]
            for a in range(3):
                for b in range(3):
                    M[a, b] = FP[a, 0] * A[b, 0] + FP[a, 1] * A[b, 1] + FP[a, 2] * A[b, 2] + Q[a, b]
            for a in range(3):
                for b in range(3):
                    Po[k, j, a, b] = 0.5 * (M[a, b] + M[b, a])
            muo[k, j] = c[j]
        _floor_probs(muo[k], mu_floor)


@njit(cache=True, error_model="numpy")
def _scratch(r):
    """The scratch arrays of :func:`predict_range` for r models."""
    return (
        np.empty((r, 3)), np.empty((r, 3, 3)), np.empty((r, r)), np.empty(r), np.empty((r, 3)),
        np.zeros((3, 3)), np.empty((3, 2)), np.empty((3, 3)), np.empty((3, 3)),
        np.empty((3, 3)),
    )  # fmt: skip


@njit(cache=True, error_model="numpy")
def transition(lam, left, right, h, Pi):
    """``estimation.imm.MarkovRates.matrix(h)`` into Pi (r, r): the eigen-decomposition's
    (left * exp(lam h)) @ right, clipped at 0, rows normalised (one mode: lam empty, 1)."""
    r = Pi.shape[0]
    if lam.size == 0:
        Pi[0, 0] = 1.0
        return
    ex = np.empty(r)
    for m in range(r):
        ex[m] = math.exp(lam[m] * h)
    for i in range(r):
        s_row = 0.0
        for j in range(r):
            s = 0.0
            for m in range(r):
                s += (left[i, m] * ex[m]) * right[m, j]
            s = max(s, 0.0)
            Pi[i, j] = s
            s_row += s
        for j in range(r):
            Pi[i, j] /= s_row


@njit(cache=True, error_model="numpy")
def predict_steps_into(
    x, P, mu, u, dt, go, max_step, lam, left, right, slip, skid, turn, turn_a, sigu2, q_add,
    rs, B, mu_floor,
):  # fmt: skip
    """``NavigationPipeline._predict_rows`` in place: the vehicles ``go`` predicted over
    dt (N,) [s] in ceil(dt / max_step - 1e-9) equal steps each, the transition matrix of
    each step length formed here (:func:`transition`); x, P, mu of those vehicles are
    overwritten."""
    N, r, _ = x.shape
    x0, P0, w, c, e, A, G, FP, Q, M = _scratch(r)
    Pi = np.empty((r, r))
    h_last = math.nan
    k = np.int64(0)  # not a literal: predict_range is compiled once, for int64 bounds
    while k < N:
        if not go[k]:
            k += 1
            continue
        j = k + 1  # a run of vehicles with the same interval: one call per step
        while j < N and go[j] and dt[j] == dt[k]:
            j += 1
        steps = math.ceil(dt[k] / max_step - 1e-9)
        h = dt[k] / steps
        if h != h_last:
            transition(lam, left, right, h, Pi)
            h_last = h
        for _ in range(steps):
            predict_range(
                k, j, x, P, mu, u, h, Pi, slip, skid, turn, turn_a, sigu2, q_add, rs, B,
                mu_floor, x, P, mu, x0, P0, w, c, e, A, G, FP, Q, M,
            )  # fmt: skip
        k = j


@njit(cache=True, error_model="numpy", _nrt=False)
def _inv3(S, Si) -> float:
    """Inverse of the 3x3 S into Si; returns det(S)."""
    c00 = S[1, 1] * S[2, 2] - S[1, 2] * S[2, 1]
    c01 = S[1, 2] * S[2, 0] - S[1, 0] * S[2, 2]
    c02 = S[1, 0] * S[2, 1] - S[1, 1] * S[2, 0]
    det = S[0, 0] * c00 + S[0, 1] * c01 + S[0, 2] * c02
    inv = 1.0 / det
    Si[0, 0] = c00 * inv
    Si[1, 0] = c01 * inv
    Si[2, 0] = c02 * inv
    Si[0, 1] = (S[0, 2] * S[2, 1] - S[0, 1] * S[2, 2]) * inv
    Si[1, 1] = (S[0, 0] * S[2, 2] - S[0, 2] * S[2, 0]) * inv
    Si[2, 1] = (S[0, 1] * S[2, 0] - S[0, 0] * S[2, 1]) * inv
    Si[0, 2] = (S[0, 1] * S[1, 2] - S[0, 2] * S[1, 1]) * inv
    Si[1, 2] = (S[0, 2] * S[1, 0] - S[0, 0] * S[1, 2]) * inv
    Si[2, 2] = (S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]) * inv
    return det


@njit(cache=True, error_model="numpy")
def update_flags(N):
    """The per-vehicle outputs :func:`update_into` starts from: rejected position, rejected
    heading, invalid (N,) False, NIS (N,) NaN, its degrees of freedom (N,) 0."""
    no = np.zeros(N, dtype=np.bool_)
    return no, no.copy(), no.copy(), np.full(N, np.nan), np.zeros(N)


@njit(cache=True, error_model="numpy")
def update_into(
    x, P, mu, run, last_fix, z, fix, h_acc, heading_acc, arrived,
    fix_aware, sigma_pos, sigma_heading, floor_pos, inflation, floor_heading,
    inflate_upgrade, gate_on, thr_pos, thr_head, reacquire_after, mu_floor,
    xo, Po, muo, runo, lfo, rej_p, rej_h, invalid, nis_out, dof_out,
):  # fmt: skip
    """GNSS update of ``PoseEstimator.update``: partial (position / heading present),
    fix-aware noise, variance inflation on a fix upgrade, two-block chi-square gate with
    re-acquisition after ``reacquire_after`` rejected epochs (< 0: never), masked Joseph
    EKF update of every model, log-space mode probabilities; into outputs the caller
    gives: xo ... lfo equal to x ... last_fix (copies, or the inputs themselves: each
    vehicle is read before it is written), rej_p, rej_h, invalid False, nis_out NaN,
    dof_out 0."""
    N, r, _ = x.shape
    nu = np.empty((r, 3))
    zc = np.empty(3)
    m = np.empty(3)
    Rm = np.empty((3, 3))
    S = np.empty((3, 3))
    Si = np.empty((3, 3))
    K = np.empty((3, 3))
    IKH = np.empty((3, 3))
    T1 = np.empty((3, 3))
    Pn = np.empty((3, 3))
    xn = np.empty((r, 3))
    PN = np.empty((r, 3, 3))
    ll = np.empty(r)
    nis_j = np.empty(r)
    for k in range(N):
        f0 = math.isfinite(z[k, 0])
        f1 = math.isfinite(z[k, 1])
        f2 = math.isfinite(z[k, 2])
        fx = fix[k]
        pos = arrived[k] and fx > 0 and f0 and f1
        head = arrived[k] and f2
        invalid[k] = arrived[k] and fx > 0 and not (f0 and f1)
        mp, mh = pos, head
        zc[0] = z[k, 0] if f0 else 0.0
        zc[1] = z[k, 1] if f1 else 0.0
        zc[2] = z[k, 2] if f2 else 0.0
        if fix_aware:
            fi = min(max(fx, 0), 4)
            rep = h_acc[k] if math.isfinite(h_acc[k]) else 0.0
            sp = max(rep * inflation[fi], floor_pos[fi])
            hrep = heading_acc[k] if math.isfinite(heading_acc[k]) else 0.0
            sh = max(hrep, floor_heading[fi])
        else:
            sp, sh = sigma_pos, sigma_heading
        if not math.isfinite(sp):
            sp = 1.0
        if not math.isfinite(sh):
            sh = 1.0
        rp, rh = sp * sp, sh * sh
        lf = last_fix[k]
        if inflate_upgrade and fix_aware and pos and fx > lf and lf < 4:
            old = floor_pos[min(max(lf, 1), 4)]
            add = old * old
            for j in range(r):
                Po[k, j, 0, 0] += add
                Po[k, j, 1, 1] += add
        for j in range(r):
            nu[j, 0] = zc[0] - x[k, j, 0]
            nu[j, 1] = zc[1] - x[k, j, 1]
            nu[j, 2] = wrap(zc[2] - x[k, j, 2])
        if gate_on:
            bad_p = pos
            bad_h = head
            for j in range(r):
                s00 = Po[k, j, 0, 0] + rp
                s01 = Po[k, j, 0, 1]
                s10 = Po[k, j, 1, 0]
                s11 = Po[k, j, 1, 1] + rp
                det2 = s00 * s11 - s01 * s10
                w0 = (s11 * nu[j, 0] - s01 * nu[j, 1]) / det2
                w1 = (s00 * nu[j, 1] - s10 * nu[j, 0]) / det2
                if not (nu[j, 0] * w0 + nu[j, 1] * w1 > thr_pos):
                    bad_p = False
                s22 = Po[k, j, 2, 2] + rh
                if not (nu[j, 2] * (nu[j, 2] / s22) > thr_head):
                    bad_h = False
            mp = pos and not bad_p
            mh = head and not bad_h
            rp_run = runo[k, 0] + 1 if bad_p else (0 if pos else runo[k, 0])
            rh_run = runo[k, 1] + 1 if bad_h else (0 if head else runo[k, 1])
            runo[k, 0] = rp_run
            runo[k, 1] = rh_run
            if reacquire_after >= 0:
                re_p = bad_p and rp_run > reacquire_after
                re_h = bad_h and rh_run > reacquire_after
                if re_p or re_h:
                    d0 = 0.0
                    d1 = 0.0
                    d2 = 0.0
                    for j in range(r):
                        d0 += mu[k, j] * nu[j, 0]
                        d1 += mu[k, j] * nu[j, 1]
                        d2 += mu[k, j] * nu[j, 2]
                    for j in range(r):
                        if re_p:
                            Po[k, j, 0, 0] += d0 * d0
                            Po[k, j, 0, 1] += d0 * d1
                            Po[k, j, 1, 0] += d1 * d0
                            Po[k, j, 1, 1] += d1 * d1
                        if re_h:
                            Po[k, j, 2, 2] += d2 * d2
                    if re_p:
                        bad_p = False
                        runo[k, 0] = 0
                        mp = mp or pos
                    if re_h:
                        bad_h = False
                        runo[k, 1] = 0
                        mh = mh or head
            rej_p[k] = bad_p
            rej_h[k] = bad_h
        if not (mp or mh):
            continue
        m[0] = 1.0 if mp else 0.0
        m[1] = m[0]
        m[2] = 1.0 if mh else 0.0
        Rm[:, :] = 0.0
        Rm[0, 0] = rp * m[0] * m[0]
        Rm[1, 1] = rp * m[1] * m[1]
        Rm[2, 2] = rh * m[2] * m[2]
        for a in range(3):
            Rm[a, a] += 1.0 - m[a]
        for j in range(r):
            Pj = Po[k, j]
            # H = diag(m): S = m_a P_ab m_b + R
            for a in range(3):
                for b in range(3):
                    S[a, b] = m[a] * Pj[a, b] * m[b] + Rm[a, b]
            for a in range(3):
                for b in range(a + 1, 3):
                    s = 0.5 * (S[a, b] + S[b, a])
                    S[a, b] = s
                    S[b, a] = s
            det = _inv3(S, Si)
            # K = P H^T S^-1 = (P_ab m_b) S^-1
            for a in range(3):
                for b in range(3):
                    K[a, b] = (
                        Pj[a, 0] * m[0] * Si[0, b]
                        + Pj[a, 1] * m[1] * Si[1, b]
                        + Pj[a, 2] * m[2] * Si[2, b]
                    )
            nv0, nv1, nv2 = nu[j, 0] * m[0], nu[j, 1] * m[1], nu[j, 2] * m[2]
            for a in range(3):
                xn[j, a] = x[k, j, a] + (K[a, 0] * nv0 + K[a, 1] * nv1 + K[a, 2] * nv2)
            xn[j, 2] = wrap(xn[j, 2])
            for a in range(3):
                for b in range(3):
                    IKH[a, b] = (1.0 if a == b else 0.0) - K[a, b] * m[b]
            for a in range(3):
                for b in range(3):
                    T1[a, b] = IKH[a, 0] * Pj[0, b] + IKH[a, 1] * Pj[1, b] + IKH[a, 2] * Pj[2, b]
            for a in range(3):
                for b in range(3):
                    Pn[a, b] = (
                        T1[a, 0] * IKH[b, 0] + T1[a, 1] * IKH[b, 1] + T1[a, 2] * IKH[b, 2]
                        + K[a, 0] * Rm[0, 0] * K[b, 0]
                        + K[a, 1] * Rm[1, 1] * K[b, 1]
                        + K[a, 2] * Rm[2, 2] * K[b, 2]
                    )  # fmt: skip
            for a in range(3):
                for b in range(3):
                    PN[j, a, b] = 0.5 * (Pn[a, b] + Pn[b, a])
            q = 0.0
            for a in range(3):
                va = 0.0
                for b in range(3):
                    va += Si[a, b] * (nv0 if b == 0 else (nv1 if b == 1 else nv2))
                q += (nv0 if a == 0 else (nv1 if a == 1 else nv2)) * va
            nis_j[j] = q
            ll[j] = -0.5 * (q + math.log(det) + 3.0 * LOG_2PI)
        fused = 0.0
        for j in range(r):
            fused += mu[k, j] * nis_j[j]
        nis_out[k] = fused
        dof_out[k] = m[0] + m[1] + m[2]
        if r > 1:
            amax = -np.inf
            for j in range(r):
                lm = math.log(mu[k, j]) if mu[k, j] > 0.0 else -np.inf
                ll[j] = lm + ll[j]
                amax = max(amax, ll[j])
            s = 0.0
            for j in range(r):
                ll[j] = math.exp(ll[j] - amax)
                s += ll[j]
            for j in range(r):
                muo[k, j] = ll[j] / s
            _floor_probs(muo[k], mu_floor)
        for j in range(r):
            for a in range(3):
                xo[k, j, a] = xn[j, a]
                for b in range(3):
                    Po[k, j, a, b] = PN[j, a, b]
        if mp:
            lfo[k] = fx


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def mixture_into(xs, Ps, wts, xm, Pm, d, M):
    """Moments of the Gaussian mixture of the r poses xs (r, 3), covariances Ps (r, 3, 3)
    with weights wts (r,), into xm (3,) and Pm (3, 3): the mean about model 0 (headings
    wrapped), the covariance with the spread of the means, symmetrised (the IMM's mixing
    and its combination; d (r, 3), M (3, 3): scratch). Inlined: as a call per model and
    vehicle it made the 500-trial Monte Carlo 2-9 % slower (5 pairs side by side)."""
    r = xs.shape[0]
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    for j in range(r):
        s0 += wts[j] * (xs[j, 0] - xs[0, 0])
        s1 += wts[j] * (xs[j, 1] - xs[0, 1])
        s2 += wts[j] * wrap(xs[j, 2] - xs[0, 2])
    xm[0] = xs[0, 0] + s0
    xm[1] = xs[0, 1] + s1
    xm[2] = wrap(xs[0, 2] + s2)
    for j in range(r):
        d[j, 0] = xs[j, 0] - xm[0]
        d[j, 1] = xs[j, 1] - xm[1]
        d[j, 2] = wrap(xs[j, 2] - xm[2])
    for a in range(3):
        for b in range(3):
            s1 = 0.0
            s2 = 0.0
            for j in range(r):
                s1 += wts[j] * Ps[j, a, b]
                s2 += wts[j] * d[j, a] * d[j, b]
            M[a, b] = s1 + s2
    for a in range(3):
        for b in range(3):
            Pm[a, b] = 0.5 * (M[a, b] + M[b, a])


@njit(cache=True, error_model="numpy", _nrt=False)
def combine_into(x, P, mu, n, xo, Po, d, M):
    """:func:`combine` for vehicle n, into xo (3,), Po (3, 3) (d (r, 3), M (3, 3):
    scratch)."""
    if x.shape[1] == 1:
        for a in range(3):
            xo[a] = x[n, 0, a]
            for b in range(3):
                Po[a, b] = P[n, 0, a, b]
        return
    mixture_into(x[n], P[n], mu[n], xo, Po, d, M)


@njit(cache=True, error_model="numpy", forceinline=True, _nrt=False)
def combine_row(x, P, mu, k, xc, Pc, d, M):
    """:func:`combine` for vehicle k, into xc[k], Pc[k] (d (r, 3), M (3, 3): scratch)."""
    combine_into(x, P, mu, k, xc[k], Pc[k], d, M)


@njit(cache=True, error_model="numpy")
def combine(x, P, mu):
    """Moment-matched fused pose (N, 3) and covariance (N, 3, 3) about model 0."""
    N, r, _ = x.shape
    xc = np.empty((N, 3))
    Pc = np.empty((N, 3, 3))
    d = np.empty((r, 3))
    M = np.empty((3, 3))
    for k in range(N):
        combine_row(x, P, mu, k, xc, Pc, d, M)
    return xc, Pc


@njit(cache=True, error_model="numpy", _nrt=False)
def mixed_slip_into(mu, u, n, slip, skid, turn, turn_a, rs, B, e, out):
    """:func:`mixed_slip` for vehicle n, into out (3,) (e (r, 3): scratch)."""
    r = mu.shape[1]
    eta(u[n, 0], u[n, 1], slip, skid, turn, turn_a, rs, B, e)
    for c in range(3):
        acc = 0.0
        for j in range(r):
            acc += mu[n, j] * e[j, c]
        out[c] = acc


@njit(cache=True, error_model="numpy", forceinline=True, _nrt=False)
def mixed_slip_row(mu, u, k, slip, skid, turn, turn_a, rs, B, e, out):
    """:func:`mixed_slip` for vehicle k, into out[k] (e (r, 3): scratch)."""
    mixed_slip_into(mu, u, k, slip, skid, turn, turn_a, rs, B, e, out[k])


@njit(cache=True, error_model="numpy")
def outputs_rows(x, P, mu, u, rows, has, slip, skid, turn, turn_a, rs, B, xo, Po, so, muo):
    """:func:`combine`, :func:`mixed_slip` and the mode probabilities of the vehicles
    ``rows`` (r,) into row k of xo (r, 3), Po (r, 3, 3), so (r, 3) and muo (r, r_m): NaN
    rows for a vehicle without estimate (``has`` (N,) False), as
    ``NavigationPipeline.fused``, ``slip`` and ``mode_probabilities`` give them."""
    r_m = x.shape[1]
    d = np.empty((r_m, 3))
    M = np.empty((3, 3))
    e = np.empty((r_m, 3))
    for k in range(rows.size):
        n = rows[k]
        if not has[n]:
            for a in range(3):
                xo[k, a] = so[k, a] = math.nan
                for b in range(3):
                    Po[k, a, b] = math.nan
            for j in range(r_m):
                muo[k, j] = math.nan
            continue
        combine_into(x, P, mu, n, xo[k], Po[k], d, M)
        mixed_slip_into(mu, u, n, slip, skid, turn, turn_a, rs, B, e, so[k])
        for j in range(r_m):
            muo[k, j] = mu[n, j]


@njit(cache=True, error_model="numpy")
def mixed_slip(mu, u, slip, skid, turn, turn_a, rs, B):
    """Mode-weighted slip [i_l, i_r, alpha] (N, 3) for inputs u (N, 2)
    (``PoseEstimator.slip``: sum over models of mu x eta)."""
    N, r = mu.shape
    out = np.empty((N, 3))
    e = np.empty((r, 3))
    for k in range(N):
        mixed_slip_row(mu, u, k, slip, skid, turn, turn_a, rs, B, e, out)
    return out
