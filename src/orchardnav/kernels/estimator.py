"""The compiled twin of ``estimation.tracked.PoseEstimator``'s predict, update, fused,
outputs and slip.

The compiled backend (``kernels.backends.CompiledBackend.estimator``) runs a
``PoseEstimator`` as its twin (:func:`compiled_estimator`: the same object's state, its
hot methods by :class:`CompiledEstimator`); an estimator without kernels runs as it is.
The numpy methods stay the reference (tests/test_kernels.py compares both to 1e-9).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from orchardnav.estimation.tracked import EstimatorState, PoseEstimator, UpdateCounts
    from orchardnav.sensors.measurements import GnssBatch


class CompiledEstimator:
    """The estimator's constants as arrays, and the kernel calls on its states."""

    def __init__(self, est: PoseEstimator) -> None:
        from orchardnav.estimation.tracked import UpdateCounts
        from orchardnav.kernels import imm_nb, pipeline_nb

        self._nb = imm_nb
        self._pl = pipeline_nb
        self._counts = UpdateCounts
        bank, cfg = est.bank, est.config
        self._rates = est.imm.transition
        self._markov = est.rates  # estimation.imm.MarkovRates (its eigen-decomposition)
        self._bank = (
            bank._slip, bank._skid, bank._turn, bank._turn_a, bank._sigma_u**2, bank._q_add,
            float(bank.vehicle.sprocket_radius), float(bank.vehicle.track_gauge),
        )  # fmt: skip
        self._mu_floor = float(est.imm.mu_floor)
        nz = cfg.noise
        gate = est._gate
        self._upd = (
            bool(nz.fix_aware), float(nz.sigma_pos), float(nz.sigma_heading),
            np.asarray(nz.floor_pos, float), np.asarray(nz.inflation, float),
            np.asarray(nz.floor_heading, float), bool(cfg.inflate_on_fix_upgrade),
            gate is not None, float(gate[0]) if gate else 0.0, float(gate[1]) if gate else 0.0,
            -1 if cfg.reacquire_after is None else int(cfg.reacquire_after), self._mu_floor,
        )  # fmt: skip
        # the same constants packed in float arrays (pipeline_nb.bank_views, gnss_step):
        # a kernel call costs about 80 ns per argument, more than one vehicle's update
        r = bank._slip.size
        rates = self._markov
        lam = np.zeros(0) if r == 1 else np.asarray(rates._lam, float)
        left = np.ones((1, 1)) if r == 1 else np.asarray(rates._left, float)
        right = np.ones((1, 1)) if r == 1 else np.asarray(rates._right, float)
        b = self._bank
        head = [b[6], b[7], self._mu_floor, r, lam.size]
        parts = [np.asarray(head, float), lam, left, right, *b[:6]]
        self.pred = np.ascontiguousarray(np.concatenate([np.ravel(a) for a in parts]))
        fa, sp, sh, fpos, infl, fhead, inflate, gate_on, thr_p, thr_h, reacq, _ = self._upd
        self.upd = np.array([fa, sp, sh, inflate, gate_on, thr_p, thr_h, reacq], dtype=float)
        self.tab = np.ascontiguousarray(np.stack([fpos, infl, fhead]).astype(float))

    def predict(self, state: EstimatorState, u: np.ndarray, dt: float) -> EstimatorState:
        imm = state.imm
        # np.empty of a shape: about 70 ns less than np.empty_like at one vehicle
        x, P, mu = np.empty(imm.x.shape), np.empty(imm.P.shape), np.empty(imm.mu.shape)
        self._pl.estimator_predict(
            imm.x, imm.P, imm.mu, np.asarray(u, float), float(dt), self._rates(dt), self.pred,
            x, P, mu,
        )  # fmt: skip
        # EstimatorState(IMMState(...), ...) by position: _replace costs more than the kernel's math
        return type(state)(type(imm)(x, P, mu), state.reject_run, state.last_fix)

    def update(
        self, state: EstimatorState, batch: GnssBatch
    ) -> tuple[EstimatorState, UpdateCounts]:
        imm = state.imm
        run = np.asarray(state.reject_run, np.int64)
        last = np.asarray(state.last_fix, np.int64)
        n = last.shape[0]
        out = (
            np.empty(imm.x.shape), np.empty(imm.P.shape), np.empty(imm.mu.shape),
            np.empty(run.shape, np.int64), np.empty(n, np.int64), np.empty(n, np.bool_),
            np.empty(n, np.bool_), np.empty(n, np.bool_), np.empty(n), np.empty(n),
        )  # fmt: skip
        self._pl.estimator_update(
            imm.x, imm.P, imm.mu, run, last, np.asarray(batch.z, float),
            np.asarray(batch.fix, np.int64), np.asarray(batch.h_acc, float),
            np.asarray(batch.heading_acc, float), np.asarray(batch.arrived, np.bool_),
            self.pred, self.upd, self.tab, *out,
        )  # fmt: skip
        x, P, mu, run, last, rp, rh, inv, nis, dof = out
        return type(state)(type(imm)(x, P, mu), run, last), self._counts(rp, rh, inv, nis, dof)

    def slip(self, state: EstimatorState, u: np.ndarray) -> np.ndarray:
        b = self._bank
        return self._nb.mixed_slip(
            state.imm.mu, np.asarray(u, float), b[0], b[1], b[2], b[3], b[6], b[7]
        )

    def fused(self, state: EstimatorState) -> tuple[np.ndarray, np.ndarray]:
        imm = state.imm
        return self._nb.combine(imm.x, imm.P, imm.mu)

    def outputs(
        self, state: EstimatorState, u: np.ndarray, rows: np.ndarray, has: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`fused`, :meth:`slip` and the mode probabilities of the vehicles ``rows``
        in one call (``imm_nb.outputs_rows``; NaN rows where ``has`` is False)."""
        imm, b = state.imm, self._bank
        r, m = rows.size, imm.mu.shape[1]
        xo, Po, so, muo = np.empty((r, 3)), np.empty((r, 3, 3)), np.empty((r, 3)), np.empty((r, m))
        self._nb.outputs_rows(
            imm.x, imm.P, imm.mu, np.asarray(u, float), rows, np.asarray(has, np.bool_),
            b[0], b[1], b[2], b[3], b[6], b[7], xo, Po, so, muo,
        )  # fmt: skip
        return xo, Po, so, muo


def compiled_estimator(est: Any) -> Any:
    """``est``'s compiled twin when it has kernels (a ``PoseEstimator``: a
    :class:`CompiledPoseEstimator` sharing its attributes), else ``est`` itself."""
    from orchardnav.estimation.tracked import PoseEstimator

    if type(est) is not PoseEstimator:
        return est
    global CompiledPoseEstimator
    if CompiledPoseEstimator is None:
        CompiledPoseEstimator = _twin_class(PoseEstimator)
    twin = object.__new__(CompiledPoseEstimator)
    twin.__dict__.update(est.__dict__)
    twin._compiled = CompiledEstimator(twin)
    return twin


def _twin_class(base: type) -> type:
    """The ``PoseEstimator`` subclass whose hot methods are :class:`CompiledEstimator`'s."""

    class _CompiledPoseEstimator(base):  # type: ignore[misc, valid-type]
        """A ``PoseEstimator`` run by the kernels (``_compiled``)."""

        _compiled: CompiledEstimator

        def predict(self, state, u, dt):
            return self._compiled.predict(state, u, dt)

        def update(self, state, batch):
            return self._compiled.update(state, batch)

        def fused(self, state):
            return self._compiled.fused(state)

        def outputs(self, state, u, rows, has):
            return self._compiled.outputs(state, u, rows, has)

        def slip(self, state, u):
            return self._compiled.slip(state, u)

    return _CompiledPoseEstimator


#: the class of :func:`compiled_estimator`'s twins (made on first use)
CompiledPoseEstimator: type | None = None


def fused_events(pipe: Any) -> FusedEvents | None:
    """The constants of ``pipe``'s whole compiled events, when its estimator is a compiled
    ``PoseEstimator`` twin, else None."""
    est = pipe.estimator
    if CompiledPoseEstimator is None or type(est) is not CompiledPoseEstimator:
        return None
    return FusedEvents(est._compiled, pipe.params, pipe.method.estimator, pipe.drive_model,
                       pipe.drive_model.STEP)  # fmt: skip


class FusedEvents:
    """The constants of ``NavigationPipeline``'s whole compiled events
    (``pipeline_nb.encoder_step``, ``gnss_step``) for a ``PoseEstimator``'s twin, packed
    in float arrays in the kernels' order: ``pred`` the prediction's
    (``pipeline_nb.bank_views``), ``upd`` and ``tab`` the update's, ``enc`` the encoder
    event's and ``gnss`` the GNSS event's (``params``: ``PipelineParams``, ``config``: the
    method's estimator configuration, ``drive``: the encoder check's ``DriveModel`` with
    its step ``drive_step`` [s])."""

    def __init__(
        self, comp: CompiledEstimator, params: Any, config: Any, drive: Any, drive_step: float
    ) -> None:
        from orchardnav.kernels import pipeline_nb

        self.nb = pipeline_nb
        self.pred, self.upd, self.tab = comp.pred, comp.upd, comp.tab
        tol = config.encoder_tolerance
        self.enc = np.array([
            tol is not None, 0.0 if tol is None else tol, params.drive_latency,
            drive.max_accel, drive.max_speed, drive_step, params.max_gap, params.max_step,
        ], dtype=float)  # fmt: skip
        lf, ll = params.lever_arm
        self.gnss = np.array([
            params.late_tolerance, params.max_gap, params.max_step, lf, ll,
            params.heading_offset,
        ], dtype=float)  # fmt: skip
