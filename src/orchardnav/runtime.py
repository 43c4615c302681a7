"""The on-vehicle API: time-stamped GNSS fixes and encoder readings in, sprocket command out.

A thin single-vehicle facade over :class:`orchardnav.navigation.pipeline.NavigationPipeline`,
the step the simulator runs for its N trials (batch of one here). Every entry point takes an
explicit time stamp [s]; there is no wall clock inside. Bad measurements (NaN/inf,
out-of-order or duplicate time stamps) are rejected and counted, never raised, and the
command is always finite. An encoder reading is the mean sprocket speed since the previous
reading; inputs with one time stamp are taken in the order encoders, imu, GNSS, command.

    nav = Navigator(path)                        # proposed method by default
    nav.add_encoders(t, omega_left, omega_right) # rad/s, at the control rate
    nav.add_imu(t, yaw_rate)                     # rad/s (methods with a gyro only)
    nav.add_gnss(t, x, y, heading, fix, h_acc)   # ENU m, rad; per-axis 1-sigma [m]
    cmd = nav.command(t)                         # cmd.omega_left, cmd.omega_right [rad/s]
    est = nav.estimate()                         # pose, covariance, mode probabilities, slip
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from orchardnav._types import Array
from orchardnav.control.tracks import CommandLimits
from orchardnav.navigation.methods import METHODS, Method
from orchardnav.navigation.pipeline import NavigationPipeline, PipelineParams
from orchardnav.paths.path import Path
from orchardnav.safety import integrity as ig
from orchardnav.sensors.fix import FixType
from orchardnav.sensors.measurements import GnssBatch
from orchardnav.vehicle.params import TrackedVehicleParams


class Command(NamedTuple):
    """A sprocket command and the errors it was computed from (immutable; a named tuple:
    built at every control cycle, 0.5-0.9 µs against a frozen dataclass's 1.8-2.9 µs)."""

    t: float
    omega_left: float  # [rad/s]
    omega_right: float  # [rad/s]
    speed: float  # [m/s]
    yaw_rate: float  # [rad/s]
    e_y: float  # [m] estimated lateral error (left positive)
    e_theta: float  # [rad]
    s: float  # [m] progress along the path
    status: str  # "go", "slow", "stop"
    reason: str = ""  # why not "go": "no fix yet", "end of path", or the monitor's reasons


@dataclass(frozen=True)
class Estimate:
    """The fused estimate at time t."""

    t: float
    pose: Array  # (3,) [x, y, theta]
    covariance: Array  # (3, 3)
    mode_names: list[str]
    mode_probabilities: Array  # (r,)
    slip: Array  # (3,) mode-weighted [i_l, i_r, alpha]


@dataclass
class Counters:
    """Rejected inputs, by reason."""

    out_of_order: int = 0
    duplicate: int = 0
    non_finite: int = 0
    gated_position: int = 0
    gated_heading: int = 0
    extra: dict[str, int] = field(default_factory=dict)

    def as_dict(self) -> dict[str, int]:
        """Every counter by name (the five main ones, then the others)."""
        main = ("out_of_order", "duplicate", "non_finite", "gated_position", "gated_heading")
        return {**{k: getattr(self, k) for k in main}, **self.extra}


class Navigator:
    """Estimator + controller for one vehicle (the pipeline step with N = 1).

    Args:
        path: the reference path; None estimates only (``command`` then says "no path").
        method: a ``Method`` or a registered name (default ``proposed``).
        vehicle, limits: chassis parameters and command limits.
        speed: cruise speed [m/s].
        max_step: longest single prediction step [s]; longer gaps are split.
        late_tolerance: a GNSS epoch up to this much older than the filter time [s] is
            applied at the filter time (receiver latency); older ones are out of order.
        max_gap: a forward jump of the time stamps longer than this [s] is not dead-reckoned:
            the estimate is dropped (counted as ``time_jump``) and the vehicle stops until the
            next fix.
        integrity: the integrity monitor's thresholds.
        params: all pipeline parameters at once (``PipelineParams``); when given it replaces
            ``speed``, ``max_step``, ``late_tolerance`` and ``max_gap``.
        boundary: geofence polygon (K, 2) ENU [m] (default: the path's ``geofence``);
            leaving it stops the vehicle (reason ``geofence``).
        resume: start from the route sample nearest the vehicle whose direction agrees with
            its heading (not the route's start); after a lost estimate, continue there.
    """

    def __init__(
        self,
        path: Path | None,
        method: Method | str = "proposed",
        vehicle: TrackedVehicleParams | None = None,
        limits: CommandLimits | None = None,
        speed: float = 1.0,
        max_step: float = 0.05,
        late_tolerance: float = 0.1,
        max_gap: float = 2.0,
        integrity: ig.IntegrityParams | None = None,
        params: PipelineParams | None = None,
        boundary: NDArray[np.float64] | None = None,
        resume: bool = False,
    ) -> None:
        if params is None:
            params = PipelineParams(
                speed=float(speed),
                max_step=float(max_step),
                late_tolerance=float(late_tolerance),
                max_gap=float(max_gap),
            )
        self.path = path
        self.method = METHODS[method] if isinstance(method, str) else method
        self.pipeline = NavigationPipeline(
            self.method, path, 1, vehicle, limits, integrity, params, boundary=boundary,
            resume=resume,
        )  # fmt: skip
        self.vehicle = self.pipeline.vehicle
        self.limits = self.pipeline.limits
        self.integrity = self.pipeline.integrity
        self.params = params
        self.estimator = self.pipeline.estimator
        self._arrived = np.ones(1, dtype=bool)  # a GNSS epoch's "arrived" (never written)

    @property
    def speed(self) -> float:
        return self.params.speed

    @property
    def counters(self) -> Counters:
        """Rejected inputs by reason (a snapshot)."""
        c = {k: int(v[0]) for k, v in self.pipeline.counters.items()}
        main = ("out_of_order", "duplicate", "non_finite", "gated_position", "gated_heading")
        extra = {k: v for k, v in c.items() if k not in main and v}
        return Counters(*(c[k] for k in main), extra=extra)

    def set_path(self, path: Path | None) -> None:
        """Follow ``path`` from the next command on (None: estimate only)."""
        self.path = path
        self.pipeline.set_path(path)

    # --- inputs -------------------------------------------------------------------------
    def add_encoders(self, t: float, omega_left: float, omega_right: float) -> bool:
        """Sprocket speeds [rad/s] measured at t [s]: the mean since the previous reading."""
        u = np.array([[omega_left, omega_right]], dtype=float)
        return bool(self.pipeline.encoders(float(t), u)[0])

    def add_imu(self, t: float, yaw_rate: float) -> bool:
        """A z-axis gyro reading [rad/s] at t [s] (the mean since the previous reading);
        fused only by a method with a gyro (``proposed+imu``), ignored by the others.
        Returns whether it was fused."""
        return bool(self.pipeline.imu(float(t), np.array([float(yaw_rate)]))[0])

    def add_gnss(
        self,
        t: float,
        x: float,
        y: float,
        heading: float = float("nan"),
        fix: int = FixType.RTK_FIXED,
        h_acc: float = float("nan"),
        heading_acc: float = float("nan"),
    ) -> bool:
        """A GNSS epoch at t [s]: ENU position [m], yaw [rad] (NaN if none), fix type,
        per-axis accuracy [m] and heading accuracy [rad] as the receiver reports them.
        Returns whether the position was used (not gated, valid)."""
        batch = GnssBatch(
            np.array([[x, y, heading]], dtype=float),
            np.array([int(fix)]),
            np.array([h_acc], dtype=float),
            np.array([heading_acc], dtype=float),
            self._arrived,
        )
        return bool(self.pipeline.gnss(float(t), batch)[0])

    # --- outputs ------------------------------------------------------------------------
    def estimate(self) -> Estimate | None:
        """The fused estimate at the last input time (None before the first fix)."""
        p = self.pipeline
        if not p.has_estimate[0]:
            return None
        x, P = p.fused()
        return Estimate(
            float(p.t_filter[0]),
            x[0].copy(),
            P[0].copy(),
            p.model_names,
            p.mode_probabilities()[0].copy(),
            p.slip()[0].copy(),
        )

    def command(self, t: float) -> Command:
        """Sprocket command at time t [s] (predicts the estimate forward to t)."""
        nan = float("nan")
        c = self.pipeline.command(float(t))
        if not c.has_estimate[0]:
            return Command(t, 0.0, 0.0, 0.0, 0.0, nan, nan, nan, "stop", "no fix yet")
        if self.path is None:
            return Command(t, 0.0, 0.0, 0.0, 0.0, nan, nan, nan, "stop", "no path")
        pr = c.proj
        bits = c.reason.item()
        if c.at_end.item():
            reason = "end of path"
        elif bits:
            reason = ", ".join(n for bit, n in ig.REASON_NAMES.items() if bits & bit)
        else:
            reason = ""
        left, right = c.u[0].tolist()
        return Command(
            t, left, right, c.v.item(), c.omega.item(), pr.e_y.item(), pr.e_theta.item(),
            pr.s.item(), ig.STATUS_NAMES[c.status.item()], reason,
        )  # fmt: skip
