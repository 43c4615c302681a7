"""Tracked-vehicle motion models (slip hypotheses) and the pose estimators built on the IMM core.

The baseline EKF is the same machinery with one model, nominal slip, fixed
measurement noise and no gating; the IMM-EKF has r >= 3 slip hypotheses,
fix-type-aware noise and chi-square gating. See docs/estimation.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from orchardnav._types import Array
from orchardnav.estimation.gating import chi2_threshold, gate
from orchardnav.estimation.imm import IMM, IMMState, LinearMeasurement, MarkovRates, combine
from orchardnav.estimation.kalman import innovation
from orchardnav.estimation.ordered import matmul, weighted
from orchardnav.geometry.angles import wrap_angle
from orchardnav.sensors.fix import FixType
from orchardnav.sensors.measurements import GnssBatch
from orchardnav.vehicle import kinematics
from orchardnav.vehicle.params import TrackedVehicleParams

ANGLE_MASK = np.array([False, False, True])


@dataclass(frozen=True)
class SlipHypothesis:
    """One motion model: a slip hypothesis and its process noise.

    Slip of the model given the sprocket input (nominal yaw rate w_n = r (w_r - w_l) / B,
    nominal speed v_n, nominal curvature k_n = w_n / max(|v_n|, 0.1 m/s)):

        i_l,r = slip -/+ (1 - slip) (1 - steer_efficiency) B k_n / 2  -/+ turn_slip * w_n,
        alpha = -turn_slip_angle * v_n * w_n.

    ``steer_efficiency`` chi is the kinematic skid-steer hypothesis (instantaneous centres
    of rotation of the tracks outside the track lines, Martinez et al. 2005): the chassis
    turns at chi times the nominal yaw rate, at any speed, which is what those slips give
    (an effective gauge B / chi, which a calibration circle measures). ``turn_slip`` (a
    differential slip per rad/s) and ``turn_slip_angle`` are kept for user-defined models;
    the default models do not use them (docs/estimation.md).

    Attributes:
        name: label used in outputs.
        slip: longitudinal slip ratio of both tracks [-].
        steer_efficiency: yaw rate / nominal yaw rate in a turn [-] (1: no skid loss).
        turn_slip: differential slip per unit nominal yaw rate [s/rad].
        turn_slip_angle: slip angle per unit lateral acceleration v*w [s^2/m].
        sigma_u: sprocket-speed noise std [rad/s] (input noise).
        q_add: additive position/yaw noise densities [m^2/s, m^2/s, rad^2/s].
    """

    name: str
    slip: float = 0.03
    steer_efficiency: float = 1.0
    turn_slip: float = 0.0
    turn_slip_angle: float = 0.0
    sigma_u: float = 0.15
    q_add: tuple[float, float, float] = (2e-4, 2e-4, 1e-4)


#: The default bank, from what a user can know about a tracked vehicle (docs/estimation.md,
#: "Where the hypotheses come from"), never from the simulated world's model or values:
#: firm ground slip 0.02-0.05 and wet or loose ground 0.10-0.20 (field ranges of tracked
#: vehicles, specification §3) give the middles 0.03 and 0.15; a skid-steer turn loses yaw
#: rate, steering efficiency 0.8 (an effective gauge B / 0.8, as a calibration circle
#: measures it). Process noise: benchmarks/tune_gains.py stage 2 (0.3 x the initial
#: guesses sigma_u 0.1/0.3/0.3 rad/s and q_add 1e-4.../4e-4...).
DEFAULT_HYPOTHESES: tuple[SlipHypothesis, ...] = (
    SlipHypothesis("firm", slip=0.03, sigma_u=0.03, q_add=(3e-5, 3e-5, 1.5e-5)),
    SlipHypothesis("soft", slip=0.15, sigma_u=0.09, q_add=(1.2e-4, 1.2e-4, 6e-5)),
    SlipHypothesis(
        "turn-skid",
        slip=0.03,
        steer_efficiency=0.8,
        sigma_u=0.09,
        q_add=(1.2e-4, 1.2e-4, 1.2e-4),
    ),
)


class TrackedModelBank:
    """r tracked-vehicle models, predicted together on (N, r, 3) states."""

    def __init__(self, hypotheses: tuple[SlipHypothesis, ...], vehicle: TrackedVehicleParams):
        self.hypotheses = hypotheses
        self.vehicle = vehicle
        self.n_models = len(hypotheses)
        self._slip = np.array([h.slip for h in hypotheses])
        self._turn = np.array([h.turn_slip for h in hypotheses])
        self._skid = np.array([(1.0 - h.slip) * (1.0 - h.steer_efficiency) for h in hypotheses])
        self._turn_a = np.array([h.turn_slip_angle for h in hypotheses])
        self._sigma_u = np.array([[h.sigma_u, h.sigma_u] for h in hypotheses])  # (r, 2)
        self._q_add = np.array([h.q_add for h in hypotheses])  # (r, 3)

    def eta(self, u: Array) -> Array:
        """Slip of every model for inputs u (N, 2): (N, r, 3)."""
        r, B = self.vehicle.sprocket_radius, self.vehicle.track_gauge
        wn = r * (u[:, 1] - u[:, 0]) / B  # (N,)
        vn = 0.5 * r * (u[:, 0] + u[:, 1])
        half = np.clip(0.5 * B * wn / np.maximum(np.abs(vn), 0.1), -1.0, 1.0)  # B k_n / 2
        diff = self._skid * half[:, None] + self._turn * wn[:, None]  # (N, r)
        eta = np.empty((u.shape[0], self.n_models, 3))
        eta[..., 0] = self._slip - diff
        eta[..., 1] = self._slip + diff
        eta[..., 2] = -self._turn_a * (vn * wn)[:, None]
        return eta

    def predict_all(self, x: Array, u: Array, dt: float) -> tuple[Array, Array, Array]:
        r, B = self.vehicle.sprocket_radius, self.vehicle.track_gauge
        eta = self.eta(u)
        uu = u[:, None, :]
        xp, F, G = kinematics.step_with_jacobians(x, uu, eta, dt, r, B)
        Q = matmul(G * self._sigma_u[None, :, None, :] ** 2, np.swapaxes(G, -1, -2))
        Q = Q + self._q_add[None, :, :, None] * np.eye(3) * dt
        return xp, F, Q


@dataclass(frozen=True)
class GnssNoise:
    """How the estimator sets GNSS measurement noise.

    ``fix_aware`` False: fixed sigmas (the paper's baseline). True: per-axis position
    sigma = max(reported accuracy * inflation[fix], floor[fix]), heading sigma =
    max(reported heading accuracy, heading floor[fix]). Lists are indexed by FixType.
    """

    fix_aware: bool = True
    sigma_pos: float = 0.02  # [m] used when not fix_aware
    sigma_heading: float = 0.005  # [rad] used when not fix_aware
    floor_pos: tuple[float, ...] = (np.inf, 1.5, 0.4, 0.10, 0.01)
    inflation: tuple[float, ...] = (1.0, 3.0, 3.0, 3.0, 1.0)
    floor_heading: tuple[float, ...] = (np.inf, 0.05, 0.02, 0.01, 0.0035)

    def sigmas(self, batch: GnssBatch) -> tuple[Array, Array]:
        """Per-vehicle position and heading sigmas [m], [rad]."""
        n = batch.fix.shape[0]
        if not self.fix_aware:
            return np.full(n, self.sigma_pos), np.full(n, self.sigma_heading)
        fix = np.clip(batch.fix, 0, 4)
        floor = np.asarray(self.floor_pos)[fix]
        infl = np.asarray(self.inflation)[fix]
        rep = np.where(np.isfinite(batch.h_acc), batch.h_acc, 0.0)
        sp = np.maximum(rep * infl, floor)
        hfl = np.asarray(self.floor_heading)[fix]
        hrep = np.where(np.isfinite(batch.heading_acc), batch.heading_acc, 0.0)
        sh = np.maximum(hrep, hfl)
        return sp, sh


@dataclass(frozen=True)
class EstimatorConfig:
    """Everything that defines a pose estimator.

    Attributes:
        hypotheses: the motion models (one model = plain EKF).
        sojourn_s: mean dwell time of each model [s] (sets the transition matrix).
        noise: GNSS measurement-noise policy.
        gate_prob: chi-square gate probability, or None for no gating.
        mu_floor: lower bound of every mode probability.
        init_sigma: initial std of (x, y, theta) [m, m, rad].
        reacquire_after: after this many consecutive gated-out epochs of a block, accept
            the measurement again with the covariance inflated by the innovation (a
            persistent offset, e.g. after a long outage, is re-acquired, not rejected
            forever); None disables it.
        inflate_on_fix_upgrade: when the fix type improves (e.g. float -> fixed), add the
            old fix's position variance to P: the estimate was built on biased fixes.
        encoder_tolerance: a sprocket-speed reading further than this [rad/s] from the drive
            model's response to the commands is a sensor fault and is replaced by the model
            (the caller checks, see ``sensors.encoders.check_speeds``); None: no check.
    """

    hypotheses: tuple[SlipHypothesis, ...] = DEFAULT_HYPOTHESES
    sojourn_s: tuple[float, ...] = (20.0, 10.0, 5.0)
    noise: GnssNoise = field(default_factory=GnssNoise)
    gate_prob: float | None = 0.9995
    mu_floor: float = 1e-4
    init_sigma: tuple[float, float, float] = (0.05, 0.05, 0.02)
    reacquire_after: int | None = 10
    inflate_on_fix_upgrade: bool = True
    encoder_tolerance: float | None = 1.5


def lateral_std(P: Array, heading: Array) -> Array:
    """Std [m] of the position estimate across a path of direction ``heading`` (N,):
    sqrt(n^T P_xy n) with n the path's left normal; P (N, >=2, >=2)."""
    nx, ny = -np.sin(heading), np.cos(heading)
    var = nx * nx * P[:, 0, 0] + 2 * nx * ny * P[:, 0, 1] + ny * ny * P[:, 1, 1]
    return np.sqrt(np.maximum(var, 0.0))


def transition_from_sojourn(sojourn_s: tuple[float, ...], dt: float) -> Array:
    """Row-stochastic Pi[i, j] = P(i -> j) over dt [s] of the Markov chain with mean dwell
    times ``sojourn_s`` [s], leaving each mode evenly (:class:`MarkovRates`)."""
    return MarkovRates(sojourn_s).matrix(dt)


class EstimatorState(NamedTuple):
    """State of N estimators: the IMM posteriors plus gating bookkeeping."""

    imm: IMMState
    reject_run: NDArray[np.int64]  # (N, 2) consecutive gated-out epochs (position, heading)
    last_fix: NDArray[np.int64]  # (N,) fix type of the last position used

    @property
    def mu(self) -> Array:
        return self.imm.mu


class UpdateCounts(NamedTuple):
    """Measurements rejected in one update, per vehicle."""

    rejected_position: NDArray[np.bool_]  # failed the chi-square gate
    rejected_heading: NDArray[np.bool_]
    invalid: NDArray[np.bool_]  # NaN/inf values dropped
    nis: Array  # NIS of the fused prediction (NaN when nothing was used)
    dof: Array  # components used


class PoseEstimator:
    """Batched tracked-vehicle pose estimator (EKF when one hypothesis, IMM-EKF otherwise).

    Pure in use: every method takes a state and returns a new one.
    """

    def __init__(self, config: EstimatorConfig, vehicle: TrackedVehicleParams):
        if len(config.sojourn_s) != len(config.hypotheses):
            raise ValueError("sojourn_s needs one entry per hypothesis")
        self.config = config
        self.vehicle = vehicle
        self.bank = TrackedModelBank(config.hypotheses, vehicle)
        # the transition matrix is formed for each prediction interval from the dwell times
        self.rates = MarkovRates(config.sojourn_s)
        self.imm = IMM(self.bank, self.rates.matrix, ANGLE_MASK, config.mu_floor)
        self.meas = LinearMeasurement(np.eye(3), ANGLE_MASK)
        g = config.gate_prob
        self._gate = None if g is None else (chi2_threshold(g, 2), chi2_threshold(g, 1))

    @property
    def model_names(self) -> list[str]:
        return [h.name for h in self.config.hypotheses]

    @property
    def n_models(self) -> int:
        """Number of motion models (hypotheses)."""
        return self.imm.n_models

    def mode_probabilities(self, state: EstimatorState) -> Array:
        """Mode probabilities (N, r)."""
        return state.imm.mu

    def take(self, state: EstimatorState, idx: NDArray[np.intp]) -> EstimatorState:
        """The state of the vehicles ``idx``."""
        imm = state.imm
        return EstimatorState(
            imm._replace(x=imm.x[idx], P=imm.P[idx], mu=imm.mu[idx]),
            state.reject_run[idx],
            state.last_fix[idx],
        )

    def put(
        self, state: EstimatorState, idx: NDArray[np.intp], part: EstimatorState
    ) -> EstimatorState:
        """``state`` with the vehicles ``idx`` replaced by ``part``."""
        imm, pi = state.imm, part.imm
        x, P, mu = imm.x.copy(), imm.P.copy(), imm.mu.copy()
        x[idx], P[idx], mu[idx] = pi.x, pi.P, pi.mu
        run, last = state.reject_run.copy(), state.last_fix.copy()
        run[idx], last[idx] = part.reject_run, part.last_fix
        return EstimatorState(imm._replace(x=x, P=P, mu=mu), run, last)

    def init(
        self, x0: Array, fix: Array | None = None, h_acc: Array | None = None
    ) -> EstimatorState:
        """Start N filters at poses x0 (N, 3) with the configured initial covariance,
        widened to the first fix's accuracy (per-axis sigma [m], by the noise policy)
        when ``fix`` and ``h_acc`` are given."""
        x0 = np.asarray(x0, dtype=float).copy()
        x0[:, 2] = wrap_angle(x0[:, 2])
        n = x0.shape[0]
        sig = np.broadcast_to(np.asarray(self.config.init_sigma, dtype=float), (n, 3)).copy()
        if fix is not None and h_acc is not None:
            b = GnssBatch(
                x0,
                np.asarray(fix),
                np.asarray(h_acc, float),
                np.full(n, np.nan),
                np.ones(n, dtype=bool),
            )
            sp, _ = GnssNoise(fix_aware=True).sigmas(b)
            sp = np.where(np.isfinite(sp), sp, sig[:, 0])
            sig[:, 0] = np.maximum(sig[:, 0], sp)
            sig[:, 1] = np.maximum(sig[:, 1], sp)
        P0 = np.zeros((n, 3, 3))
        P0[:, [0, 1, 2], [0, 1, 2]] = sig**2
        last = np.full(n, FixType.RTK_FIXED.value) if fix is None else np.asarray(fix).copy()
        return EstimatorState(self.imm.init(x0, P0), np.zeros((n, 2), dtype=np.int64), last)

    def predict(self, state: EstimatorState, u: Array, dt: float) -> EstimatorState:
        """Propagate with measured sprocket speeds u (N, 2) [rad/s] over dt [s]."""
        u = np.where(np.isfinite(u), u, 0.0)
        return state._replace(imm=self.imm.predict(state.imm, u, dt))

    def update(
        self, state: EstimatorState, batch: GnssBatch
    ) -> tuple[EstimatorState, UpdateCounts]:
        """GNSS update: partial where position or heading is missing, gated, fix-aware noise."""
        cfg = self.config
        imm = state.imm
        z = batch.z
        finite = np.isfinite(z)
        pos = batch.position_present() & finite[:, 0] & finite[:, 1]
        head = batch.heading_present()
        invalid = batch.arrived & (batch.fix > 0) & ~(finite[:, 0] & finite[:, 1])
        mask = np.stack([pos, pos, head], axis=-1)
        zc = np.where(finite, z, 0.0)
        sp, sh = self.config.noise.sigmas(batch)
        sp = np.where(np.isfinite(sp), sp, 1.0)
        sh = np.where(np.isfinite(sh), sh, 1.0)
        n = z.shape[0]
        R = np.zeros((n, 3, 3))
        R[:, 0, 0] = R[:, 1, 1] = sp**2
        R[:, 2, 2] = sh**2
        last_fix = state.last_fix
        P = imm.P
        if cfg.inflate_on_fix_upgrade and cfg.noise.fix_aware:
            upgrade = pos & (batch.fix > last_fix) & (last_fix < FixType.RTK_FIXED)
            if np.any(upgrade):
                old = np.asarray(cfg.noise.floor_pos)[np.clip(last_fix, 1, 4)]
                add = np.where(upgrade, old**2, 0.0)
                P = P.copy()
                P[:, :, 0, 0] += add[:, None]
                P[:, :, 1, 1] += add[:, None]
        rej_p = np.zeros(n, dtype=bool)
        rej_h = np.zeros(n, dtype=bool)
        run = state.reject_run
        if self._gate is not None:
            nu = innovation(zc[:, None, :], imm.x, ANGLE_MASK)  # (N, r, 3); H = I
            S = P + R[:, None]
            gated, rej = gate(nu, S, mask, ([0, 1], [2]), self._gate, ordered=True)
            run = np.where(rej, run + 1, np.where(mask[:, [0, 2]], 0, run))
            if cfg.reacquire_after is not None:
                # persistent rejection: accept again, covariance inflated by the innovation
                re = rej & (run > cfg.reacquire_after)
                if np.any(re):
                    d = weighted(imm.mu, nu)  # fused innovation
                    P = P.copy()
                    dp = np.where(re[:, 0, None, None], d[:, :2, None] * d[:, None, :2], 0.0)
                    P[:, :, :2, :2] += dp[:, None]
                    P[:, :, 2, 2] += np.where(re[:, 1], d[:, 2] ** 2, 0.0)[:, None]
                    rej = rej & ~re
                    run = np.where(re, 0, run)
                    gated = gated | (np.stack([re[:, 0], re[:, 0], re[:, 1]], axis=-1) & mask)
            mask = gated
            rej_p, rej_h = rej[:, 0], rej[:, 1]
        new, info = self.imm.update(imm._replace(P=P), zc, R, self.meas, mask)
        used_pos = mask[:, 0]
        last_fix = np.where(used_pos, batch.fix, last_fix)
        return (
            EstimatorState(new, run, last_fix),
            UpdateCounts(rej_p, rej_h, invalid, info.nis, info.dof),
        )

    def fused(self, state: EstimatorState) -> tuple[Array, Array]:
        """Fused pose (N, 3) and covariance (N, 3, 3)."""
        imm = state.imm
        if self.imm.n_models == 1:
            return imm.x[:, 0], imm.P[:, 0]
        return combine(imm, ANGLE_MASK)

    def outputs(
        self, state: EstimatorState, u: Array, rows: NDArray[np.intp], has: Array
    ) -> tuple[Array, Array, Array, Array] | None:
        """:meth:`fused`, :meth:`slip` and :meth:`mode_probabilities` of the vehicles
        ``rows`` (NaN rows where ``has`` is False) in one kernel call; None here, in the
        reference (the caller takes the three; the compiled twin,
        ``kernels.estimator``, makes the one call)."""
        return None

    def slip(self, state: EstimatorState, u: Array) -> Array:
        """Mode-weighted slip estimate [i_l, i_r, alpha] (N, 3) for inputs u (N, 2)."""
        return weighted(state.imm.mu, self.bank.eta(u))
