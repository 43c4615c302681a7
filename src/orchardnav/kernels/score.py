"""The compiled twin of the simulator's scoring of one control period (``sim.loop``:
the projection of the truth and of the fix, the error, safety and GNSS statistics, the
end of the trials) as one kernel call (``score_nb.score_period``); the numpy code in
``sim.loop._step`` stays the reference (tests/test_bit_identity.py compares both)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from orchardnav.paths.path import Path

#: sim.loop._project_truth's window ahead of the hint [m]
WINDOW_AHEAD = 2.0


class CompiledScore:
    """The path's constants of the scoring kernel, and its call."""

    def __init__(self, path: Path) -> None:
        from orchardnav.kernels import score_nb
        from orchardnav.kernels.paths import padded_pair, path_table, sweep

        self._nb = score_nb
        self.path = path
        w = int(np.ceil((score_nb.WINDOW_BACK + WINDOW_AHEAD) / path.ds)) + 2
        self.pad32, x0, y0 = padded_pair(path, w)
        self.path_f = path_table(path)
        self.consts = (float(x0), float(y0), float(path.ds), w, len(path), float(path.length))
        self.sweep = sweep(path)
        lo, hi = path.leg_bounds()
        self.leg_lo, self.leg_hi = np.ascontiguousarray(lo, float), np.ascontiguousarray(hi, float)
        self._no_leg = np.zeros(1, dtype=np.intp)
        self._no_z = np.zeros((1, 3))
        self._no_fix = (np.zeros(1, dtype=np.bool_), np.zeros(1, dtype=np.int64))
        self._no_idx = np.zeros(1, dtype=np.intp)

    def __call__(
        self, t: float, dt: float, pose: np.ndarray, batch: object, s_true: np.ndarray,
        leg: np.ndarray | None, active: np.ndarray, status: np.ndarray, at_end: np.ndarray,
        acc: np.ndarray, counts: np.ndarray, departed: np.ndarray, prev_status: np.ndarray,
        fix_counts: np.ndarray, finished_at: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
        """One period's scoring (``score_nb.score_period``; the statistics' arrays
        updated in place). ``batch``: the period's ``GnssBatch`` or None; ``leg``: the
        navigators' legs (None on a path of one leg). Returns the projection's s, e_y,
        e_theta (3, 2 B or B: the truth's, then the fix's), the fix's lateral error (B,)
        and the trials still driving after t (B,)."""
        if batch is None:
            z, (arrived, fix), has = self._no_z, self._no_fix, False
        else:
            z, arrived, fix, has = batch.z, batch.arrived, batch.fix, True
        legs_on = leg is not None
        leg_i = np.minimum(leg, self.leg_lo.size - 1) if legs_on else self._no_leg
        args = (
            pose, z, arrived, fix, has, s_true, leg_i, legs_on, self.leg_lo, self.leg_hi,
            active, status, at_end, float(t), float(dt), self.path_f, self.pad32,
            *self.consts, *self.sweep, acc, counts, departed, prev_status, fix_counts,
            finished_at,
        )  # fmt: skip
        code, proj, ey_m, still, ties = self._nb.score_period(*args, False, self._no_idx)
        if code == 1:  # equally near samples: the KD tree's choice is the reference's
            need = np.flatnonzero(ties)
            gi = self.path._tree.query(np.column_stack([proj[0, need], proj[1, need]]))[1]
            g_idx = np.full(ties.size, -2, dtype=np.intp)
            g_idx[need] = np.asarray(gi, dtype=np.intp)
            code, proj, ey_m, still, ties = self._nb.score_period(*args, True, g_idx)
        return proj, ey_m, still
