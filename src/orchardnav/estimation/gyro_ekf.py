"""The slip-bias EKF with a z-axis rate gyro (method ``proposed+imu``), numpy only.

State (N, 10): [x, y, θ, i_l, i_r, α, b_x, b_y, b_g, d] — the state of
:mod:`orchardnav.estimation.augmented` (pose, slip, GNSS bias) plus the gyro's bias b_g
[rad/s] (a random walk) and an unmodelled yaw rate d [rad/s] (weeds, ruts, clods: a
first-order Gauss-Markov process that the heading integrates, θ⁺ = θ + T (ω(u, i) + d)).
The gyro reading of the interval that ended at t (``update_gyro``) is

    ω_g = r (ω_r (1 − i_r) − ω_l (1 − i_l)) / B + d + b_g + v,   v ~ N(0, N_d² / Δt)

with u = (ω_l, ω_r) the encoder reading of the same interval (the held input): it
observes the *differential* slip directly (the GNSS heading only through its integral),
the disturbance d (time constant 0.5 s) and the bias (a slow random walk); they are
separated by their time scales and by the speed (the slip term scales with ω, the bias
does not). The Jacobian is analytic (tests/test_gyro.py checks it against central
differences). Chi-square gating on one degree of freedom with the GNSS blocks' gate
probability; after ``reacquire_after`` consecutive rejections the reading is accepted
with the smallest rank-one inflation of P along H that makes the innovation a 1σ event.

Without gyro readings the filter is the slip-bias EKF with two more states (b_g stays at
its prior, d is a zero-mean process the GNSS heading sees). docs/estimation.md,
"proposed+imu".
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from orchardnav._types import Array, BoolArray
from orchardnav.estimation import augmented as aug
from orchardnav.estimation import kalman
from orchardnav.estimation import slip_state as ss
from orchardnav.estimation.gating import chi2_threshold
from orchardnav.estimation.tracked import UpdateCounts
from orchardnav.geometry.angles import wrap_angle
from orchardnav.sensors.gyro import GyroParams
from orchardnav.sensors.measurements import GnssBatch
from orchardnav.vehicle.params import TrackedVehicleParams

I_G = aug.N_STATE  # 8: gyro bias
I_D = aug.N_STATE + 1  # 9: unmodelled yaw rate
N_STATE = aug.N_STATE + 2  # 10


@dataclass(frozen=True)
class GyroModel:
    """What the filter assumes about the gyro and the unmodelled yaw rate.

    Attributes:
        gyro: the gyro's error model (its datasheet values; ``sensors.gyro``).
        noise_scale: the reading's white noise std is ``noise_scale`` x the datasheet's
            N_d / sqrt(Δt) (tunable: it also stands for what the model misses).
        walk_scale: the bias random walk is ``walk_scale`` x the datasheet's K.
        sigma_d: stationary std of the unmodelled yaw rate d [rad/s].
        tau_d: its correlation time [s].
    """

    gyro: GyroParams = field(default_factory=GyroParams)
    noise_scale: float = 1.0
    walk_scale: float = 1.0
    sigma_d: float = 0.01
    tau_d: float = 0.5

    def __post_init__(self) -> None:
        for name in ("noise_scale", "walk_scale", "sigma_d", "tau_d"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"GyroModel.{name} must be > 0")

    def sigma(self, dt: Array) -> Array:
        """Std [rad/s] of one reading averaged over dt (N,) [s]."""
        return self.noise_scale * self.gyro.noise_density / np.sqrt(dt)


@dataclass(frozen=True)
class SlipBiasGyroConfig(aug.SlipBiasConfig):
    """:class:`~orchardnav.estimation.augmented.SlipBiasConfig` plus the gyro model."""

    imu: GyroModel = field(default_factory=GyroModel)


class GyroState(NamedTuple):
    """State of N filters (the slip-bias EKF's fields, 10 states, one more counter)."""

    x: Array  # (N, 10)
    P: Array  # (N, 10, 10)
    reject_run: NDArray[np.int64]  # (N, 2) consecutive gated-out GNSS epochs
    last_fix: NDArray[np.int64]  # (N,)
    regime: NDArray[np.int64]  # (N,)
    gyro_run: NDArray[np.int64]  # (N,) consecutive gated-out gyro readings


def gyro_prediction(x: Array, u: Array, r: float, B: float) -> tuple[Array, Array]:
    """Predicted reading h (N,) [rad/s] and its Jacobian H (N, 10) for states x (N, 10)
    and encoder readings u (N, 2) [rad/s]."""
    wl, wr = u[:, 0], u[:, 1]
    il, ir = x[:, ss.I_L], x[:, ss.I_R]
    h = r * (wr * (1.0 - ir) - wl * (1.0 - il)) / B + x[:, I_D] + x[:, I_G]
    H = np.zeros((x.shape[0], N_STATE))
    H[:, ss.I_L] = r * wl / B
    H[:, ss.I_R] = -r * wr / B
    H[:, I_G] = 1.0
    H[:, I_D] = 1.0
    return h, H


class SlipBiasGyroEstimator:
    """Batched EKF on the 10-state vector; pure in use (every method returns a new state).

    The GNSS update is the slip-bias EKF's (``augmented.SlipBiasEstimator.update``, on
    the first 8 states' view with the gyro states' cross-covariances carried along)."""

    def __init__(self, config: SlipBiasGyroConfig, vehicle: TrackedVehicleParams) -> None:
        self.config = config
        self.vehicle = vehicle
        self._base = aug.SlipBiasEstimator(config, vehicle)
        g = config.gate_prob
        self._gate = None if g is None else chi2_threshold(g, 1)

    @property
    def model_names(self) -> list[str]:
        return ["slip-bias-gyro"]

    @property
    def n_models(self) -> int:
        return 1

    def mode_probabilities(self, state: GyroState) -> Array:
        return np.ones((state.x.shape[0], 1))

    def take(self, state: GyroState, idx: NDArray[np.intp]) -> GyroState:
        return aug.take_rows(state, idx)

    def put(self, state: GyroState, idx: NDArray[np.intp], part: GyroState) -> GyroState:
        return aug.put_rows(state, idx, part)

    def init(self, x0: Array, fix: Array | None = None, h_acc: Array | None = None) -> GyroState:
        """The slip-bias EKF's start; b_g at 0 with the turn-on bias's variance, d at 0
        with its stationary variance."""
        b = self._base.init(x0, fix, h_acc)
        n = b.x.shape[0]
        m = self.config.imu
        x = np.zeros((n, N_STATE))
        x[:, : aug.N_STATE] = b.x
        P = np.zeros((n, N_STATE, N_STATE))
        P[:, : aug.N_STATE, : aug.N_STATE] = b.P
        P[:, I_G, I_G] = max(m.gyro.initial_bias, 1e-6) ** 2
        P[:, I_D, I_D] = m.sigma_d**2
        return GyroState(x, P, b.reject_run, b.last_fix, b.regime, np.zeros(n, np.int64))

    def transition(self, state: GyroState, u: Array, dt: float) -> tuple[Array, Array, Array]:
        """Predicted state (N, 10), F and Q (N, 10, 10) over dt [s] with inputs u (N, 2)."""
        m = self.config.imu
        k = aug.N_STATE
        base = aug.SlipBiasState(
            state.x[:, :k], state.P[:, :k, :k], state.reject_run, state.last_fix, state.regime
        )
        xp8, F8, Q8 = self._base.transition(base, u, dt)
        n = state.x.shape[0]
        phi_d = np.exp(-dt / m.tau_d)
        xp = np.empty((n, N_STATE))
        xp[:, : aug.N_STATE] = xp8
        xp[:, 2] = wrap_angle(xp8[:, 2] + dt * state.x[:, I_D])
        xp[:, I_G] = state.x[:, I_G]
        xp[:, I_D] = phi_d * state.x[:, I_D]
        F = np.zeros((n, N_STATE, N_STATE))
        F[:, : aug.N_STATE, : aug.N_STATE] = F8
        F[:, 2, I_D] = dt
        F[:, I_G, I_G] = 1.0
        F[:, I_D, I_D] = phi_d
        Q = np.zeros((n, N_STATE, N_STATE))
        Q[:, : aug.N_STATE, : aug.N_STATE] = Q8
        Q[:, I_G, I_G] = (m.walk_scale * m.gyro.bias_walk) ** 2 * dt
        Q[:, I_D, I_D] = m.sigma_d**2 * (1.0 - phi_d * phi_d)
        return xp, F, Q

    def predict(self, state: GyroState, u: Array, dt: float) -> GyroState:
        """Propagate by dt [s] with the measured sprocket speeds u (N, 2) [rad/s]."""
        u = np.where(np.isfinite(u), u, 0.0)
        xp, F, Q = self.transition(state, u, float(dt))
        return state._replace(x=xp, P=kalman.predict_covariance(state.P, F, Q))

    def update(self, state: GyroState, batch: GnssBatch) -> tuple[GyroState, UpdateCounts]:
        """GNSS update: the slip-bias EKF's, on the full state (the gyro states follow
        through their cross-covariances)."""
        return _gnss_update(self._base, state, batch)

    def update_gyro(
        self, state: GyroState, rate: Array, u: Array, dt: Array, mask: BoolArray
    ) -> tuple[GyroState, BoolArray]:
        """Fuse gyro readings ``rate`` (N,) [rad/s] averaged over dt (N,) [s] with the held
        encoder readings u (N, 2) for the filters in ``mask`` (finite readings only).
        Returns the new state and the readings the gate rejected (N,)."""
        cfg, veh = self.config, self.vehicle
        n = state.x.shape[0]
        mask = np.asarray(mask, bool) & np.isfinite(rate)
        rej = np.zeros(n, dtype=bool)
        if not mask.any():
            return state, rej
        u = np.where(np.isfinite(u), u, 0.0)
        h, H = gyro_prediction(state.x, u, veh.sprocket_radius, veh.track_gauge)
        nu = np.where(mask, rate - h, 0.0)
        R = cfg.imu.sigma(np.asarray(dt, float)) ** 2
        P = state.P
        PHt = (P @ H[:, :, None])[:, :, 0]  # (N, 10)
        S = np.einsum("ni,ni->n", H, PHt) + R
        run = state.gyro_run
        use = mask.copy()
        if self._gate is not None:
            rej = mask & (nu * nu / S > self._gate)
            run = np.where(rej, run + 1, np.where(mask, 0, run))
            if cfg.reacquire_after is not None:
                re = rej & (run > cfg.reacquire_after)
                if re.any():  # persistent: accept, P inflated along H (module docstring)
                    hh = np.einsum("ni,ni->n", H, H)
                    add = (nu * nu / (hh * hh))[:, None, None] * (H[:, :, None] * H[:, None, :])
                    P = P + np.where(re[:, None, None], add, 0.0)
                    PHt = (P @ H[:, :, None])[:, :, 0]
                    S = np.einsum("ni,ni->n", H, PHt) + R
                    rej = rej & ~re
                    run = np.where(re, 0, run)
            use = mask & ~rej
        K = PHt / S[:, None]  # (N, 10)
        x_new = state.x + K * nu[:, None]
        x_new[:, 2] = wrap_angle(x_new[:, 2])
        IKH = np.eye(N_STATE)[None] - K[:, :, None] * H[:, None, :]
        KRK = R[:, None, None] * (K[:, :, None] * K[:, None, :])
        P_new = kalman.symmetrize(IKH @ P @ np.swapaxes(IKH, -1, -2) + KRK)
        x_new = ss.clamp_slip(x_new, cfg.slip)
        x_out = np.where(use[:, None], x_new, state.x)
        P_out = np.where(use[:, None, None], P_new, state.P)
        return state._replace(x=x_out, P=P_out, gyro_run=run), rej

    def fused(self, state: GyroState) -> tuple[Array, Array]:
        """Pose (N, 3) and its covariance (N, 3, 3)."""
        return state.x[:, :3], state.P[:, :3, :3]

    def slip(self, state: GyroState, u: Array) -> Array:
        """The estimated slip [i_l, i_r, alpha] (N, 3)."""
        return state.x[:, 3:6].copy()

    def bias(self, state: GyroState) -> Array:
        """The estimated GNSS bias (N, 2) [m]."""
        return state.x[:, aug.I_BIAS : aug.I_BIAS + 2].copy()

    def gyro_bias(self, state: GyroState) -> Array:
        """The estimated gyro bias (N,) [rad/s]."""
        return state.x[:, I_G].copy()


def _gnss_update(
    base: aug.SlipBiasEstimator, state: GyroState, batch: GnssBatch
) -> tuple[GyroState, UpdateCounts]:
    """The slip-bias EKF's GNSS update run on the 10-state vector (its H has zero gyro
    columns, so the gyro states follow through their cross-covariances)."""
    s8 = aug.SlipBiasState(state.x, state.P, state.reject_run, state.last_fix, state.regime)
    new, cnt = base.update(s8, batch)
    return GyroState(new.x, new.P, new.reject_run, new.last_fix, new.regime, state.gyro_run), cnt


__all__ = [
    "I_D",
    "I_G",
    "N_STATE",
    "GyroModel",
    "GyroState",
    "SlipBiasGyroConfig",
    "SlipBiasGyroEstimator",
    "gyro_prediction",
]
