"""Reference paths: arc-length sampled geometry, B-spline fitting and pose projection.

All positions are local ENU metres (x east, y north), angles are radians, curvature is in
1/m and positive when the path turns left (counter-clockwise). A :class:`Path` is a polyline
sampled uniformly in arc length; values between samples are interpolated linearly (heading
angle-aware).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import ArrayLike, NDArray

from orchardnav import limits
from orchardnav._types import Array as FloatArray
from orchardnav.errors import UserError
from orchardnav.geometry.angles import wrap_angle

if TYPE_CHECKING:
    from scipy.spatial import cKDTree

SEGMENT_KINDS = ("row", "turn", "lead", "path", "reverse")
"""Allowed values of :attr:`Path.segment_kinds`. A ``reverse`` segment is driven backwards
(the vehicle faces ``heading + pi``); every other kind is driven forwards."""

#: a heading change [rad] between consecutive samples above this is a pivot (turn in place)
PIVOT_JUMP = 0.35

_DUPLICATE_TOL = 1e-9  # [m] consecutive points closer than this are one point
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(5)


class Projection(NamedTuple):
    """Projection of poses onto a path. Every field has the (broadcast) shape of the input x.

    s          arc length of the foot point [m]
    e_y        lateral error [m], positive when the pose is LEFT of the path (direction of travel)
    e_theta    heading error wrap(theta - heading_p) [rad] (on a ``reverse`` segment against
               the vehicle's heading there, heading_p + pi)
    curvature  path curvature at the foot point [1/m]
    x_p, y_p   foot point [m]
    heading_p  path heading at the foot point [rad]
    index      index of the path sample nearest to the foot point (int)
    distance   Euclidean distance from the pose to the foot point [m]
    """

    s: FloatArray
    e_y: FloatArray
    e_theta: FloatArray
    curvature: FloatArray
    x_p: FloatArray
    y_p: FloatArray
    heading_p: FloatArray
    index: NDArray[np.intp]
    distance: FloatArray


class Stops(NamedTuple):
    """Stops of a path (see :attr:`Path.stops`); arrays of the same length."""

    index: NDArray[np.intp]  # sample index of the stop
    s: FloatArray  # arc length [m]
    heading_in: FloatArray  # vehicle heading on arrival [rad]
    heading_out: FloatArray  # vehicle heading to leave with [rad]
    pivot: NDArray[np.bool_]  # True: turn in place; False: a cusp (change of direction)


def _uniform_grid(length: float, ds: float) -> FloatArray:
    """Uniform arc-length grid from 0 to ``length`` [m] with spacing <= ``ds`` [m].

    Refuses (one-line :class:`UserError`) a path above :data:`orchardnav.limits.PATH_LENGTH`
    or :data:`~orchardnav.limits.PATH_SAMPLES` before allocating it.
    """
    limits.check_path(length, ds, "path length")
    n = max(1, int(np.ceil(length / ds - 1e-9)))
    return np.linspace(0.0, length, n + 1)


def _check_ds(ds: float) -> float:
    ds = float(ds)
    if not np.isfinite(ds) or ds <= 0.0:
        raise UserError(f"sample spacing ds must be a positive number of metres, got {ds!r}")
    return ds


def _parabola_slope(t: FloatArray, p: FloatArray, at: float) -> FloatArray:
    """Derivative at ``at`` of the parabola through three points p[i] (2,) at parameters t[i]."""
    t0, t1, t2 = t
    return (
        p[0] * ((at - t1) + (at - t2)) / ((t0 - t1) * (t0 - t2))
        + p[1] * ((at - t0) + (at - t2)) / ((t1 - t0) * (t1 - t2))
        + p[2] * ((at - t0) + (at - t1)) / ((t2 - t0) * (t2 - t1))
    )


def _interp_angle(s_new: FloatArray, s_src: FloatArray, angle: FloatArray) -> FloatArray:
    """Angle-aware linear interpolation of ``angle`` [rad] given at ``s_src`` onto ``s_new``."""
    return wrap_angle(np.interp(s_new, s_src, np.unwrap(angle)))


@dataclass(frozen=True, eq=False)
class Path:
    """Reference path sampled uniformly in arc length (ENU metres, radians).

    Build it with :meth:`from_waypoints` (surveyed points, cubic B-spline) or
    :meth:`from_samples` (dense polyline or exact geometry); the route generators in
    :mod:`orchardnav.paths.routes` use the latter. The arrays are read-only.
    """

    s: FloatArray  # (M,) arc length [m], s[0] = 0, uniform spacing ds
    x: FloatArray  # (M,) east [m]
    y: FloatArray  # (M,) north [m]
    heading: FloatArray  # (M,) tangent direction [rad], wrapped to (-pi, pi]
    curvature: FloatArray  # (M,) signed curvature [1/m], positive = turning left (CCW)
    segment: NDArray[np.intp]  # (M,) segment id (0..K-1)
    segment_kinds: tuple[str, ...]  # kind of each segment id: "row", "turn", "lead", "path"
    geofence: FloatArray | None = None  # (K, 2) ENU polygon [m] the route must stay in

    def __post_init__(self) -> None:
        m = np.shape(self.s)[0] if np.ndim(self.s) == 1 else -1
        if m < 2:
            raise ValueError("a Path needs at least 2 samples in a 1-D arc-length array")
        for name in ("s", "x", "y", "heading", "curvature", "segment"):
            dtype = np.intp if name == "segment" else np.float64
            given = getattr(self, name)
            if isinstance(given, np.ndarray) and given.dtype == dtype and not given.flags.writeable:
                arr = given  # already read-only: share it (no copy of a long path)
            else:
                arr = np.array(given, dtype=dtype)
            if arr.shape != (m,):
                raise ValueError(f"Path.{name} has shape {arr.shape}, expected ({m},)")
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)
        # uniform spacing, as np.allclose(step, step[0], rtol=1e-9) but with one temporary
        step = np.diff(self.s)
        step0 = float(step[0])
        step -= step0
        np.abs(step, out=step)
        if self.s[0] != 0.0 or not (step0 > 0.0 and step.max() <= 1e-8 + 1e-9 * abs(step0)):
            raise ValueError("Path.s must start at 0 and be uniformly spaced (use from_samples)")
        del step
        kinds = tuple(str(k) for k in self.segment_kinds)
        if self.segment.min() < 0 or self.segment.max() >= len(kinds):
            raise ValueError("Path.segment ids must index into Path.segment_kinds")
        bad = sorted(set(kinds) - set(SEGMENT_KINDS))
        if bad:
            raise ValueError(f"unknown segment kind(s) {bad}; allowed: {SEGMENT_KINDS}")
        object.__setattr__(self, "segment_kinds", kinds)
        if self.geofence is not None:
            g = np.array(self.geofence, dtype=float)
            if g.ndim != 2 or g.shape[1] != 2 or g.shape[0] < 3 or not np.all(np.isfinite(g)):
                raise ValueError("Path.geofence must be a finite (K >= 3, 2) polygon")
            g.flags.writeable = False
            object.__setattr__(self, "geofence", g)

    # ------------------------------------------------------------------ direction and stops
    @cached_property
    def direction(self) -> NDArray[np.int8]:
        """Direction of travel per sample: +1 forwards, -1 backwards (``reverse`` segments).

        ``heading`` is always the direction of motion along s; a vehicle on a reverse
        sample faces ``heading + pi`` (see :meth:`body_heading`)."""
        rev = np.array([k == "reverse" for k in self.segment_kinds], dtype=bool)
        d = np.where(rev[self.segment], -1, 1).astype(np.int8)
        d.flags.writeable = False
        return d

    @cached_property
    def body_heading(self) -> FloatArray:
        """Heading of the vehicle [rad] per sample: ``heading``, + pi on reverse samples."""
        h = wrap_angle(self.heading + np.where(self.direction < 0, np.pi, 0.0))
        h.flags.writeable = False
        return h

    @cached_property
    def stops(self) -> Stops:
        """Where the vehicle must stand still: pivots (the heading jumps at a sample by more
        than :data:`PIVOT_JUMP`: turn in place) and cusps (the direction of travel changes).

        Stop j lies at sample ``index[j]``; the vehicle arrives with body heading
        ``heading_in[j]`` (that of sample ``index - 1``) and leaves with ``heading_out[j]``.
        The stops cut the path into legs (:meth:`leg_bounds`)."""
        h, d = self.body_heading, self.direction
        jump = np.abs(wrap_angle(np.diff(self.heading))) > PIVOT_JUMP
        flip = np.diff(d) != 0
        k = np.flatnonzero(jump | flip) + 1
        return Stops(
            index=k.astype(np.intp),
            s=self.s[k].copy(),
            heading_in=h[k - 1].copy(),
            heading_out=h[k].copy(),
            pivot=np.abs(wrap_angle(h[k] - h[k - 1])) > PIVOT_JUMP,
        )

    def leg_bounds(self) -> tuple[FloatArray, FloatArray]:
        """Arc-length bounds [m] (start, end) of the legs between stops (one leg when the
        path has no stop). A vehicle on leg l is projected within [start[l], end[l]]."""
        st = self.stops.s
        # the leg before a stop ends one sample short of it: the stop sample carries the
        # heading to leave with, so the last polyline segment belongs to neither leg's heading
        return np.r_[0.0, st], np.r_[st - self.ds, self.length]

    def leg_of(self, s: ArrayLike) -> NDArray[np.intp]:
        """Leg index of arc length(s) ``s`` [m] (a stop belongs to the leg it starts)."""
        return np.searchsorted(self.stops.s, np.asarray(s, dtype=float), side="right")

    def with_runouts(self, runout: float = 5.0) -> tuple[Path, FloatArray]:
        """The legs of a path with stops laid end to end in s, each followed by a straight
        ``runout`` [m] along its last heading: what a controller sees, so that a look-ahead
        (preview, a front-axle point) past a stop continues straight instead of finding the
        next leg, which may run back over the same ground. Returns the path and the arc
        length offset [m] of each leg (s on it = s on ``self`` + offset)."""
        st = self.stops
        if st.s.size == 0:
            return self, np.zeros(1)
        n_run = max(1, round(runout / self.ds))
        starts = np.r_[0, st.index]
        ends = np.r_[st.index - 1, len(self) - 1]
        parts: list[tuple[FloatArray, ...]] = []
        offsets = np.empty(starts.size)
        k = 0
        steps = np.arange(1, n_run + 1) * self.ds
        for i, (a, b) in enumerate(zip(starts, ends, strict=True)):
            offsets[i] = (k - a) * self.ds
            h = self.heading[b]
            parts.append(
                (
                    np.r_[self.x[a : b + 1], self.x[b] + steps * np.cos(h)],
                    np.r_[self.y[a : b + 1], self.y[b] + steps * np.sin(h)],
                    np.r_[self.heading[a : b + 1], np.full(n_run, h)],
                    np.r_[self.curvature[a : b + 1], np.zeros(n_run)],
                    np.r_[self.segment[a : b + 1], np.full(n_run, self.segment[b])],
                )
            )
            k += b + 1 - a + n_run
        x, y, h, c, seg = (np.concatenate(z) for z in zip(*parts, strict=True))
        s = np.arange(x.size) * self.ds
        # the controller's mirrored problem: every leg driven forwards along its heading
        kinds = tuple("turn" if k == "reverse" else k for k in self.segment_kinds)
        return Path(s, x, y, h, c, seg.astype(np.intp), kinds), offsets

    # ------------------------------------------------------------------ basic properties
    @property
    def length(self) -> float:
        """Total arc length [m]."""
        return float(self.s[-1])

    @property
    def ds(self) -> float:
        """Uniform sample spacing [m] (at most the ``ds`` asked for at construction)."""
        return float(self.s[-1] - self.s[0]) / (self.s.shape[0] - 1)

    def __len__(self) -> int:
        return int(self.s.shape[0])

    def __repr__(self) -> str:
        return (
            f"Path(length={self.length:.3f} m, samples={len(self)}, ds={self.ds:.4f} m, "
            f"segments={len(self.segment_kinds)})"
        )

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_waypoints(cls, xy: ArrayLike, ds: float = 0.05) -> Path:
        """Cubic B-spline through waypoints ``xy`` (K, 2) [m], resampled every ``ds`` [m].

        The spline is parameterised by chord length, with clamped ends whose tangents are
        those of the parabola through the first (last) three points (Bessel end conditions);
        duplicate consecutive points are dropped. Two distinct points give a straight line, three a
        quadratic. Heading and curvature come from the spline's analytic derivatives,
        kappa = (x'y'' - y'x'') / |r'|^3. Raises :class:`UserError` for fewer than two
        distinct or non-finite waypoints.
        """
        ds = _check_ds(ds)
        pts = np.asarray(xy, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise UserError(f"waypoints must be an array of shape (K, 2), got shape {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise UserError("waypoints contain non-finite coordinates")
        if pts.shape[0] > 1:
            keep = np.r_[True, np.hypot(*np.diff(pts, axis=0).T) > _DUPLICATE_TOL]
            pts = pts[keep]
        if pts.shape[0] < 2:
            raise UserError(f"a path needs at least 2 distinct waypoints, got {pts.shape[0]}")

        chord = np.hypot(*np.diff(pts, axis=0).T)
        limits.check(pts.shape[0], limits.WAYPOINTS, "waypoints")
        limits.check_path(float(chord.sum()), ds, "path length (waypoint chords)")
        t_knots = np.r_[0.0, np.cumsum(chord)]
        # here, not at the module's top: scipy.interpolate takes 0.4-0.7 s to import, and
        # only waypoint paths need it (docs/speed.md)
        from scipy.interpolate import make_interp_spline

        k = min(3, pts.shape[0] - 1)
        if k == 3:
            # Clamped ends with Bessel tangents (parabola through the end three points): local,
            # unlike not-a-knot, which couples the two end intervals and overshoots metres
            # when a long interval meets a short one (a row end followed by a tight corner).
            d_start = _parabola_slope(t_knots[:3], pts[:3], t_knots[0])
            d_end = _parabola_slope(t_knots[-3:], pts[-3:], t_knots[-1])
            spline = make_interp_spline(t_knots, pts, k=3, bc_type=([(1, d_start)], [(1, d_end)]))
        else:
            spline = make_interp_spline(t_knots, pts, k=k)
        d1 = spline.derivative(1)
        d2 = spline.derivative(2) if k >= 2 else None

        def speed(t: FloatArray) -> FloatArray:
            v = d1(t)
            return np.hypot(v[..., 0], v[..., 1])

        # Dense table of arc length vs parameter (5-point Gauss-Legendre per sub-interval).
        sub = np.maximum(8, np.ceil(chord / ds).astype(int))
        t_nodes = np.concatenate(
            [np.linspace(t_knots[i], t_knots[i + 1], n + 1)[:-1] for i, n in enumerate(sub)]
            + [t_knots[-1:]]
        )
        half = 0.5 * np.diff(t_nodes)
        mid = 0.5 * (t_nodes[1:] + t_nodes[:-1])
        tq = mid[:, None] + half[:, None] * _GL_NODES[None, :]
        seg_len = half * (speed(tq) @ _GL_WEIGHTS)
        s_nodes = np.r_[0.0, np.cumsum(seg_len)]
        length = float(s_nodes[-1])

        # Invert s(t) at the uniform grid: linear guess, then one Newton step.
        s_new = _uniform_grid(length, ds)
        t = np.interp(s_new, s_nodes, t_nodes)
        i = np.clip(np.searchsorted(t_nodes, t, side="right") - 1, 0, t_nodes.size - 2)
        h = 0.5 * (t - t_nodes[i])
        tq = (t_nodes[i] + h)[:, None] + h[:, None] * _GL_NODES[None, :]
        s_t = s_nodes[i] + h * (speed(tq) @ _GL_WEIGHTS)
        t = np.clip(t - (s_t - s_new) / np.maximum(speed(t), 1e-12), t_knots[0], t_knots[-1])
        t[0], t[-1] = t_knots[0], t_knots[-1]

        p = spline(t)
        v = d1(t)
        heading = np.arctan2(v[:, 1], v[:, 0])
        if d2 is None:
            curvature = np.zeros_like(s_new)
        else:
            a = d2(t)
            sp = np.maximum(np.hypot(v[:, 0], v[:, 1]), 1e-12)
            curvature = (v[:, 0] * a[:, 1] - v[:, 1] * a[:, 0]) / sp**3
        return cls(
            s=s_new,
            x=p[:, 0],
            y=p[:, 1],
            heading=wrap_angle(heading),
            curvature=curvature,
            segment=np.zeros(s_new.size, dtype=np.intp),
            segment_kinds=("path",),
        )

    @classmethod
    def from_samples(
        cls,
        x: ArrayLike,
        y: ArrayLike,
        heading: ArrayLike | None = None,
        curvature: ArrayLike | None = None,
        segment: ArrayLike | None = None,
        segment_kinds: tuple[str, ...] | list[str] | None = None,
        ds: float = 0.05,
    ) -> Path:
        """Resample a dense polyline (or exactly sampled geometry) uniformly by arc length.

        ``x``, ``y`` [m] are linearly interpolated in chord length. ``heading`` [rad] is
        interpolated angle-aware and ``curvature`` [1/m] linearly when given; otherwise they
        come from finite differences of the resampled points (heading) and of the heading
        (curvature). ``segment`` ids are carried over from the source sample at or before
        each new sample; ``segment_kinds`` defaults to ``"path"`` for every id. Consecutive
        duplicate points are dropped. Raises :class:`UserError` for bad data (mismatched
        shapes, non-finite values, fewer than two distinct points).
        """
        ds = _check_ds(ds)
        xs = np.asarray(x, dtype=float).ravel()
        ys = np.asarray(y, dtype=float).ravel()
        n = xs.size
        if ys.size != n:
            raise UserError(f"x and y have different lengths ({n} and {ys.size})")
        arrays: dict[str, FloatArray] = {}
        for name, arr in (("heading", heading), ("curvature", curvature)):
            if arr is not None:
                a = np.asarray(arr, dtype=float).ravel()
                if a.size != n:
                    raise UserError(f"{name} has {a.size} samples, x has {n}")
                arrays[name] = a
        if segment is None:
            seg = np.zeros(n, dtype=np.intp)
        else:
            seg = np.asarray(segment).ravel()
            if seg.size != n:
                raise UserError(f"segment has {seg.size} samples, x has {n}")
            if n and (not np.all(seg == np.round(seg)) or seg.min() < 0):
                raise UserError("segment ids must be non-negative integers")
            seg = seg.astype(np.intp)
        n_seg = int(seg.max()) + 1 if n else 1
        kinds = ("path",) * n_seg if segment_kinds is None else tuple(segment_kinds)
        if len(kinds) < n_seg:
            raise UserError(f"segment_kinds has {len(kinds)} entries, segment ids need {n_seg}")
        if not (np.all(np.isfinite(xs)) and np.all(np.isfinite(ys))):
            raise UserError("path samples contain non-finite coordinates")
        for name, a in arrays.items():
            if not np.all(np.isfinite(a)):
                raise UserError(f"path {name} contains non-finite values")

        if n > 1:
            keep = np.r_[True, np.hypot(np.diff(xs), np.diff(ys)) > _DUPLICATE_TOL]
            xs, ys, seg = xs[keep], ys[keep], seg[keep]
            arrays = {k: v[keep] for k, v in arrays.items()}
        if xs.size < 2:
            raise UserError(f"a path needs at least 2 distinct points, got {xs.size}")

        s_src = np.r_[0.0, np.cumsum(np.hypot(np.diff(xs), np.diff(ys)))]
        s_new = _uniform_grid(float(s_src[-1]), ds)
        x_new = np.interp(s_new, s_src, xs)
        y_new = np.interp(s_new, s_src, ys)
        edge = 2 if s_new.size >= 3 else 1
        if "heading" in arrays:
            h_new = _interp_angle(s_new, s_src, arrays["heading"])
        else:
            h_new = np.arctan2(
                np.gradient(y_new, s_new, edge_order=edge),
                np.gradient(x_new, s_new, edge_order=edge),
            )
        if "curvature" in arrays:
            k_new = np.interp(s_new, s_src, arrays["curvature"])
        else:
            k_new = np.gradient(np.unwrap(h_new), s_new, edge_order=edge)
        src_idx = np.clip(np.searchsorted(s_src, s_new, side="right") - 1, 0, s_src.size - 1)
        return cls(
            s=s_new,
            x=x_new,
            y=y_new,
            heading=wrap_angle(h_new),
            curvature=k_new,
            segment=seg[src_idx],
            segment_kinds=kinds,
        )

    # ------------------------------------------------------------------ queries
    def _locate(self, s: ArrayLike) -> tuple[NDArray[np.intp], FloatArray]:
        """Sample index i and fraction u in [0, 1] so that s = s[i] + u * ds (s clipped)."""
        sc = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        q = sc / self.ds
        i = np.clip(np.floor(q).astype(np.intp), 0, len(self) - 2)
        return i, np.clip(q - i, 0.0, 1.0)

    def _interp(self, i: NDArray[np.intp], u: FloatArray) -> tuple[FloatArray, ...]:
        """Interpolate x, y, heading (angle-aware), curvature between samples i and i+1."""
        j = i + 1
        x = self.x[i] + u * (self.x[j] - self.x[i])
        y = self.y[i] + u * (self.y[j] - self.y[i])
        h = wrap_angle(self.heading[i] + u * wrap_angle(self.heading[j] - self.heading[i]))
        k = self.curvature[i] + u * (self.curvature[j] - self.curvature[i])
        return x, y, h, k

    def sample(self, s: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Position x, y [m], heading [rad] and curvature [1/m] at arc length ``s`` [m].

        ``s`` may have any shape; it is clipped to [0, length].
        """
        i, u = self._locate(s)
        x, y, h, k = self._interp(i, u)
        return x, y, h, k

    def curvature_ahead(self, s: ArrayLike, distance: ArrayLike) -> FloatArray:
        """Curvature [1/m] at arc length ``s + distance`` [m] (clipped to the path), any shape."""
        i, u = self._locate(np.asarray(s, dtype=float) + np.asarray(distance, dtype=float))
        return self.curvature[i] + u * (self.curvature[i + 1] - self.curvature[i])

    def radius_violations(
        self, r_min: float, tol: float = 1e-6
    ) -> list[tuple[float, float, float]]:
        """Runs of samples where |curvature| > 1/r_min + tol.

        ``r_min`` [m] is the minimum turning radius, ``tol`` [1/m] an absolute curvature
        tolerance. Returns one ``(s_start, s_end, min_radius)`` [m] per contiguous run (empty
        list when the path respects ``r_min``).
        """
        r_min = float(r_min)
        if not np.isfinite(r_min) or r_min <= 0.0:
            raise UserError(f"r_min must be a positive radius in metres, got {r_min!r}")
        bad = np.abs(self.curvature) > 1.0 / r_min + tol
        if not bad.any():
            return []
        edges = np.diff(np.r_[0, bad.astype(np.int8), 0])
        starts = np.flatnonzero(edges == 1)
        ends = np.flatnonzero(edges == -1)  # exclusive
        out = []
        for a, b in zip(starts, ends, strict=True):
            k_max = float(np.max(np.abs(self.curvature[a:b])))
            out.append((float(self.s[a]), float(self.s[b - 1]), 1.0 / k_max))
        return out

    def require_min_radius(self, r_min: float, tol: float = 1e-6) -> None:
        """Raise :class:`UserError` (one line) if the path anywhere turns tighter than r_min [m]."""
        runs = self.radius_violations(r_min, tol)
        if runs:
            worst = min(runs, key=lambda r: r[2])
            raise UserError(
                f"path violates the minimum turning radius {r_min:g} m in {len(runs)} place(s); "
                f"tightest radius {worst[2]:.3f} m at s = {worst[0]:.2f}-{worst[1]:.2f} m"
            )

    @cached_property
    def _tangent(self) -> tuple[FloatArray, FloatArray]:
        """Unit tangent (cos heading, sin heading) at every sample."""
        return np.cos(self.heading), np.sin(self.heading)

    def _refine(
        self,
        idx: NDArray[np.intp],
        qx: FloatArray,
        qy: FloatArray,
        bounds: tuple[NDArray[np.intp], NDArray[np.intp]] | None = None,
    ) -> tuple[NDArray[np.intp], FloatArray]:
        """Foot point (segment start a, fraction u in [0, 1]) of points q near sample ``idx``.

        The normal at sample ``idx`` decides which of its two adjacent segments holds the foot
        (ahead of the normal: the segment after, behind: the one before). On that segment
        the foot is where q - r(u) is perpendicular to the linearly interpolated tangent
        t(u) = (1 - u) t_a + u t_b: a quadratic in u with one root in [0, 1] when q lies
        between the normals at the segment's ends, otherwise u clamps to 0 or 1 (the path's
        ends). Unlike the perpendicular foot on the chord, this s is continuous and has no
        dead zones on the outside of curves. ``bounds`` (first, last sample index) keeps the
        foot on a leg of the path (u clamps at the leg's ends).
        """
        m = len(self)
        cx, cy = self._tangent
        ahead = (qx - self.x[idx]) * cx[idx] + (qy - self.y[idx]) * cy[idx] >= 0.0
        a = np.clip(np.where(ahead, idx, idx - 1), 0, m - 2)
        if bounds is not None:
            a = np.clip(a, bounds[0], bounds[1] - 1)
        ax, ay = self.x[a], self.y[a]
        bx, by = self.x[a + 1] - ax, self.y[a + 1] - ay
        tax, tay = cx[a], cy[a]
        dtx, dty = cx[a + 1] - tax, cy[a + 1] - tay
        rx, ry = qx - ax, qy - ay
        # f(u) = (r - u b) . (t_a + u dt) = c0 + c1 u + c2 u^2
        c0 = rx * tax + ry * tay
        c1 = rx * dtx + ry * dty - (bx * tax + by * tay)
        c2 = -(bx * dtx + by * dty)
        f1 = c0 + c1 + c2
        disc = np.sqrt(np.maximum(c1 * c1 - 4.0 * c2 * c0, 0.0))
        den = disc - c1
        with np.errstate(divide="ignore", invalid="ignore"):
            root = np.where(den > 0.0, 2.0 * c0 / den, 1.0)
        u = np.where(c0 <= 0.0, 0.0, np.where(f1 >= 0.0, 1.0, np.clip(root, 0.0, 1.0)))
        return a, u

    @cached_property
    def _tree(self) -> cKDTree:
        from scipy.spatial import cKDTree

        return cKDTree(np.column_stack([self.x, self.y]))

    def _windows(self, w: int) -> tuple[NDArray[np.float32], NDArray[np.float32], float, float]:
        """Sliding windows of length ``w`` over the end-padded, centred float32 samples.

        float32 (relative to the path's centre) only selects the nearest sample; the foot
        point is then refined in float64 (``_refine``). The windows are views; the padded
        arrays are cached per ``w``.
        """
        cache: dict[int, tuple] = self.__dict__.setdefault("_window_cache", {})
        if w not in cache:
            x0, y0 = float(np.mean(self.x)), float(np.mean(self.y))
            xs = np.concatenate([np.full(w, self.x[0]), self.x, np.full(w, self.x[-1])]) - x0
            ys = np.concatenate([np.full(w, self.y[0]), self.y, np.full(w, self.y[-1])]) - y0
            if len(cache) >= 8:  # bound memory when callers vary the window
                cache.clear()
            cache[w] = (
                sliding_window_view(xs.astype(np.float32), w),
                sliding_window_view(ys.astype(np.float32), w),
                x0,
                y0,
            )
        return cache[w]

    def project(
        self,
        x: ArrayLike,
        y: ArrayLike,
        theta: ArrayLike,
        s_guess: ArrayLike | None = None,
        window_back: float = 2.0,
        window_ahead: float = 8.0,
        fallback_distance: float = 1.0,
        s_lo: ArrayLike | None = None,
        s_hi: ArrayLike | None = None,
    ) -> Projection:
        """Project poses (x, y [m], theta [rad]) onto the path; batched and vectorised.

        ``x``, ``y``, ``theta`` (and ``s_guess`` when given) broadcast to a common shape; all
        outputs have that shape. With ``s_guess`` [m] (e.g. the previous projection) only the
        samples with s in [s_guess - window_back, s_guess + window_ahead] are searched, which
        keeps the right lap / row on self-overlapping paths. An element falls back to the
        global nearest sample when its windowed distance exceeds ``fallback_distance`` [m] and
        the global nearest sample is less than half as far; a non-finite ``s_guess`` element
        or ``s_guess=None`` means a global search. The nearest sample is then refined onto
        one of its two adjacent polyline segments: the foot point lies on the segment where
        the offset is normal to the interpolated tangent, so s is continuous (``_refine``).

        e_y = cross(tangent at the foot point, pose - foot point): positive LEFT of the path
        seen in the direction of travel, and equal to +/- ``distance`` between the ends;
        e_theta = wrap(theta - vehicle heading at the foot point), which on a ``reverse``
        segment is ``heading_p + pi`` (``heading_p`` is always the direction of motion).
        Beyond the ends the foot point clamps to the end point; e_y is then the lateral
        offset from the end tangent line and ``distance`` the distance to the end point.

        ``s_lo``, ``s_hi`` [m] (broadcast like ``x``) keep the foot point within one leg of
        a path with stops (:meth:`leg_bounds`): the search, the global fallback and the
        refinement never leave [s_lo, s_hi], so a pose near a pivot or a cusp stays on its
        leg even where the next leg runs over the same ground.
        """
        px, py, th, sg_b = _queries(x, y, theta, s_guess)
        if not (window_back >= 0.0 and window_ahead >= 0.0):
            raise UserError("window_back and window_ahead must be non-negative distances [m]")
        shape = px.shape
        qx, qy, qth = px.ravel(), py.ravel(), th.ravel()
        m = len(self)
        bounds = None
        if s_lo is not None or s_hi is not None:
            lo = np.zeros(px.shape) if s_lo is None else np.asarray(s_lo, dtype=float)
            hi = np.full(px.shape, self.length) if s_hi is None else np.asarray(s_hi, dtype=float)
            k_lo = np.clip(np.rint(np.broadcast_to(lo, px.shape).ravel() / self.ds), 0, m - 2)
            k_hi = np.clip(np.rint(np.broadcast_to(hi, px.shape).ravel() / self.ds), 0, m - 1)
            k_lo = k_lo.astype(np.intp)
            k_hi = np.maximum(k_hi.astype(np.intp), k_lo + 1)
            bounds = (k_lo, k_hi)
        sg_flat = None if s_guess is None else sg_b.ravel()
        return self._project_flat(
            qx, qy, qth, sg_flat, window_back, window_ahead, fallback_distance, bounds, shape
        )

    def _project_flat(
        self, qx: FloatArray, qy: FloatArray, qth: FloatArray, sg: FloatArray | None,
        window_back: float, window_ahead: float, fallback_distance: float,
        bounds: tuple[NDArray[np.intp], NDArray[np.intp]] | None, shape: tuple[int, ...],
    ) -> Projection:  # fmt: skip
        """:meth:`project` on flattened queries (``sg`` None: a global search), reshaped to
        ``shape`` (the numpy reference; ``kernels.paths.CompiledPath`` overrides it)."""
        m = len(self)
        if sg is None:
            _, idx = self._tree.query(np.column_stack([qx, qy]))
            idx = np.asarray(idx, dtype=np.intp)
        else:
            finite = np.isfinite(sg)
            ds = self.ds
            w = int(np.ceil((window_back + window_ahead) / ds)) + 2
            wx, wy, x0, y0 = self._windows(w)
            # Window start in the padded arrays (w copies of each end point on either side,
            # equivalent to clipping the index window to [0, M-1]).
            i_lo = np.floor((np.where(finite, sg, 0.0) - window_back) / ds)
            i_lo = np.clip(i_lo, -w, m).astype(np.intp) + w
            dx = wx[i_lo] - (qx - x0).astype(np.float32)[:, None]
            dy = wy[i_lo] - (qy - y0).astype(np.float32)[:, None]
            d2 = dx * dx + dy * dy
            if bounds is not None:  # only the samples of the leg
                k = i_lo[:, None] - w + np.arange(w)[None, :]
                d2[(k < bounds[0][:, None]) | (k > bounds[1][:, None])] = np.inf
            j = np.argmin(d2, axis=1)
            idx = np.clip(i_lo - w + j, 0, m - 1)
            wd = np.hypot(self.x[idx] - qx, self.y[idx] - qy)
            check = ~finite | (wd > fallback_distance)
            if check.any():
                gd, gi = self._tree.query(np.column_stack([qx[check], qy[check]]))
                use = ~finite[check] | (gd < 0.5 * wd[check])
                if bounds is not None:  # a fallback onto another leg is not taken
                    gi_a = np.asarray(gi, dtype=np.intp)
                    use &= (gi_a >= bounds[0][check]) & (gi_a <= bounds[1][check])
                sel = np.flatnonzero(check)[use]
                idx[sel] = np.asarray(gi, dtype=np.intp)[use]

        if bounds is not None:
            idx = np.clip(idx, bounds[0], bounds[1])
        a, u = self._refine(idx, qx, qy, bounds)
        xp, yp, hp, kp = self._interp(a, u)
        sp = self.s[a] + u * (self.s[a + 1] - self.s[a])
        dx, dy = qx - xp, qy - yp
        e_y = np.cos(hp) * dy - np.sin(hp) * dx
        nearest = np.where(u < 0.5, a, a + 1)

        def r(v: NDArray) -> NDArray:
            return v.reshape(shape)

        return Projection(
            s=r(sp),
            e_y=r(e_y),
            e_theta=r(wrap_angle(qth - hp - np.where(self.direction[a] < 0, np.pi, 0.0))),
            curvature=r(kp),
            x_p=r(xp),
            y_p=r(yp),
            heading_p=r(hp),
            index=r(nearest),
            distance=r(np.hypot(dx, dy)),
        )


def _queries(
    x: ArrayLike, y: ArrayLike, theta: ArrayLike, s_guess: ArrayLike | None
) -> tuple[NDArray, NDArray, NDArray, NDArray | None]:
    """``Path.project``'s query arrays broadcast to one shape (float); arrays that already
    are float arrays of one shape are used as they are (the common, batched call)."""
    qs = (x, y, theta) if s_guess is None else (x, y, theta, s_guess)
    if all(type(q) is np.ndarray and q.dtype == np.float64 for q in qs):
        shape = qs[0].shape
        if all(q.shape == shape for q in qs):
            return x, y, theta, s_guess  # type: ignore[return-value]
    px, py, th = np.broadcast_arrays(
        np.asarray(x, dtype=float), np.asarray(y, dtype=float), np.asarray(theta, dtype=float)
    )
    sg_b = None
    if s_guess is not None:
        sg_b = np.broadcast_to(np.asarray(s_guess, dtype=float), px.shape)
        px, py, th, sg_b = np.broadcast_arrays(px, py, th, sg_b)
    return px, py, th, sg_b
