"""Generic interacting-multiple-model (IMM) filter on batched arrays.

Any set of models with f, F, Q plugs in (``Model``); the measurement model gives h, H.
Shapes: ``x`` (N, r, n), ``P`` (N, r, n, n), ``mu`` (N, r) for N filters (trials) of
r models each. The Markov transition matrix is row-stochastic with
``Pi[i, j] = P(model i -> model j)`` over one prediction step: either one fixed matrix
(the textbook form, one step = one sample) or a function of the prediction interval dt,
so that mode dynamics do not depend on the input rate (:class:`MarkovRates`).

Angle components (``angle_mask``) are mixed and combined in a local chart about a
reference model: x_ref + sum_i w_i wrap(x_i - x_ref), which is the exact Gaussian
mixture mean for small spreads and never averages +pi and -pi to 0.
Likelihoods are combined in log space; mode probabilities are floored at
``mu_floor`` so that a model can always come back.

Every sum, small matrix product and inverse here runs in a fixed order
(``estimation.ordered``), the order of the compiled kernels (``kernels.imm_nb``), so that
this numpy reference and the kernels give the same bits (tests/test_bit_identity.py).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple, Protocol

import numpy as np

from orchardnav._types import Array
from orchardnav.estimation import kalman
from orchardnav.estimation.ordered import matmul, osum, weighted
from orchardnav.geometry.angles import wrap_angle

_CACHE = 64  # transition matrices kept per MarkovRates (one per distinct interval)


class Model(Protocol):
    """A motion model on (N, n) states."""

    def f(self, x: Array, u: Array, dt: float) -> Array: ...
    def F(self, x: Array, u: Array, dt: float) -> Array: ...
    def Q(self, x: Array, u: Array, dt: float) -> Array: ...


class MeasurementModel(Protocol):
    """Measurement model on (..., n) states: z = h(x) + v."""

    angle_mask: Array | None  # (m,) which measurement components are angles

    def h(self, x: Array) -> Array: ...
    def H(self, x: Array) -> Array: ...


class ModelBank(Protocol):
    """All r models predicted at once on (N, r, n) states."""

    n_models: int

    def predict_all(self, x: Array, u: Array, dt: float) -> tuple[Array, Array, Array]: ...


class ModelList:
    """Adapter: a list of independent ``Model`` objects as a ``ModelBank``."""

    def __init__(self, models: Sequence[Model]) -> None:
        self.models = list(models)
        self.n_models = len(self.models)

    def predict_all(self, x: Array, u: Array, dt: float) -> tuple[Array, Array, Array]:
        xs, Fs, Qs = [], [], []
        for j, m in enumerate(self.models):
            xj = x[:, j]
            xs.append(m.f(xj, u, dt))
            Fs.append(m.F(xj, u, dt))
            Qs.append(m.Q(xj, u, dt))
        return np.stack(xs, 1), np.stack(Fs, 1), np.stack(Qs, 1)


class LinearMeasurement:
    """z = H x + v with a constant H (m, n)."""

    def __init__(self, H: Array, angle_mask: Array | None = None) -> None:
        self._H = np.asarray(H, dtype=float)
        self.angle_mask = None if angle_mask is None else np.asarray(angle_mask, dtype=bool)

    def h(self, x: Array) -> Array:
        return x @ self._H.T

    def H(self, x: Array) -> Array:
        return np.broadcast_to(self._H, x.shape[:-1] + self._H.shape)


class IMMState(NamedTuple):
    """Per-model posteriors and mode probabilities of N filters."""

    x: Array  # (N, r, n)
    P: Array  # (N, r, n, n)
    mu: Array  # (N, r), rows sum to 1


def _deviation(x: Array, ref: Array, angle_mask: Array | None) -> Array:
    d = x - ref
    if angle_mask is not None:
        d = np.where(angle_mask, wrap_angle(d), d)
    return d


def _wrap_state(x: Array, angle_mask: Array | None) -> Array:
    if angle_mask is None:
        return x
    return np.where(angle_mask, wrap_angle(x), x)


def _spread(w: Array, d: Array) -> Array:
    """sum_i (w_i d_i) d_i^T for weights w (..., r) and deviations d (..., r, n)."""
    wd = w[..., None] * d
    return osum(wd[..., :, None] * d[..., None, :], axis=w.ndim - 1)


def mix(state: IMMState, Pi: Array, angle_mask: Array | None = None) -> tuple[Array, Array, Array]:
    """IMM interaction: mixed initial conditions (N, r, n), (N, r, n, n) and c_j (N, r)."""
    x, P, mu = state
    c = matmul(mu[:, None, :], Pi)[:, 0]  # c_j = sum_i Pi[i, j] mu_i
    w = mu[:, :, None] * Pi[None, :, :] / c[:, None, :]  # w[n, i, j] = mu_{i|j}
    wj = np.swapaxes(w, 1, 2)  # wj[n, j, i]: the weights of model j's start
    ref = x[:, :1, :]  # (N, 1, n): model 0 as chart origin
    d = _deviation(x, ref, angle_mask)  # (N, r_i, n)
    x0 = ref + weighted(wj, d[:, None])  # (N, r_j, n)
    x0 = _wrap_state(x0, angle_mask)
    dd = _deviation(x[:, None, :, :], x0[:, :, None, :], angle_mask)  # (N, j, i, n)
    P0 = weighted(wj, P[:, None]) + _spread(wj, dd)
    return x0, kalman.symmetrize(P0), c


def combine(state: IMMState, angle_mask: Array | None = None) -> tuple[Array, Array]:
    """Moment-matched fused estimate (N, n) and covariance (N, n, n)."""
    x, P, mu = state
    ref = x[:, 0, :]
    d = _deviation(x, ref[:, None, :], angle_mask)
    xc = _wrap_state(ref + weighted(mu, d), angle_mask)
    dd = _deviation(x, xc[:, None, :], angle_mask)
    Pc = weighted(mu, P) + _spread(mu, dd)
    return xc, kalman.symmetrize(Pc)


def mode_posterior(mu_prior: Array, loglik: Array, floor: float) -> Array:
    """mu_j proportional to mu_prior_j exp(loglik_j), in log space, floored and renormalised."""
    with np.errstate(divide="ignore"):
        a = np.log(mu_prior) + loglik
    a = a - np.max(a, axis=-1, keepdims=True)
    mu = np.exp(a)
    mu = mu / osum(mu)[..., None]
    return floor_probabilities(mu, floor)


def floor_probabilities(mu: Array, floor: float) -> Array:
    """Raise every probability to at least ``floor`` and renormalise (rows sum to 1)."""
    if floor <= 0.0:
        return mu
    mu = np.maximum(mu, floor)
    return mu / osum(mu)[..., None]


class UpdateInfo(NamedTuple):
    """Diagnostics of an IMM update (per filter)."""

    nis: Array  # (N,) NIS of the fused prediction
    dof: Array  # (N,) components used
    loglik: Array  # (N, r)
    used_mask: Array  # (N, m) components actually used


def _check_transition(Pi: Array, r: int) -> Array:
    Pi = np.asarray(Pi, dtype=float)
    if Pi.shape != (r, r):
        raise ValueError(f"transition matrix must be {r}x{r}, got {Pi.shape}")
    if np.any(Pi < 0) or not np.allclose(Pi.sum(axis=1), 1.0):
        raise ValueError("transition matrix rows must be probabilities summing to 1")
    return Pi


class MarkovRates:
    """A continuous-time Markov chain over r modes, from the mean dwell time of each.

    Mode i is left at rate 1 / tau_i, evenly towards the other modes (generator
    ``G[i, i] = -1/tau_i``, ``G[i, j] = 1 / (tau_i (r - 1))``). :meth:`matrix` gives the
    exact transition matrix over an interval, ``Pi(dt) = expm(G dt)``, row-stochastic with
    ``Pi[i, j] = P(i -> j)``; ``Pi(a) @ Pi(b) = Pi(a + b)``, so the mode dynamics are the
    same whether a second is predicted in 20 steps or in 50.

    ``G`` is similar to a symmetric matrix (``S^-1 G S`` with ``S = diag(sqrt(a))``,
    ``a_i = 1 / (tau_i (r - 1))``), so its eigen-decomposition is real and computed once;
    each ``matrix(dt)`` is then two small products.
    """

    def __init__(self, dwell_s: Sequence[float]) -> None:
        tau = np.asarray(dwell_s, dtype=float)
        if tau.ndim != 1 or tau.size < 1 or np.any(~(tau > 0)):
            raise ValueError("dwell times must be positive seconds, one per mode")
        self.dwell_s = tau
        r = tau.size
        self.n_modes = r
        if r == 1:
            return
        a = 1.0 / (tau * (r - 1))
        sq = np.sqrt(a)
        sym = np.outer(sq, sq) - np.diag(r * a)  # S^-1 G S, G = a 1^T - diag(r a)
        lam, W = np.linalg.eigh(sym)
        self._lam = lam
        self._left = sq[:, None] * W  # S W
        self._right = W.T / sq[None, :]  # W^T S^-1
        self._cache: dict[float, Array] = {}

    @property
    def generator(self) -> Array:
        """The rate matrix G [1/s] (rows sum to 0)."""
        r = self.n_modes
        if r == 1:
            return np.zeros((1, 1))
        a = 1.0 / (self.dwell_s * (r - 1))
        return np.outer(a, np.ones(r)) - np.diag(r * a)

    def matrix(self, dt: float) -> Array:
        """Transition matrix over dt [s] (cached per exact dt: the intervals between
        time stamps k x period take few distinct float values; at most ``_CACHE`` kept)."""
        if self.n_modes == 1:
            return np.ones((1, 1))
        dt = float(dt)
        Pi = self._cache.get(dt)
        if Pi is not None:
            return Pi
        Pi = matmul(self._left * np.exp(self._lam * dt)[None, :], self._right)
        Pi = np.clip(Pi, 0.0, None)
        Pi /= osum(Pi)[:, None]
        if len(self._cache) >= _CACHE:
            self._cache.clear()
        self._cache[dt] = Pi
        return Pi

    __call__ = matrix


class IMM:
    """Interacting multiple model filter over a ``ModelBank``.

    Args:
        bank: the r models (``ModelList`` for generic models).
        transition: (r, r) row-stochastic, ``transition[i, j] = P(i -> j)`` per
            prediction step whatever its length; or a function ``dt -> (r, r)`` giving
            the matrix for the interval actually predicted (e.g. :class:`MarkovRates`).
        angle_mask: (n,) which state components are angles.
        mu_floor: lower bound of every mode probability (> 0 keeps models alive).
    """

    def __init__(
        self,
        bank: ModelBank,
        transition: Array | Callable[[float], Array],
        angle_mask: Array | None = None,
        mu_floor: float = 1e-6,
    ) -> None:
        r = bank.n_models
        if callable(transition):
            _check_transition(transition(1.0), r)
            self._transition: Callable[[float], Array] | None = transition
            self.Pi: Array | None = None
        else:
            self._transition = None
            self.Pi = _check_transition(transition, r)
        self.bank = bank
        self.angle_mask = None if angle_mask is None else np.asarray(angle_mask, dtype=bool)
        self.mu_floor = float(mu_floor)

    def transition(self, dt: float) -> Array:
        """The transition matrix used for a prediction over dt [s]."""
        if self._transition is None:
            assert self.Pi is not None
            return self.Pi
        return self._transition(dt)

    @property
    def n_models(self) -> int:
        return self.bank.n_models

    def init(self, x0: Array, P0: Array, mu0: Array | None = None) -> IMMState:
        """All models start at x0 (N, n) with P0 (N, n, n); uniform or given mode probabilities."""
        x0 = np.asarray(x0, dtype=float)
        N, n = x0.shape
        r = self.n_models
        P0 = np.broadcast_to(np.asarray(P0, dtype=float), (N, n, n))
        mu = np.full((N, r), 1.0 / r) if mu0 is None else np.broadcast_to(mu0, (N, r)).copy()
        return IMMState(
            np.repeat(x0[:, None, :], r, axis=1),
            np.repeat(P0[:, None, :, :], r, axis=1).copy(),
            mu,
        )

    def predict(self, state: IMMState, u: Array, dt: float) -> IMMState:
        """Interaction (mixing) then model-conditioned prediction; mu becomes c_j."""
        if self.n_models == 1:
            x0, P0, c = state.x, state.P, state.mu
        else:
            x0, P0, c = mix(state, self.transition(dt), self.angle_mask)
        xp, F, Q = self.bank.predict_all(x0, u, dt)
        xp = _wrap_state(xp, self.angle_mask)
        Pp = kalman.predict_covariance(P0, F, Q, ordered=True)
        return IMMState(xp, Pp, floor_probabilities(c, self.mu_floor))

    def update(
        self,
        state: IMMState,
        z: Array,
        R: Array,
        meas: MeasurementModel,
        mask: Array | None = None,
        active: Array | None = None,
    ) -> tuple[IMMState, UpdateInfo]:
        """Model-conditioned EKF updates, mode probabilities, for filters where ``active``.

        ``z`` (N, m), ``R`` (N, m, m), ``mask`` (N, m) components present. Filters with
        ``active`` False (or no component) keep their prediction.
        """
        x, P, mu = state
        N, r, _ = x.shape
        m = z.shape[-1]
        if mask is None:
            mask = np.ones((N, m), dtype=bool)
        if active is not None:
            mask = mask & active[:, None]
        zp = meas.h(x)  # (N, r, m)
        H = meas.H(x)  # (N, r, m, n)
        nu = kalman.innovation(z[:, None, :], zp, meas.angle_mask)
        mask_r = np.broadcast_to(mask[:, None, :], (N, r, m))
        Rr = np.broadcast_to(R[:, None], (N, r, m, m))
        res = kalman.update(x, P, nu, H, Rr, mask_r, self.angle_mask, ordered=True)
        any_used = np.any(mask, axis=-1)
        if r == 1:
            mu_new = mu
        else:
            mu_new = mode_posterior(mu, res.loglik, self.mu_floor)
        sel = any_used[:, None]
        x_new = np.where(sel[..., None], res.x, x)
        P_new = np.where(sel[..., None, None], res.P, P)
        mu_new = np.where(sel, mu_new, mu)
        # NIS of the fused prediction (for consistency checks)
        nis = osum(mu * res.nis)
        info = UpdateInfo(
            np.where(any_used, nis, np.nan), np.sum(mask, axis=-1).astype(float), res.loglik, mask
        )
        return IMMState(x_new, P_new, mu_new), info
