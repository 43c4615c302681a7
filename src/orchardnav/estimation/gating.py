"""Chi-square innovation gating on blocks of measurement components."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from orchardnav._types import Array
from orchardnav.estimation.ordered import osum, solve
from orchardnav.quantiles import chi2_ppf


def chi2_threshold(prob: float, dof: int) -> float:
    """The ``prob`` quantile of the chi-square distribution with ``dof`` degrees of freedom."""
    return float(chi2_ppf(prob, dof))


def block_nis(nu: Array, S: Array, idx: Sequence[int], ordered: bool = False) -> Array:
    """NIS nu_b^T S_bb^-1 nu_b of the sub-vector ``idx`` over leading axes (``ordered``:
    solved and summed in the compiled kernels' order, ``estimation.ordered``; else LAPACK
    and numpy's sum)."""
    ix = np.asarray(idx)
    nb = nu[..., ix]
    Sb = S[..., ix[:, None], ix[None, :]]
    if ordered:
        return osum(nb * solve(Sb, nb))
    w = np.linalg.solve(Sb, nb[..., None])[..., 0]
    return np.sum(nb * w, axis=-1)


def gate(
    nu: Array,
    S: Array,
    mask: Array,
    blocks: Sequence[Sequence[int]],
    thresholds: Sequence[float],
    ordered: bool = False,
) -> tuple[Array, Array]:
    """Drop blocks whose NIS exceeds the threshold for every model.

    Args:
        nu: innovations (N, r, m); S: innovation covariances (N, r, m, m).
        mask: (N, m) components present; blocks: index lists (e.g. [[0, 1], [2]]).
        thresholds: chi-square gate per block.
        ordered: see :func:`block_nis`.

    Returns:
        (mask after gating, rejected (N, n_blocks) booleans).
    """
    out = mask.copy()
    rejected = np.zeros((mask.shape[0], len(blocks)), dtype=bool)
    for b, (idx, thr) in enumerate(zip(blocks, thresholds, strict=True)):
        present = np.all(mask[:, idx], axis=-1)
        d = block_nis(nu, S, idx, ordered)  # (N, r)
        bad = present & np.all(d > thr, axis=-1)
        rejected[:, b] = bad
        out[:, idx] &= ~bad[:, None]
    return out, rejected
