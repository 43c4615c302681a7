"""Filter consistency: NEES against the true pose and NIS, with chi-square bounds.

A consistent filter's estimation error e with covariance P gives NEES = e' P^-1 e
~ chi2(dof); its innovations give NIS ~ chi2(dof) (Bar-Shalom, Li, Kirubarajan,
"Estimation with Applications to Tracking and Navigation", section 5.4).

From a recorded :class:`~orchardnav.sim.loop.TrialSeries`:
- position NEES (2 dof) from (x_est - x, y_est - y) and the 2x2 block cov_xx, cov_xy,
  cov_yy; heading NEES (1 dof) from wrap(theta_est - theta) and cov_thth. The recorded
  covariance has no x-theta cross terms, so the 3-D NEES cannot be formed: the two
  blocks are tested separately (each is exactly chi2 for a consistent filter, whatever
  the cross term).
- NIS as the estimator reported it (``nis`` with ``nis_dof`` components; epochs without
  an accepted measurement are NaN / 0 dof). Gated-out outliers are not in it.

Tests:
- **time average** over K samples: mean(NEES) against chi2.ppf([0.025, 0.975], K dof)/K
  (for NIS with varying dof: chi2 with sum(dof) degrees of freedom, divided by K). The
  samples of one run are strongly autocorrelated (the float bias has a 30 s time
  constant), so this bound is far too narrow for long runs: read ``ratio`` (mean /
  expected, 1 for a consistent filter; > 1 optimistic, < 1 pessimistic) alongside.
- **ensemble** (the textbook Monte Carlo test): at each time step the average over the
  N trials against chi2.ppf([0.025, 0.975], N dof)/N, and the fraction of time steps
  inside (about 95 % for a consistent filter).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from orchardnav._types import Array
from orchardnav.geometry.angles import wrap_angle


def chi2_bounds(dof: float, k: int, level: float = 0.95) -> tuple[float, float]:
    """Two-sided bounds of the average of k chi2(dof) samples: chi2.ppf(., k dof) / k."""
    from orchardnav.quantiles import chi2_ppf

    a = 0.5 * (1.0 - level)
    lo, hi = chi2_ppf([a, 1.0 - a], k * dof)
    return float(lo / k), float(hi / k)


def position_nees(e: Array, cxx: Array, cxy: Array, cyy: Array) -> Array:
    """NEES of 2-D errors e (K, 2) with covariance entries (K,) each; NaN where P is not PD."""
    e = np.asarray(e, dtype=float)
    det = cxx * cyy - cxy * cxy
    ok = (det > 0) & (cxx > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        q = (cyy * e[:, 0] ** 2 - 2 * cxy * e[:, 0] * e[:, 1] + cxx * e[:, 1] ** 2) / det
    return np.where(ok, q, np.nan)


def heading_nees(err: Array, var: Array) -> Array:
    """NEES of heading errors [rad] (wrapped here) with variances (K,)."""
    err = wrap_angle(np.asarray(err, dtype=float))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(var > 0, err * err / var, np.nan)


def series_nees(data: dict[str, Array]) -> tuple[Array, Array]:
    """Position and heading NEES (K,) of a recorded series (active samples only)."""
    m = data["active"] > 0
    e = np.stack([data["x_est"][m] - data["x"][m], data["y_est"][m] - data["y"][m]], axis=-1)
    pos = position_nees(e, data["cov_xx"][m], data["cov_xy"][m], data["cov_yy"][m])
    head = heading_nees(data["theta_est"][m] - data["theta"][m], data["cov_thth"][m])
    return pos, head


def average_test(values: Array, dof: float | Array, level: float = 0.95) -> dict[str, Any]:
    """Time-average test of NEES/NIS samples (NaN ignored). ``dof`` scalar or per sample."""
    v = np.asarray(values, dtype=float)
    d = np.broadcast_to(np.asarray(dof, dtype=float), v.shape)
    ok = np.isfinite(v) & (d > 0)
    v, d = v[ok], d[ok]
    k = int(v.size)
    if k == 0:
        nan = float("nan")
        return dict(mean=nan, expected=nan, ratio=nan, bounds=[nan, nan], inside=False, k=0)
    mean = float(v.mean())
    expected = float(d.mean())
    lo, hi = chi2_bounds(float(d.sum()) / k, k, level)
    return dict(
        mean=mean,
        expected=expected,
        ratio=mean / expected,
        bounds=[lo, hi],
        inside=bool(lo <= mean <= hi),
        verdict="consistent"
        if lo <= mean <= hi
        else ("optimistic" if mean > hi else "pessimistic"),
        k=k,
    )


def ensemble_test(runs: Sequence[Array], dof: float, level: float = 0.95) -> dict[str, Any]:
    """Monte Carlo test: per time step the average over the runs (common prefix length)
    against chi2 bounds with N dof; the fraction of steps inside and the mean of the
    ensemble average."""
    runs = [np.asarray(r, dtype=float) for r in runs if len(r)]
    if not runs:
        return dict(n_runs=0, steps=0, fraction_inside=float("nan"), mean=float("nan"))
    k = min(r.size for r in runs)
    mat = np.stack([r[:k] for r in runs])  # (N, K)
    avg = mat.mean(axis=0)  # NaN where a run has no valid sample
    use = np.isfinite(avg)
    n = len(runs)
    lo, hi = chi2_bounds(dof, n, level)
    inside = (avg >= lo) & (avg <= hi)
    return dict(
        n_runs=n,
        steps=int(use.sum()),
        bounds=[lo, hi],
        fraction_inside=float(np.mean(inside[use])) if use.any() else float("nan"),
        fraction_above=float(np.mean(avg[use] > hi)) if use.any() else float("nan"),
        mean=float(np.mean(avg[use])) if use.any() else float("nan"),
    )


def nis_samples(data: dict[str, Array]) -> tuple[Array, Array]:
    """Recorded NIS values and their dof at epochs where a measurement was used."""
    m = (data["active"] > 0) & np.isfinite(data["nis"]) & (data["nis_dof"] > 0)
    return data["nis"][m], data["nis_dof"][m]


def consistency(series: Sequence[Any], level: float = 0.95) -> dict[str, Any]:
    """Consistency of one estimator from its recorded trials (``TrialSeries`` list).

    Returns ``position_nees``, ``heading_nees`` and ``nis``, each with the pooled
    time-average test (all samples of all trials), the per-trial test ratios and, for
    NEES, the ensemble test across trials.
    """
    pos_runs, head_runs, nis_v, nis_d = [], [], [], []
    per_trial: list[dict[str, float]] = []
    for ser in series:
        p, h = series_nees(ser.data)
        v, d = nis_samples(ser.data)
        pos_runs.append(p)
        head_runs.append(h)
        nis_v.append(v)
        nis_d.append(d)
        per_trial.append(
            dict(
                trial=int(ser.trial),
                position_nees=average_test(p, 2, level)["ratio"],
                heading_nees=average_test(h, 1, level)["ratio"],
                nis=average_test(v, d, level)["ratio"],
            )
        )
    if not pos_runs:
        return {}
    cat = np.concatenate
    return dict(
        position_nees=dict(
            **average_test(cat(pos_runs), 2, level),
            ensemble=ensemble_test(pos_runs, 2, level),
        ),
        heading_nees=dict(
            **average_test(cat(head_runs), 1, level),
            ensemble=ensemble_test(head_runs, 1, level),
        ),
        nis=average_test(cat(nis_v), cat(nis_d), level),
        per_trial=per_trial,
    )
