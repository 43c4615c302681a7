"""The on-vehicle API: time-stamped GNSS fixes and encoder readings in, sprocket command out.

A thin class over the same batched core the simulator uses (batch of one). Every entry
point takes an explicit time stamp [s]; there is no wall clock inside. Bad measurements
(NaN/inf, out-of-order or duplicate time stamps) are rejected and counted, never raised,
and the command is always finite.

    nav = Navigator(path)                        # proposed method by default
    nav.add_encoders(t, omega_left, omega_right) # rad/s, at the control rate
    nav.add_gnss(t, x, y, heading, fix, h_acc)   # ENU m, rad; per-axis 1-sigma [m]
    cmd = nav.command(t)                         # cmd.omega_left, cmd.omega_right [rad/s]
    est = nav.estimate()                         # pose, covariance, mode probabilities, slip
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from orchardnav.control.registry import ControlInput, yaw_rate_command
from orchardnav.control.tracks import (
    CommandLimits,
    curvature_speed_limit,
    limit_yaw_rate,
    sprocket_speeds,
)
from orchardnav.estimation.tracked import PoseEstimator, lateral_std
from orchardnav.paths.path import Path
from orchardnav.safety import integrity as ig
from orchardnav.sensors import encoders as enc
from orchardnav.sensors.fix import FixType
from orchardnav.sensors.measurements import GnssBatch
from orchardnav.sim.methods import METHODS, Method
from orchardnav.vehicle.params import TrackedVehicleParams

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Command:
    """A sprocket command and the errors it was computed from."""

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


class Navigator:
    """Estimator + controller for one vehicle.

    Args:
        path: the reference path.
        method: a ``Method`` or a registered name (default ``proposed``).
        vehicle, limits: chassis parameters and command limits.
        speed: cruise speed [m/s].
        max_step: longest single prediction step [s]; longer gaps are split.
        late_tolerance: a GNSS epoch up to this much older than the filter time [s] is
            applied at the filter time (receiver latency); older ones are out of order.
        max_gap: a forward jump of the time stamps longer than this [s] is not dead-reckoned:
            the estimate is dropped (counted as ``time_jump``) and the vehicle stops until the
            next fix.
    """

    def __init__(
        self,
        path: Path,
        method: Method | str = "proposed",
        vehicle: TrackedVehicleParams | None = None,
        limits: CommandLimits | None = None,
        speed: float = 1.0,
        max_step: float = 0.05,
        late_tolerance: float = 0.1,
        max_gap: float = 2.0,
        integrity: ig.IntegrityParams | None = None,
    ) -> None:
        self.path = path
        self.method = METHODS[method] if isinstance(method, str) else method
        self.vehicle = vehicle or TrackedVehicleParams()
        self.limits = limits or CommandLimits()
        self.speed = float(speed)
        self.max_step = float(max_step)
        self.estimator = PoseEstimator(self.method.estimator, self.vehicle, max_step)
        self.counters = Counters()
        self._state = None
        self._t: float | None = None
        self._u = np.zeros((1, 2))
        self._omega_prev = np.zeros(1)
        self._s = np.zeros(1)
        self._t_cmd: float | None = None
        self._t_gnss = -np.inf
        self._t_enc = -np.inf
        self.late_tolerance = float(late_tolerance)
        self.integrity = integrity or ig.IntegrityParams()
        self._integ = ig.init_integrity(1)
        self._fix_used = False
        self.max_gap = float(max_gap)
        self._u_cmd = np.zeros((1, 2))  # last sprocket command (for the encoder check)
        self._drive = np.zeros((1, 2))  # drive model's sprocket speeds

    # --- inputs -------------------------------------------------------------------------
    def _advance(self, t: float) -> bool:
        """Predict to time t; False (and counted) if t is not after the last input."""
        if not np.isfinite(t):
            self.counters.non_finite += 1
            return False
        if self._t is not None:
            if t < self._t:
                self.counters.out_of_order += 1
                return False
            dt = t - self._t
            if self._state is not None and dt > self.max_gap:
                self._state = None  # do not dead-reckon across a long jump: re-initialise
                self.counters.extra["time_jump"] = self.counters.extra.get("time_jump", 0) + 1
                dt = 0.0
            if self._state is not None and dt > 0:
                n = int(np.ceil(dt / self.max_step))
                for _ in range(n):
                    self._state = self.estimator.predict(self._state, self._u, dt / n)
        self._t = t
        return True

    def add_encoders(self, t: float, omega_left: float, omega_right: float) -> bool:
        """Sprocket speeds [rad/s] measured at t [s]; used as the input from t on."""
        if np.isfinite(t) and t <= self._t_enc:
            self._count_stale(t, self._t_enc)
            return False
        if not self._advance(t):
            return False
        u = np.array([[omega_left, omega_right]], dtype=float)
        if not np.all(np.isfinite(u)):
            self.counters.non_finite += 1
            return False
        tol = self.method.estimator.encoder_tolerance
        if tol is not None and np.isfinite(self._t_enc):
            h = t - self._t_enc
            n = min(100, max(1, round(h / 0.01)))
            mean, self._drive = enc.expected_speeds(self._drive, self._u_cmd, h, n, self.vehicle)
            checked, bad = enc.check_speeds(u, mean, tol)
            # one side off the drive model: a sensor fault. Both off: the drive is not
            # following the commands (e-stop, manual driving, stall): trust the encoders.
            if bad.any() and not bad.all():
                u = checked
                ex = self.counters.extra
                ex["implausible_encoder"] = ex.get("implausible_encoder", 0) + 1
        self._u = u
        self._t_enc = t
        return True

    def _count_stale(self, t: float, last: float) -> None:
        if t == last:
            self.counters.duplicate += 1
        else:
            self.counters.out_of_order += 1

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
        per-axis accuracy [m] and heading accuracy [rad] as the receiver reports them."""
        if np.isfinite(t) and t <= self._t_gnss:
            self._count_stale(t, self._t_gnss)
            return False
        if self._t is not None and np.isfinite(t) and self._t - self.late_tolerance <= t < self._t:
            t = self._t  # slightly late epoch: applied now
        if not self._advance(t):
            return False
        self._t_gnss = t
        z = np.array([[x, y, heading]], dtype=float)
        pos_ok = np.all(np.isfinite(z[0, :2]))
        if int(fix) > 0 and not pos_ok:
            self.counters.non_finite += 1
        if self._state is None:
            if not (pos_ok and int(fix) > 0):
                return False
            th = heading if np.isfinite(heading) else self.path.project(x, y, 0.0).heading_p
            self._state = self.estimator.init(
                np.array([[x, y, float(th)]]), np.array([int(fix)]), np.array([h_acc], float)
            )
            self._s = np.atleast_1d(self.path.project(x, y, th).s)
            return True
        batch = GnssBatch(
            z,
            np.array([int(fix)]),
            np.array([h_acc], float),
            np.array([heading_acc], float),
            np.ones(1, dtype=bool),
        )
        self._state, cnt = self.estimator.update(self._state, batch)
        self._fix_used = bool(
            batch.position_present()[0] and not cnt.rejected_position[0] and not cnt.invalid[0]
        )
        self.counters.gated_position += int(cnt.rejected_position[0])
        self.counters.gated_heading += int(cnt.rejected_heading[0])
        return not (cnt.rejected_position[0] or cnt.invalid[0])

    # --- outputs ------------------------------------------------------------------------
    def estimate(self) -> Estimate | None:
        """The fused estimate at the last input time (None before the first fix)."""
        if self._state is None:
            return None
        x, P = self.estimator.fused(self._state)
        slip = self.estimator.slip(self._state, self._u)
        return Estimate(
            float(self._t),
            x[0].copy(),
            P[0].copy(),
            self.estimator.model_names,
            self._state.mu[0].copy(),
            slip[0].copy(),
        )

    def command(self, t: float) -> Command:
        """Sprocket command at time t [s] (predicts the estimate forward to t)."""
        nan = float("nan")
        if self._state is None or not np.isfinite(t):
            return Command(t, 0.0, 0.0, 0.0, 0.0, nan, nan, nan, "stop", "no fix yet")
        if t > self._t:
            self._advance(t)  # a command for an earlier time uses the current estimate
        dt = self.max_step if self._t_cmd is None else max(t - self._t_cmd, 1e-3)
        self._t_cmd = t
        x, P = self.estimator.fused(self._state)
        pr = self.path.project(x[:, 0], x[:, 1], x[:, 2], s_guess=self._s)
        self._s = pr.s
        if pr.s[0] >= self.path.length - 0.05:
            self._omega_prev = np.zeros(1)
            self._u_cmd = np.zeros((1, 2))
            return Command(
                t,
                0.0,
                0.0,
                0.0,
                0.0,
                float(pr.e_y[0]),
                float(pr.e_theta[0]),
                float(pr.s[0]),
                "stop",
                "end of path",
            )
        sig = lateral_std(P, pr.heading_p)
        self._integ = ig.integrity_step(
            self._integ, t, sig, np.array([self._fix_used]), pr.e_y, pr.e_theta, self.integrity
        )
        self._fix_used = False
        status = int(self._integ.status[0])
        reason = ", ".join(
            name for bit, name in ig.REASON_NAMES.items() if int(self._integ.reason[0]) & bit
        )
        v = np.array([self.speed]) * ig.speed_factor(self._integ.status, self.integrity)
        if self.method.curvature_speed:
            v = curvature_speed_limit(v, self.path, pr.s, self.limits.max_yaw_rate)
        m, veh = self.method, self.vehicle
        inp = ControlInput(
            x,
            pr,
            self.path,
            v,
            sig,
            self._omega_prev,
            dt,
            veh,
            self.limits,
        )
        w = limit_yaw_rate(
            yaw_rate_command(m.controller, m.gains, inp), self._omega_prev, dt, self.limits
        )
        self._omega_prev = w
        slip = self.estimator.slip(self._state, self._u) if m.slip_compensation else None
        u = sprocket_speeds(v, w, veh, slip, self.limits)[0]
        u = np.where(np.isfinite(u), u, 0.0)
        self._u_cmd = u[None, :].copy()
        return Command(
            t,
            float(u[0]),
            float(u[1]),
            float(v[0]),
            float(w[0]),
            float(pr.e_y[0]),
            float(pr.e_theta[0]),
            float(pr.s[0]),
            ig.STATUS_NAMES[status],
            reason,
        )
