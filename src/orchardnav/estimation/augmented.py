"""An EKF with slip and GNSS bias as states (method ``proposed+slip``), numpy only.

State (N, 8): [x, y, theta, i_l, i_r, alpha, b_x, b_y] — the pose, the slip eta of
specification §2 as a Gauss-Markov process (``estimation.slip_state``) and the position bias of
float / DGPS / single fixes as a Gauss-Markov process per fix type
(``estimation.gnss_bias``). One model instead of the IMM's fixed hypotheses: the slip is
learned, not selected (docs/estimation.md, "Slip and GNSS bias as states").

Same interface as ``PoseEstimator`` (estimation.registry.Estimator): fix-aware noise,
chi-square gating of the position and heading blocks, re-acquisition after
``reacquire_after`` rejected epochs, partial updates, NaN-safe. There is no compiled twin:
it never dispatches into the numba kernels of the 3-state IMM (docs/speed.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple, TypeVar

import numpy as np
from numpy.typing import NDArray

from orchardnav._types import Array
from orchardnav.estimation import gnss_bias as gb
from orchardnav.estimation import kalman
from orchardnav.estimation import slip_state as ss
from orchardnav.estimation.gating import chi2_threshold, gate
from orchardnav.estimation.tracked import GnssNoise, SlipHypothesis, UpdateCounts
from orchardnav.geometry.angles import wrap_angle
from orchardnav.sensors.fix import FixType
from orchardnav.sensors.measurements import GnssBatch
from orchardnav.vehicle.params import TrackedVehicleParams

S = TypeVar("S", bound=tuple[Any, ...])  # a named tuple of per-vehicle arrays

N_STATE = ss.N_STATE + gb.N_BIAS  # 8
I_BIAS = ss.N_STATE  # first bias column
STATE_ANGLES = np.zeros(N_STATE, dtype=bool)
STATE_ANGLES[2] = True
MEAS_ANGLES = np.array([False, False, True])


@dataclass(frozen=True)
class SlipBiasConfig:
    """Configuration of :class:`SlipBiasEstimator`.

    Attributes:
        hypotheses: one entry: its sigma_u [rad/s] and q_add [m^2/s, m^2/s, rad^2/s] are
            the pose's input and additive process noise (its ``slip`` is not used: the
            slip prior is ``slip``); a tuple so that ``process_noise`` scales it as for
            every other method (navigation/config.py).
        slip: Gauss-Markov prior of (i_l, i_r, alpha).
        bias: Gauss-Markov GNSS bias per fix type.
        noise: fix-aware GNSS noise (its inflation multiplies the reported accuracy;
            the heading sigma comes from it).
        gate_prob: chi-square gate probability, or None for no gating.
        reacquire_after: accept a block again after this many consecutive rejections,
            the pose covariance inflated by the innovation; None: never.
        init_sigma: initial std of (x, y, theta) [m, m, rad].
        encoder_tolerance: the pipeline's encoder check [rad/s] (None: off).
        q_add_speed, q_add_floor: the additive pose noise (``q_add``) is scaled by
            clip(v_track / q_add_speed, q_add_floor, 1), v_track [m/s] the nominal speed of
            the tracks (mean forward plus half the differential, so a pivot counts): the
            disturbances it stands for (weeds, ruts, sliding) act on a moving vehicle; a
            standing one's covariance would otherwise grow until the integrity monitor
            stops it for good under float.
        slip_from_biased_position: let a float / DGPS / single position correct the slip.
            False (default): a *consider* update — the gain from those position components
            to the slip states is zero (the slip is not corrected by them, its covariance
            and cross-covariances follow exactly, Joseph form), because a drifting bias is
            indistinguishable from a slip there (docs/estimation.md); the heading still
            corrects the slip.
    """

    hypotheses: tuple[SlipHypothesis, ...] = (
        SlipHypothesis("slip-state", slip=0.03, sigma_u=0.05, q_add=(5e-5, 5e-5, 3e-5)),
    )
    slip: ss.SlipProcess = field(default_factory=ss.SlipProcess)
    bias: gb.BiasModel = field(default_factory=gb.BiasModel)
    noise: GnssNoise = field(default_factory=GnssNoise)
    gate_prob: float | None = 0.9995
    reacquire_after: int | None = 10
    init_sigma: tuple[float, float, float] = (0.05, 0.05, 0.02)
    encoder_tolerance: float | None = 1.5
    slip_from_biased_position: bool = False
    q_add_speed: float = 0.5
    q_add_floor: float = 0.02

    def __post_init__(self) -> None:
        if len(self.hypotheses) != 1:
            raise ValueError("SlipBiasConfig needs exactly one hypothesis (its process noise)")


def _angles(n: int) -> Array:
    """The state angle mask (n,) of a state that extends this one with trailing columns."""
    out = np.zeros(n, dtype=bool)
    out[2] = True
    return out


def _update(
    x: Array, P: Array, nu: Array, H: Array, R: Array, mask: Array, frozen: Array | None
) -> kalman.UpdateResult:
    """EKF update (Joseph form) with the gain from the position components to the slip
    states set to zero where ``frozen`` (N,): a suboptimal gain, for which the Joseph
    form is still the exact posterior covariance."""
    angles = STATE_ANGLES if x.shape[-1] == N_STATE else _angles(x.shape[-1])
    if frozen is None or not np.any(frozen):
        return kalman.update(x, P, nu, H, R, mask, angles)
    nu, H, R = kalman.apply_mask(nu, H, R, mask)
    Ht = np.swapaxes(H, -1, -2)
    PHt = P @ Ht
    S = kalman.symmetrize(H @ PHt + R)
    S_inv = np.linalg.inv(S)
    K = PHt @ S_inv
    K[frozen, ss.N_POSE : ss.N_STATE, :2] = 0.0
    x_new = x + (K @ nu[..., None])[..., 0]
    x_new[:, 2] = wrap_angle(x_new[:, 2])
    IKH = np.eye(x.shape[-1]) - K @ H
    P_new = kalman.symmetrize(IKH @ P @ np.swapaxes(IKH, -1, -2) + K @ R @ np.swapaxes(K, -1, -2))
    nis = (nu[..., None, :] @ S_inv @ nu[..., :, None])[..., 0, 0]
    dof = np.sum(mask, axis=-1).astype(float)
    loglik = -0.5 * (nis + np.log(np.linalg.det(S)) + nu.shape[-1] * kalman.LOG_2PI)
    return kalman.UpdateResult(x_new, P_new, nu, S, nis, loglik, dof)


class SlipBiasState(NamedTuple):
    """State of N filters."""

    x: Array  # (N, 8)
    P: Array  # (N, 8, 8)
    reject_run: NDArray[np.int64]  # (N, 2) consecutive gated-out epochs (position, heading)
    last_fix: NDArray[np.int64]  # (N,) fix type of the last position used
    regime: NDArray[np.int64]  # (N,) fix type whose solution the bias belongs to


def take_rows(state: S, idx: NDArray[np.intp]) -> S:
    """The rows ``idx`` of every array of a named tuple of per-vehicle arrays."""
    return type(state)(*(a[idx] for a in state))


def put_rows(state: S, idx: NDArray[np.intp], part: S) -> S:
    """A copy of ``state`` (a named tuple of per-vehicle arrays) with rows ``idx`` from
    ``part``."""
    out = []
    for a, b in zip(state, part, strict=True):
        c = a.copy()
        c[idx] = b
        out.append(c)
    return type(state)(*out)


class SlipBiasEstimator:
    """Batched EKF on the augmented state; pure in use (every method returns a new state)."""

    def __init__(self, config: SlipBiasConfig, vehicle: TrackedVehicleParams) -> None:
        self.config = config
        self.vehicle = vehicle
        h = config.hypotheses[0]
        self._sigma_u2 = np.array([h.sigma_u, h.sigma_u]) ** 2
        self._q_add = np.asarray(h.q_add, dtype=float)
        g = config.gate_prob
        self._gate = None if g is None else (chi2_threshold(g, 2), chi2_threshold(g, 1))

    @property
    def model_names(self) -> list[str]:
        """One model (the slip is a state, not a hypothesis)."""
        return ["slip-bias"]

    @property
    def n_models(self) -> int:
        return 1

    def mode_probabilities(self, state: SlipBiasState) -> Array:
        return np.ones((state.x.shape[0], 1))

    def take(self, state: SlipBiasState, idx: NDArray[np.intp]) -> SlipBiasState:
        return take_rows(state, idx)

    def put(
        self, state: SlipBiasState, idx: NDArray[np.intp], part: SlipBiasState
    ) -> SlipBiasState:
        return put_rows(state, idx, part)

    def init(
        self, x0: Array, fix: Array | None = None, h_acc: Array | None = None
    ) -> SlipBiasState:
        """N filters at poses x0 (N, 3), slip at its prior mean, bias 0 (variance of the
        first fix's type); position std widened to the first fix's accuracy."""
        cfg = self.config
        x0 = np.asarray(x0, dtype=float)
        n = x0.shape[0]
        sig = np.broadcast_to(np.asarray(cfg.init_sigma, float), (n, 3)).copy()
        f = np.full(n, FixType.RTK_FIXED.value) if fix is None else np.asarray(fix).copy()
        if fix is not None and h_acc is not None:
            b = GnssBatch(x0, f, np.asarray(h_acc, float), np.full(n, np.nan), np.ones(n, bool))
            sp, _ = GnssNoise(fix_aware=True).sigmas(b)
            sp = np.where(np.isfinite(sp), sp, sig[:, 0])
            sig[:, 0] = np.maximum(sig[:, 0], sp)
            sig[:, 1] = np.maximum(sig[:, 1], sp)
        x = np.zeros((n, N_STATE))
        x[:, :3] = x0
        x[:, 2] = wrap_angle(x0[:, 2])
        x[:, 3:6] = cfg.slip.mean
        P = np.zeros((n, N_STATE, N_STATE))
        P[:, [0, 1, 2], [0, 1, 2]] = sig**2
        P[:, [3, 4, 5], [3, 4, 5]] = cfg.slip.sigma**2
        sb = np.where(gb.biased(f), cfg.bias.sigma_of(f), 0.0)
        P[:, I_BIAS, I_BIAS] = P[:, I_BIAS + 1, I_BIAS + 1] = np.maximum(sb, 1e-6) ** 2
        return SlipBiasState(
            x, P, np.zeros((n, 2), np.int64), f.astype(np.int64), f.astype(np.int64)
        )

    def transition(self, state: SlipBiasState, u: Array, dt: float) -> tuple[Array, Array, Array]:
        """Predicted state (N, 8), F (N, 8, 8) and Q (N, 8, 8) over dt [s] with inputs u."""
        cfg, veh = self.config, self.vehicle
        x = state.x
        s6, F6, G6 = ss.step_with_jacobians(
            x[:, : ss.N_STATE], u, dt, veh.sprocket_radius, veh.track_gauge, cfg.slip
        )
        phi_b, q_b = gb.propagate(cfg.bias, state.regime, dt)
        n = x.shape[0]
        xp = np.empty_like(x)
        xp[:, : ss.N_STATE] = s6
        xp[:, I_BIAS:] = phi_b[:, None] * x[:, I_BIAS:]
        F = np.zeros((n, N_STATE, N_STATE))
        F[:, : ss.N_STATE, : ss.N_STATE] = F6
        F[:, I_BIAS, I_BIAS] = F[:, I_BIAS + 1, I_BIAS + 1] = phi_b
        Q = np.zeros((n, N_STATE, N_STATE))
        Q[:, : ss.N_STATE, : ss.N_STATE] = (G6 * self._sigma_u2) @ np.swapaxes(G6, -1, -2)
        # unmodelled position / yaw disturbances act while the vehicle moves: scaled by
        # the nominal track speed (floor: a standing vehicle's covariance barely grows)
        r_s = veh.sprocket_radius
        vn = 0.5 * r_s * np.abs(u[:, 0] + u[:, 1]) + 0.25 * r_s * np.abs(u[:, 1] - u[:, 0])
        scale = np.clip(vn / cfg.q_add_speed, cfg.q_add_floor, 1.0)
        Q[:, [0, 1, 2], [0, 1, 2]] += self._q_add * dt * scale[:, None]
        Q[:, 3:6, 3:6] += ss.slip_process_noise(dt, cfg.slip)
        Q[:, I_BIAS, I_BIAS] += q_b
        Q[:, I_BIAS + 1, I_BIAS + 1] += q_b
        return xp, F, Q

    def predict(self, state: SlipBiasState, u: Array, dt: float) -> SlipBiasState:
        """Propagate by dt [s] with the measured sprocket speeds u (N, 2) [rad/s]."""
        u = np.where(np.isfinite(u), u, 0.0)
        xp, F, Q = self.transition(state, u, float(dt))
        return state._replace(x=xp, P=kalman.predict_covariance(state.P, F, Q))

    def measurement(self, fix: NDArray[np.int64], n_state: int = N_STATE) -> Array:
        """H (N, 3, n_state): z = [x + b_x, y + b_y, theta] for biased fix types, else the
        pose (``n_state`` > 8: a state extended with trailing columns, which H ignores)."""
        n = fix.shape[0]
        H = np.zeros((n, 3, n_state))
        H[:, [0, 1, 2], [0, 1, 2]] = 1.0
        on = gb.biased(fix).astype(float)
        H[:, 0, I_BIAS] = on
        H[:, 1, I_BIAS + 1] = on
        return H

    def update(self, state: SlipBiasState, batch: GnssBatch) -> tuple[SlipBiasState, UpdateCounts]:
        """GNSS update: bias restarted at a new biased solution, partial, gated, fix-aware.
        The state may carry trailing columns beyond the 8 (``estimation.gyro_ekf``): they
        are updated through their cross-covariances."""
        cfg = self.config
        z = batch.z
        finite = np.isfinite(z)
        pos = batch.position_present() & finite[:, 0] & finite[:, 1]
        head = batch.heading_present()
        invalid = batch.arrived & (batch.fix > 0) & ~(finite[:, 0] & finite[:, 1])
        mask = np.stack([pos, pos, head], axis=-1)
        zc = np.where(finite, z, 0.0)
        fix = np.asarray(batch.fix, np.int64)
        # a new float / DGPS / single solution: its bias restarts (module gnss_bias)
        new_sol = pos & gb.biased(fix) & (fix != state.regime)
        x, P = gb.restart(state.x, state.P, new_sol, cfg.bias.sigma_of(fix), I_BIAS)
        regime = np.where(pos, fix, state.regime)
        infl = np.asarray(cfg.noise.inflation, float)[np.clip(fix, 0, 4)]
        sp = gb.white_sigma(cfg.bias, fix, batch.h_acc * infl)
        _, sh = cfg.noise.sigmas(batch)
        sh = np.where(np.isfinite(sh), sh, 1.0)
        n = z.shape[0]
        R = np.zeros((n, 3, 3))
        R[:, 0, 0] = R[:, 1, 1] = sp**2
        R[:, 2, 2] = sh**2
        H = self.measurement(np.where(pos, fix, FixType.RTK_FIXED), x.shape[-1])
        nu = kalman.innovation(zc, (H @ x[..., None])[..., 0], MEAS_ANGLES)
        run = state.reject_run
        rej_p = np.zeros(n, dtype=bool)
        rej_h = np.zeros(n, dtype=bool)
        if self._gate is not None:
            S = H @ P @ np.swapaxes(H, -1, -2) + R
            gated, rej = gate(nu[:, None], S[:, None], mask, ([0, 1], [2]), self._gate)
            run = np.where(rej, run + 1, np.where(mask[:, [0, 2]], 0, run))
            if cfg.reacquire_after is not None:
                re = rej & (run > cfg.reacquire_after)
                if np.any(re):  # persistent rejection: accept, pose covariance inflated
                    P = P.copy()
                    dp = np.where(re[:, 0, None, None], nu[:, :2, None] * nu[:, None, :2], 0.0)
                    P[:, :2, :2] += dp
                    P[:, 2, 2] += np.where(re[:, 1], nu[:, 2] ** 2, 0.0)
                    rej = rej & ~re
                    run = np.where(re, 0, run)
                    gated = gated | (np.stack([re[:, 0], re[:, 0], re[:, 1]], axis=-1) & mask)
            mask = gated
            rej_p, rej_h = rej[:, 0], rej[:, 1]
        frozen = None
        if cfg.slip_from_biased_position is False:  # consider update (docstring)
            frozen = mask[:, 0] & gb.biased(fix)
        res = _update(x, P, nu, H, R, mask, frozen)
        used = np.any(mask, axis=-1)
        x_new = np.where(used[:, None], ss.clamp_slip(res.x, cfg.slip), x)
        P_new = np.where(used[:, None, None], res.P, P)
        last_fix = np.where(mask[:, 0], fix, state.last_fix)
        nis = np.where(used, res.nis, np.nan)
        new = SlipBiasState(x_new, P_new, run, last_fix, regime)
        return new, UpdateCounts(rej_p, rej_h, invalid, nis, res.dof)

    def fused(self, state: SlipBiasState) -> tuple[Array, Array]:
        """Pose (N, 3) and its covariance (N, 3, 3) (the true position, bias removed)."""
        return state.x[:, :3], state.P[:, :3, :3]

    def slip(self, state: SlipBiasState, u: Array) -> Array:
        """The estimated slip [i_l, i_r, alpha] (N, 3) (the state; u is not needed)."""
        return state.x[:, 3:6].copy()

    def bias(self, state: SlipBiasState) -> Array:
        """The estimated GNSS bias (N, 2) [m] of the current solution."""
        return state.x[:, I_BIAS:].copy()


__all__ = ["N_STATE", "SlipBiasConfig", "SlipBiasEstimator", "SlipBiasState"]
