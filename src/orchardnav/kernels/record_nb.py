"""Compiled recording of one control period's row (numba, ``cache=True``): the copies
``sim.loop._Recorder.add`` makes into its buffer, in two calls (the vehicles' part and
each method's part) instead of some forty numpy assignments. Plain copies and casts:
the numpy code in ``sim.loop`` stays the reference (tests/test_bit_identity.py compares
the recorded series with ``==``).

``ch`` holds the first channel of each group of channels the kernels write, in the order
of ``sim.loop.RECORD_GROUPS``.
"""

from __future__ import annotations

import math

from orchardnav.kernels._numba import njit

#: the channel groups, as indices into ``ch`` (``sim.loop.RECORD_GROUPS`` names them)
(T, POSE, PROJ, SLIP, ENC, FIX, Z, ACC, XEST, COV, CMD, U, SLIP_EST, STATUS, NIS, EY_M, ACT) = (
    range(17)
)
_COV_I, _COV_J = (0, 0, 1, 0, 1, 2), (0, 1, 1, 2, 2, 2)


@njit(cache=True, error_model="numpy")
def vehicles_row(
    row, ch, b, t, pose, s, e_y, e_th, u_enc, has_batch, arrived, fix, z, h_acc, head_acc,
    ey_m, active,
):  # fmt: skip
    """The truth, the sensors and the scoring of vehicles ``b`` (R,) into ``row`` (C, R):
    time, true pose and its projection (s, e_y, e_th), the true slip NaN (known after
    the world step), the encoder readings, the GNSS epoch (``has_batch``; fix -1 where
    none arrived), the fix's lateral error and ``active``."""
    for c in range(b.size):
        v = b[c]
        row[ch[T], c] = t
        for i in range(3):
            row[ch[POSE] + i, c] = pose[v, i]
            row[ch[SLIP] + i, c] = math.nan
        row[ch[PROJ], c], row[ch[PROJ] + 1, c], row[ch[PROJ] + 2, c] = s[v], e_y[v], e_th[v]
        row[ch[ENC], c], row[ch[ENC] + 1, c] = u_enc[v, 0], u_enc[v, 1]
        if has_batch:
            row[ch[FIX], c] = fix[v] if arrived[v] else -1
            for i in range(3):
                row[ch[Z] + i, c] = z[v, i]
            row[ch[ACC], c], row[ch[ACC] + 1, c] = h_acc[v], head_acc[v]
        else:
            row[ch[FIX], c] = -1
            for i in range(3):
                row[ch[Z] + i, c] = math.nan
            row[ch[ACC], c], row[ch[ACC] + 1, c] = math.nan, math.nan
        row[ch[EY_M], c] = ey_m[v]
        row[ch[ACT], c] = 1.0 if active[v] else 0.0


@njit(cache=True, error_model="numpy")
def method_row(
    row, ch, c0, j, x, P, sigma_lat, e_y, e_th, s, omega, v, u, slip, status, reason,
    has_batch, nis, dof, mu_row, mu,
):  # fmt: skip
    """One method's estimate and command for its trials ``j`` (r,) into columns
    ``c0 .. c0 + r`` of ``row``: the fused pose ``x`` (r, 3) and covariance ``P`` (r, 3,
    3) (upper triangle) and the slip estimate (r, 3) of those trials
    (``NavigationPipeline.outputs``), the command (lateral std, the projection's e_y,
    e_th, s, yaw rate, speed, sprocket commands ``u`` (N, 2)), the integrity status and
    reason, the NIS and its degrees of freedom (``has_batch``; else NaN, 0); their mode
    probabilities ``mu`` (r, r_m) into ``mu_row`` (r, r_m)."""
    for k in range(j.size):
        n = j[k]
        c = c0 + k
        for i in range(3):
            row[ch[XEST] + i, c] = x[k, i]
            row[ch[SLIP_EST] + i, c] = slip[k, i]
        for i in range(6):  # the upper triangle: xx, xy, yy, x theta, y theta, theta theta
            row[ch[COV] + i, c] = P[k, _COV_I[i], _COV_J[i]]
        row[ch[CMD], c], row[ch[CMD] + 1, c], row[ch[CMD] + 2, c] = sigma_lat[n], e_y[n], e_th[n]
        row[ch[CMD] + 3, c], row[ch[CMD] + 4, c], row[ch[CMD] + 5, c] = s[n], omega[n], v[n]
        row[ch[U], c], row[ch[U] + 1, c] = u[n, 0], u[n, 1]
        row[ch[STATUS], c], row[ch[STATUS] + 1, c] = status[n], reason[n]
        if has_batch:
            row[ch[NIS], c], row[ch[NIS] + 1, c] = nis[n], dof[n]
        else:
            row[ch[NIS], c], row[ch[NIS] + 1, c] = math.nan, 0.0
        for i in range(mu.shape[1]):
            mu_row[k, i] = mu[k, i]
