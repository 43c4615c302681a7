"""The compiled twin of ``Path.project`` (after its argument checks), ``Path.curvature_ahead``
and ``control.tracks.curvature_speed_limit``; the numpy methods stay the reference
(tests/test_kernels.py compares both). :class:`CompiledPath` is a path whose two queries
are these kernels (``kernels.backends.CompiledBackend.path``)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from orchardnav.paths.path import Path, Projection

_EMPTY = np.zeros(1, dtype=np.intp)


def compiled_path(path: Path) -> Path:
    """``path`` whose ``project`` and ``curvature_ahead`` run compiled: a
    :class:`CompiledPath` sharing the path's arrays and caches (``path`` itself when it is
    one already)."""
    from orchardnav.paths.path import Path

    global CompiledPath
    if CompiledPath is None:

        class _CompiledPath(Path):
            """A :class:`~orchardnav.paths.path.Path` queried by the kernels."""

            def _project_flat(self, qx, qy, qth, sg, back, ahead, fallback, bounds, shape):
                return project(self, qx, qy, qth, sg, back, ahead, fallback, bounds, shape)

            def curvature_ahead(self, s, distance):
                return curvature_ahead(self, s, distance)

        CompiledPath = _CompiledPath
    if isinstance(path, CompiledPath):
        return path
    view = object.__new__(CompiledPath)
    view.__dict__ = path.__dict__  # one set of arrays and caches (KD tree, kernel tables)
    return view


#: the class of :func:`compiled_path` (made on first use: ``paths.path`` loads scipy)
CompiledPath: type | None = None


def same_shape_floats(arrs: list) -> list[np.ndarray] | None:
    """``arrs`` as they are when all are float64 arrays of one shape (the batched call:
    no broadcast views needed), else None."""
    a0 = arrs[0]
    if type(a0) is not np.ndarray:
        return None
    shape = a0.shape
    for a in arrs:
        if type(a) is not np.ndarray or a.dtype != np.float64 or a.shape != shape:
            return None
    return arrs


def project(
    path: Path,
    qx: np.ndarray,
    qy: np.ndarray,
    qth: np.ndarray,
    sg: np.ndarray | None,
    window_back: float,
    window_ahead: float,
    fallback_distance: float,
    bounds: tuple[np.ndarray, np.ndarray] | None,
    shape: tuple[int, ...],
) -> Projection:
    """``Path.project`` on flattened queries (``sg`` None: global search), reshaped."""
    from orchardnav.kernels import path_nb
    from orchardnav.paths.path import Projection

    m = len(path)
    tab = path_table(path)  # the rows every kernel reads (one compiled refinement for all)
    bounded = bounds is not None
    klo, khi = (bounds[0], bounds[1]) if bounded else (_EMPTY, _EMPTY)
    if sg is None:  # the KD tree only where it decides (scipy.spatial: 0.4 s to import)
        idx, ask = path_nb.global_nearest(*sweep(path), qx, qy)
        if ask.any():
            check = np.flatnonzero(ask)
            idx[check] = path._tree.query(np.column_stack([qx[check], qy[check]]))[1]
    else:
        ds = path.ds
        w = int(np.ceil((window_back + window_ahead) / ds)) + 2
        xs32, ys32, x0, y0 = _padded(path, w)
        idx = path_nb.window_nearest(
            xs32, ys32, x0, y0, qx, qy, sg, float(window_back), ds, w, m, klo, khi, bounded
        )
        ties = path_nb.global_fallback(
            tab[0], tab[1], *sweep(path), idx, qx, qy, sg, float(fallback_distance), klo, khi,
            bounded,
        )  # fmt: skip
        if ties.any():  # the KD tree's choice among equally near samples
            check = np.flatnonzero(ties)
            gi = np.asarray(path._tree.query(np.column_stack([qx[check], qy[check]]))[1])
            if bounded:
                inside = (gi >= klo[check]) & (gi <= khi[check])
                check, gi = check[inside], gi[inside]
            idx[check] = gi
    out, index = path_nb.refine(*tab, idx, qx, qy, qth, klo, khi, bounded)
    r = [v.reshape(shape) for v in out]
    return Projection(
        s=r[0], e_y=r[1], e_theta=r[2], curvature=r[3], x_p=r[4], y_p=r[5], heading_p=r[6],
        index=index.reshape(shape), distance=r[7],
    )  # fmt: skip


def sweep(path: Path) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The samples sorted along the coordinate with the larger extent, for
    ``path_nb.nearest_sweep``: (axis, key, x, y, sample indices), cached on the path."""
    c = path.__dict__.get("_kernel_sweep")
    if c is None:
        axis = 0 if np.ptp(path.x) >= np.ptp(path.y) else 1
        order = np.argsort(path.x if axis == 0 else path.y, kind="stable").astype(np.intp)
        xs, ys = np.ascontiguousarray(path.x[order]), np.ascontiguousarray(path.y[order])
        c = (axis, xs if axis == 0 else ys, xs, ys, order)
        path.__dict__["_kernel_sweep"] = c
    return c


def path_table(path: Path) -> np.ndarray:
    """The path's samples as the kernels read them, (8, M): x, y, heading, curvature, s,
    direction (as float) and the interpolated tangent's cos and sin (cached on the path)."""
    c = path.__dict__.get("_kernel_table")
    if c is None:
        cx, cy = path._tangent
        rows = [path.x, path.y, path.heading, path.curvature, path.s, path.direction, cx, cy]
        c = np.ascontiguousarray(np.stack([np.asarray(r, float) for r in rows]))
        path.__dict__["_kernel_table"] = c
    return c


def padded_pair(path: Path, w: int) -> tuple[np.ndarray, float, float]:
    """``_padded``'s float32 x and y as one (2, M + 2 w) array, and the centre x0, y0."""
    xs32, ys32, x0, y0 = _padded(path, w)
    return np.ascontiguousarray(np.stack([xs32, ys32])), x0, y0


def _padded(path: Path, w: int) -> tuple[np.ndarray, np.ndarray, float, float]:
    """The end-padded, centred float32 samples of ``Path._windows`` as flat arrays
    (cached on the path per ``w``)."""
    cache: dict[int, tuple] = path.__dict__.setdefault("_kernel_pad_cache", {})
    if w not in cache:
        x0, y0 = float(np.mean(path.x)), float(np.mean(path.y))
        xs = np.concatenate([np.full(w, path.x[0]), path.x, np.full(w, path.x[-1])]) - x0
        ys = np.concatenate([np.full(w, path.y[0]), path.y, np.full(w, path.y[-1])]) - y0
        if len(cache) >= 8:
            cache.clear()
        cache[w] = (xs.astype(np.float32), ys.astype(np.float32), x0, y0)
    return cache[w]


def curvature_ahead(path: Path, s: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """``Path.curvature_ahead`` for any broadcastable shapes."""
    from orchardnav.kernels import path_nb

    same = same_shape_floats([s, distance])
    s_b, d_b = same or np.broadcast_arrays(np.asarray(s, float), np.asarray(distance, float))
    out = path_nb.curvature_ahead(path.curvature, path.ds, path.length, s_b.ravel(), d_b.ravel())
    return out.reshape(s_b.shape)


def curvature_speed_limit(
    v: np.ndarray,
    path: Path,
    s: np.ndarray,
    max_yaw_rate: float,
    margin: float = 0.7,
    horizon: float = 1.5,
) -> np.ndarray:
    """``control.tracks.curvature_speed_limit`` for any broadcastable shapes."""
    from orchardnav.kernels import path_nb

    same = same_shape_floats([v, s])
    v_b, s_b = same or np.broadcast_arrays(np.asarray(v, float), np.asarray(s, float))
    out = path_nb.curvature_speed_limit(
        path.curvature, path.ds, path.length, v_b.ravel(), s_b.ravel(), float(max_yaw_rate),
        float(margin), float(horizon),
    )  # fmt: skip
    return out.reshape(v_b.shape)
