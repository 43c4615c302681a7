"""The compiled event steps of ``NavigationPipeline`` (``navigation.events``' calls by the
kernels of ``pipeline_nb``, the same results): the checks of the ``encoders`` and ``gnss``
events for every estimator, and the whole events in one call (``encoder_step``,
``gnss_step``) for an estimator run by kernels (a ``PoseEstimator``'s twin: the tracked
IMM; None for any other).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from orchardnav.kernels.backends import kernel_array as _c

if TYPE_CHECKING:
    from orchardnav.navigation.pipeline import NavigationPipeline
    from orchardnav.sensors.measurements import GnssBatch


class CompiledEvents:
    """The event steps of one pipeline by kernels (its arrays read at each call; the
    constants of the whole events taken when it is made, at the pipeline's first event)."""

    def __init__(self, pipe: NavigationPipeline) -> None:
        from orchardnav.kernels import pipeline_nb
        from orchardnav.kernels.estimator import fused_events

        self._nb = pipeline_nb
        self._pipe = pipe
        self._fused = fused_events(pipe)
        if self._fused is None:  # the pipeline composes the steps
            self.encoder_step = self.gnss_step = None

    def encoder_event(self, t: np.ndarray, u: np.ndarray, m: np.ndarray) -> tuple:
        """``navigation.events.ReferenceEvents.encoder_event`` by ``pipeline_nb``."""
        p = self._pipe
        tol = p.method.estimator.encoder_tolerance
        dm, pp = p.drive_model, p.params
        return self._nb.encoder_event(
            _c(t, float), _c(u, float), _c(m, np.bool_), p.t_enc, p.cmd_t, p.cmd_u, p.drive,
            p.t_filter, p.has_estimate, p.u, tol is not None, 0.0 if tol is None else float(tol),
            float(pp.drive_latency), float(dm.max_accel), float(dm.max_speed), dm.STEP,
            float(pp.max_gap), float(pp.max_step),
        )  # fmt: skip

    def gnss_event(self, t: np.ndarray, arrived: np.ndarray) -> tuple:
        """``navigation.events.ReferenceEvents.gnss_event`` by ``pipeline_nb``."""
        p = self._pipe
        pp = p.params
        return self._nb.gnss_event(
            _c(t, float), _c(arrived, np.bool_), p.t_gnss, p.t_filter, p.has_estimate,
            float(pp.late_tolerance), float(pp.max_gap), float(pp.max_step),
        )  # fmt: skip

    def gnss_masks(self, ok: np.ndarray, batch: GnssBatch) -> tuple:
        """``navigation.events.ReferenceEvents.gnss_masks`` by ``pipeline_nb``."""
        return self._nb.gnss_masks(
            ok, self._pipe.has_estimate, _c(batch.z, float), _c(batch.fix, np.int64),
            _c(batch.arrived, np.bool_),
        )  # fmt: skip

    def encoder_step(self, t: np.ndarray, u: np.ndarray, m: np.ndarray) -> np.ndarray:
        """The whole ``encoders`` event for an estimate held (``pipeline_nb.encoder_step``:
        the pipeline's arrays and the estimator's state updated in place). Returns the
        readings taken (N,)."""
        p, f = self._pipe, self._fused
        imm = p.state.imm
        return self._nb.encoder_step(
            _c(t, float), _c(u, float), m, p.t_enc, p.cmd_t, p.cmd_u, p.drive, p.t_filter,
            p.has_estimate, p.u, p.s_hint, p._counts, imm.x, imm.P, imm.mu, f.enc, f.pred,
        )  # fmt: skip

    def gnss_step(self, t: np.ndarray, batch: GnssBatch) -> tuple:
        """The whole ``gnss`` event for an estimate held but for the filters it starts
        (``pipeline_nb.gnss_step``, in place). Returns (positions used (N,), filters to
        start (N,), any start, the fixes at the reference point (N, 3))."""
        p, f = self._pipe, self._fused
        st = p.state
        imm = st.imm
        return self._nb.gnss_step(
            _c(t, float), _c(batch.z, float), _c(batch.fix, np.int64), _c(batch.h_acc, float),
            _c(batch.heading_acc, float), _c(batch.arrived, np.bool_), p.t_gnss, p.t_filter,
            p.has_estimate, p.u, p.s_hint, p._counts, imm.x, imm.P, imm.mu, st.reject_run,
            st.last_fix, p.last_nis, p.last_dof, f.gnss, f.pred, f.upd, f.tab,
        )  # fmt: skip


__all__ = ["CompiledEvents"]
