"""Tool choice for the compiled step (docs/speed.md): one kernel, three implementations.

    python benchmarks/kernels_compare.py [--json]

The IMM-EKF prediction of the tracked-vehicle estimator (mixing of 3 models, kinematics
with Jacobians, process noise, covariance propagation) timed for N = 1 and N = 1000
vehicles with: the numpy reference (``PoseEstimator.predict``, stacked (N, r, 3, 3)
arrays, ``einsum`` / ``matmul``), a struct-of-arrays numpy rewrite below (every matrix
entry its own (N, r) array, no small-matrix calls) and the numba kernel
(``orchardnav.kernels.pipeline_nb.estimator_predict``). The three agree to 1e-12
(checked here).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def _best(fn, repeat: int, number: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def _wrap(a):
    w = a - 2 * np.pi * np.floor((a + np.pi) / (2 * np.pi))
    return np.where(w <= -np.pi, w + 2 * np.pi, w)


def soa_predict(x, P, mu, u, dt, Pi, bank, mu_floor):
    """Struct-of-arrays IMM prediction: x[a] (N, r), P[a][b] (N, r), mu (N, r)."""
    slip, skid, turn, turn_a, sigu2, q_add, rs, B = bank
    u0 = np.where(np.isfinite(u[:, 0]), u[:, 0], 0.0)[:, None]
    u1 = np.where(np.isfinite(u[:, 1]), u[:, 1], 0.0)[:, None]
    c = mu @ Pi
    w = mu[:, :, None] * Pi[None] / c[:, None, :]  # (N, i, j)
    d = [x[0] - x[0][:, :1], x[1] - x[1][:, :1], _wrap(x[2] - x[2][:, :1])]
    x0 = [x[a][:, :1] + np.sum(w * d[a][:, :, None], axis=1) for a in range(3)]
    x0[2] = _wrap(x0[2])
    e = [x[0][:, :, None] - x0[0][:, None], x[1][:, :, None] - x0[1][:, None]]
    e.append(_wrap(x[2][:, :, None] - x0[2][:, None]))
    P0 = [[None] * 3 for _ in range(3)]
    for a in range(3):
        for b in range(a, 3):
            P0[a][b] = P0[b][a] = np.sum(w * (P[a][b][:, :, None] + e[a] * e[b]), axis=1)
    wn = rs * (u1 - u0) / B
    vn = 0.5 * rs * (u0 + u1)
    half = np.clip(0.5 * B * wn / np.maximum(np.abs(vn), 0.1), -1.0, 1.0)
    diff = skid * half + turn * wn
    kl, kr = rs * (1 - (slip - diff)), rs * (1 - (slip + diff))
    ta = np.tan(-turn_a * (vn * wn))
    v = 0.5 * (kl * u0 + kr * u1)
    om = (kr * u1 - kl * u0) / B
    ct, st = np.cos(x0[2]), np.sin(x0[2])
    cx, cy = ct - st * ta, st + ct * ta
    xo = [x0[0] + dt * v * cx, x0[1] + dt * v * cy, _wrap(x0[2] + dt * om)]
    a02, a12 = -dt * v * cy, dt * v * cx
    g = [[0.5 * dt * kl * cx, 0.5 * dt * kr * cx], [0.5 * dt * kl * cy, 0.5 * dt * kr * cy]]
    g.append([-dt * kl / B, dt * kr / B])
    # F P F^T with F = I + a02 e0 e2^T + a12 e1 e2^T
    FP = [[P0[0][b] + a02 * P0[2][b] for b in range(3)]]
    FP.append([P0[1][b] + a12 * P0[2][b] for b in range(3)])
    FP.append(list(P0[2]))
    Po = [[None] * 3 for _ in range(3)]
    for a in range(3):
        for b in range(a, 3):
            ab = FP[a][b] + (a02 if b == 0 else a12 if b == 1 else 0.0) * FP[a][2]
            q = g[a][0] * sigu2[:, 0] * g[b][0] + g[a][1] * sigu2[:, 1] * g[b][1]
            if a == b:
                q = q + q_add[:, a] * dt
            Po[a][b] = Po[b][a] = ab + q
    muo = np.maximum(c, mu_floor)
    return xo, Po, muo / np.sum(muo, axis=1, keepdims=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    from orchardnav.estimation.tracked import PoseEstimator
    from orchardnav.kernels.backends import COMPILED
    from orchardnav.navigation.methods import PROPOSED_IMM
    from orchardnav.vehicle.params import TrackedVehicleParams

    ref = PoseEstimator(PROPOSED_IMM, TrackedVehicleParams())
    fast = COMPILED.estimator(PoseEstimator(PROPOSED_IMM, TrackedVehicleParams()))
    c = fast._compiled
    assert c is not None
    bank, Pi = c._bank, ref.imm.transition(0.05)
    out: dict = {}
    rng = np.random.default_rng(0)
    for n in (1, 1000):
        st = ref.init(np.column_stack([rng.normal(0, 1, (n, 2)), rng.uniform(-3, 3, n)]))
        st = ref.predict(st, np.full((n, 2), 6.0), 0.05)  # models apart
        st = st._replace(imm=st.imm._replace(mu=rng.dirichlet(np.ones(3), n)))
        u = rng.normal(6.7, 1.0, (n, 2))
        xs = [st.imm.x[..., k].copy() for k in range(3)]
        Ps = [[st.imm.P[..., i, j].copy() for j in range(3)] for i in range(3)]
        r_np = ref.predict(st, u, 0.05).imm
        r_nb = fast.predict(st, u, 0.05).imm
        xo, Po, _ = soa_predict(xs, Ps, st.imm.mu, u, 0.05, Pi, bank, ref.imm.mu_floor)
        assert np.allclose(np.stack(xo, -1), r_np.x, atol=1e-12)
        assert np.allclose(np.stack([np.stack(p, -1) for p in Po], -2), r_np.P, atol=1e-12)
        assert np.allclose(r_nb.x, r_np.x, atol=1e-12) and np.allclose(r_nb.P, r_np.P, atol=1e-12)
        num = 2000 if n == 1 else 100
        out[f"predict_n{n}_numpy_reference_us"] = 1e6 * _best(
            lambda st=st, u=u: ref.predict(st, u, 0.05), 5, num
        )
        out[f"predict_n{n}_numpy_soa_us"] = 1e6 * _best(
            lambda xs=xs, Ps=Ps, st=st, u=u: soa_predict(
                xs, Ps, st.imm.mu, u, 0.05, Pi, bank, 1e-4
            ),
            5,
            num,
        )
        out[f"predict_n{n}_numba_us"] = 1e6 * _best(
            lambda st=st, u=u: fast.predict(st, u, 0.05), 5, num
        )
    if a.json:
        print(json.dumps(out, indent=2))
    else:
        for k, v in out.items():
            print(f"{k:36s} {v:10.1f}")


if __name__ == "__main__":
    main()
