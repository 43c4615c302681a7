"""Quantiles of the chi-square and Student-t distributions, from ``scipy.special``.

The same numbers as ``scipy.stats.chi2.ppf`` and ``scipy.stats.t.ppf``: their ``_ppf``
is this arithmetic, and ``ppf``'s location 0 and scale 1 change no bit
(tests/test_quantiles.py compares them with ``==``). ``scipy.stats`` is not imported:
it takes 0.7-0.9 s, and every run needs the gates' thresholds and every summary a
confidence interval (docs/speed.md).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from orchardnav._types import Array


def chi2_ppf(p: ArrayLike, dof: ArrayLike) -> Array:
    """The ``p`` quantile of the chi-square distribution with ``dof`` degrees of freedom
    (NaN outside 0 <= p <= 1)."""
    from scipy.special import gammaincinv

    return 2 * gammaincinv(np.asarray(dof) / 2, np.asarray(p, dtype=float))


def t_ppf(p: ArrayLike, df: ArrayLike) -> Array:
    """The ``p`` quantile of Student's t distribution with ``df`` degrees of freedom."""
    from scipy.special import stdtrit

    return stdtrit(np.asarray(df, dtype=float), np.asarray(p, dtype=float))


__all__ = ["chi2_ppf", "t_ppf"]
