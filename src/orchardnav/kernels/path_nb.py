"""Compiled path queries (numba, ``cache=True``): the windowed nearest-sample search, the
foot-point refinement and interpolation of ``paths.path.Path.project``, and
``Path.curvature_ahead`` / ``control.tracks.curvature_speed_limit``.

Same operations as the numpy reference, element by element: the window search runs in
float32 relative to the path's centre (as ``Path._windows``) and keeps the first minimum
(a NaN distance wins, as ``np.argmin``); the refinement is ``Path._refine``.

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
from orchardnav.kernels.imm_nb import wrap


@njit(cache=True, error_model="numpy", forceinline=True, _nrt=False)
def window_one(xs32, ys32, x0, y0, qx, qy, sg, window_back, ds, w, m, klo, khi, bounded):
    """:func:`window_nearest` for one query (scalars; ``klo``, ``khi`` its leg bounds)."""
    g = sg if math.isfinite(sg) else 0.0
    lo = math.floor((g - window_back) / ds)
    lo = min(max(lo, -w), m)
    i_lo = int(lo) + w
    fx = np.float32(qx - x0)
    fy = np.float32(qy - y0)
    best = np.float32(np.inf)
    j = 0
    for t in range(w):
        if bounded:
            kk = i_lo - w + t
            if kk < klo or kk > khi:
                continue
        dx = xs32[i_lo + t] - fx
        dy = ys32[i_lo + t] - fy
        d2 = dx * dx + dy * dy
        if math.isnan(d2):
            j = t
            break
        if d2 < best:
            best = d2
            j = t
    return min(max(i_lo - w + j, 0), m - 1)


@njit(cache=True, error_model="numpy", _nrt=False)
def nearest_sweep(axis, key, xs, ys, order, qx, qy):
    """The path sample nearest to (qx, qy) over all samples, exactly (the KD-tree query of
    ``Path.project``'s global search): a sweep outwards from the query along the samples
    sorted by one coordinate (``axis`` 0: x, 1: y; ``key``: that coordinate, sorted;
    ``xs``, ``ys``: the samples in that order; ``order``: their indices), nearest key
    first, until the key distance alone exceeds the best. Distances as ``cKDTree`` (sum
    of the squared differences, x first, then the square root). Returns (index,
    distance, tie): ``tie`` when another sample is exactly as near (a path over itself: a
    cusp, a closed loop), where the KD tree's choice is its own (the caller asks it);
    (-1, inf, False) for a non-finite query. At most all samples are visited (a query far
    from a path along the sorted axis' normal); near a path, a few."""
    if not (math.isfinite(qx) and math.isfinite(qy)):
        return -1, math.inf, False
    m = key.size
    q = qx if axis == 0 else qy
    lo, hi = 0, m
    while lo < hi:  # the first sorted position with key >= q
        mid = (lo + hi) // 2
        if key[mid] < q:
            lo = mid + 1
        else:
            hi = mid
    i, j = lo - 1, lo
    best, bi, tie = math.inf, -1, False
    while i >= 0 or j < m:
        di = q - key[i] if i >= 0 else math.inf
        dj = key[j] - q if j < m else math.inf
        if di <= dj:
            dk, k = di, i
            i -= 1
        else:
            dk, k = dj, j
            j += 1
        if dk * dk > best:  # every sample left is at least this far along the key
            break
        dx = xs[k] - qx
        dy = ys[k] - qy
        d2 = dx * dx + dy * dy
        if d2 < best:
            best, bi, tie = d2, order[k], False
        elif d2 == best:
            tie = True
    return bi, math.sqrt(best), tie


@njit(cache=True, error_model="numpy")
def global_nearest(axis, key, xs, ys, order, qx, qy):
    """:func:`nearest_sweep` of every query (``Path.project`` without a hint). Returns
    (idx, ask): the nearest samples, and the queries the KD tree decides (a tie, or a
    non-finite query: idx 0 there)."""
    n = qx.size
    idx = np.zeros(n, dtype=np.intp)
    ask = np.zeros(n, dtype=np.bool_)
    for k in range(n):
        g, _, tie = nearest_sweep(axis, key, xs, ys, order, qx[k], qy[k])
        if g < 0 or tie:
            ask[k] = True
        else:
            idx[k] = g
    return idx, ask


@njit(cache=True, error_model="numpy", forceinline=True, _nrt=False)
def fallback_one(X, Y, axis, key, xs, ys, order, k, qx, qy, sg, fallback_distance):
    """``Path.project``'s global fallback for one query whose window's nearest sample is
    ``k``: where ``sg`` is not finite, or ``k`` is farther than ``fallback_distance``, the
    nearest sample if it is less than half as far (``nearest_sweep``). Returns (g, tie):
    g that sample (-1: keep ``k``); ``tie`` when it would be taken but another sample is
    as near (g -1: the caller asks the KD tree)."""
    finite = math.isfinite(sg)
    wd = math.hypot(X[k] - qx, Y[k] - qy)
    if finite and not wd > fallback_distance:
        return -1, False
    g, gd, tie = nearest_sweep(axis, key, xs, ys, order, qx, qy)
    if g >= 0 and (not finite or gd < 0.5 * wd):
        return (-1, True) if tie else (g, False)
    return -1, False


@njit(cache=True, error_model="numpy")
def global_fallback(X, Y, axis, key, xs, ys, order, idx, qx, qy, sg, fallback_distance, klo,
                    khi, bounded):  # fmt: skip
    """:func:`fallback_one` for every query, in place on ``idx`` (``bounded``: only a
    sample inside the query's leg is taken). Returns the queries whose nearest sample is
    a tie (``idx`` unchanged there: the caller asks the KD tree)."""
    ties = np.zeros(qx.size, dtype=np.bool_)
    for k in range(qx.size):
        g, tie = fallback_one(
            X, Y, axis, key, xs, ys, order, idx[k], qx[k], qy[k], sg[k], fallback_distance
        )  # fmt: skip
        if tie:
            ties[k] = True
        elif g >= 0 and (not bounded or (g >= klo[k] and g <= khi[k])):
            idx[k] = g
    return ties


@njit(cache=True, error_model="numpy")
def window_nearest(xs32, ys32, x0, y0, qx, qy, sg, window_back, ds, w, m, klo, khi, bounded):
    """Nearest sample (float32 distances) in the window of ``w`` samples starting
    ``window_back`` [m] before ``sg`` (0 where ``sg`` is not finite) in the end-padded
    arrays; returns the sample index (clipped to the path) for every query."""
    n = qx.size
    idx = np.empty(n, dtype=np.intp)
    for k in range(n):
        lo_k = klo[k] if bounded else 0
        hi_k = khi[k] if bounded else 0
        idx[k] = window_one(
            xs32, ys32, x0, y0, qx[k], qy[k], sg[k], window_back, ds, w, m, lo_k, hi_k, bounded
        )
    return idx


@njit(cache=True, error_model="numpy", forceinline=True, _nrt=False)
def refine_one(X, Y, H, C, S, direction, cx, cy, i0, qx, qy, qth, klo, khi, bounded):
    """:func:`refine` for one query: (s, e_y, e_theta, curvature, x_p, y_p, heading_p,
    distance, index)."""
    m = X.size
    if bounded:
        i0 = min(max(i0, klo), khi)
    ahead = (qx - X[i0]) * cx[i0] + (qy - Y[i0]) * cy[i0] >= 0.0
    a = i0 if ahead else i0 - 1
    a = min(max(a, 0), m - 2)
    if bounded:
        a = min(max(a, klo), khi - 1)
    ax, ay = X[a], Y[a]
    bx, by = X[a + 1] - ax, Y[a + 1] - ay
    tax, tay = cx[a], cy[a]
    dtx, dty = cx[a + 1] - tax, cy[a + 1] - tay
    rx, ry = qx - ax, qy - ay
    c0 = rx * tax + ry * tay
    c1 = rx * dtx + ry * dty - (bx * tax + by * tay)
    c2 = -(bx * dtx + by * dty)
    f1 = c0 + c1 + c2
    q = c1 * c1 - 4.0 * c2 * c0
    if q < 0.0:
        q = 0.0
    den = math.sqrt(q) - c1
    root = 2.0 * c0 / den if den > 0.0 else 1.0
    if c0 <= 0.0:
        u = 0.0
    elif f1 >= 0.0:
        u = 1.0
    else:
        u = min(max(root, 0.0), 1.0) if not math.isnan(root) else root
    j = a + 1
    xp = X[a] + u * (X[j] - X[a])
    yp = Y[a] + u * (Y[j] - Y[a])
    hp = wrap(H[a] + u * wrap(H[j] - H[a]))
    kp = C[a] + u * (C[j] - C[a])
    dx, dy = qx - xp, qy - yp
    sp = S[a] + u * (S[j] - S[a])
    e_y = math.cos(hp) * dy - math.sin(hp) * dx
    e_th = wrap(qth - hp - (math.pi if direction[a] < 0 else 0.0))
    index = a if u < 0.5 else a + 1
    return sp, e_y, e_th, kp, xp, yp, hp, math.hypot(dx, dy), index


@njit(cache=True, error_model="numpy")
def refine(X, Y, H, C, S, direction, cx, cy, idx, qx, qy, qth, klo, khi, bounded):
    """Foot point on one of the two segments next to sample ``idx`` (``Path._refine``),
    interpolated; returns s, e_y, e_theta, curvature, x_p, y_p, heading_p, index,
    distance."""
    n = qx.size
    out = np.empty((8, n))
    index = np.empty(n, dtype=np.intp)
    for k in range(n):
        lo_k = klo[k] if bounded else 0
        hi_k = khi[k] if bounded else 0
        sp, e_y, e_th, kp, xp, yp, hp, dist, index[k] = refine_one(
            X, Y, H, C, S, direction, cx, cy, idx[k], qx[k], qy[k], qth[k], lo_k, hi_k, bounded
        )
        out[0, k], out[1, k], out[2, k], out[3, k] = sp, e_y, e_th, kp
        out[4, k], out[5, k], out[6, k], out[7, k] = xp, yp, hp, dist
    return out, index


@njit(cache=True, error_model="numpy", _nrt=False)
def curv_at(C, ds, length, s):
    sc = min(max(s, 0.0), length) if not math.isnan(s) else s
    q = sc / ds
    m = C.size
    if math.isnan(q):
        return np.nan
    i = min(max(math.floor(q), 0), m - 2)
    u = min(max(q - i, 0.0), 1.0)
    return C[i] + u * (C[i + 1] - C[i])


@njit(cache=True, error_model="numpy")
def curvature_ahead(C, ds, length, s, dist):
    """Curvature [1/m] at s + dist [m] (clipped to the path), 1-D arrays of one length."""
    out = np.empty(s.size)
    for k in range(s.size):
        out[k] = curv_at(C, ds, length, s[k] + dist[k])
    return out


@njit(cache=True, error_model="numpy", forceinline=True, _nrt=False)
def curvature_limit_one(C, ds, length, v, s, max_yaw_rate, margin, horizon):
    """:func:`curvature_speed_limit` for one speed v [m/s] at s [m]."""
    kmax = 0.0
    for f in (0.0, 0.25, 0.5, 0.75, 1.0):
        a = abs(curv_at(C, ds, length, s + f * horizon * v))
        if not math.isnan(kmax) and (math.isnan(a) or a > kmax):  # np.maximum
            kmax = a
    lim = margin * max_yaw_rate / kmax if kmax > 1e-9 else np.inf
    return min(v, lim) if not (math.isnan(v) or math.isnan(lim)) else np.nan


@njit(cache=True, error_model="numpy")
def curvature_speed_limit(C, ds, length, v, s, max_yaw_rate, margin, horizon):
    """min(v, margin w_max / max |kappa| over 0, 1/4, ..., 1 of horizon x v ahead)."""
    out = np.empty(v.size)
    for k in range(v.size):
        out[k] = curvature_limit_one(C, ds, length, v[k], s[k], max_yaw_rate, margin, horizon)
    return out
