"""Typed results of a closed-loop run: per trial, per method (aggregate) and paired.

Frozen dataclasses with attributes; ``to_dict()`` gives exactly the JSON of ``orchardnav run
--json`` / ``summary.json`` (keys and their order are stable: tests/test_results.py compares
them with a copy taken before these types existed). Units: metres for lateral errors,
radians for heading errors, seconds for times.

    trial.lateral.rmse           # [m] RMSE of |e_y| against the truth
    trial.rejected.total         # position + heading + invalid measurements rejected
    agg = MethodAggregate.of(trials); agg.lateral.rmse_ci95

``TrialResult[...]`` (string keys) still reads the ``to_dict()`` form, for code written
before these types; new code reads attributes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

from orchardnav.metrics import mean_ci


class _Record:
    """``to_dict`` over the dataclass fields in order, nested records converted, ``None``
    (a field that does not apply) left out."""

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if v is None:
                continue
            out[f.name] = _plain(v)
        return out

    def __getitem__(self, key: str) -> Any:  # compatibility: the dict form's keys
        return self.to_dict()[key]


def _plain(v: Any) -> Any:
    if isinstance(v, _Record):
        return v.to_dict()
    if isinstance(v, Mapping):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, tuple | list):
        return [_plain(x) for x in v]
    return v


@dataclass(frozen=True)
class ErrorStats(_Record):
    """Statistics of |e| over one trial (specification §7); NaN and n = 0 without samples."""

    max: float
    min: float
    mean: float
    std: float  # population (ddof = 0)
    rmse: float
    signed_mean: float  # mean of e (not |e|)
    n: int

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ErrorStats:
        return cls(**{f.name: d[f.name] for f in fields(cls)})


@dataclass(frozen=True)
class HeadingStats(_Record):
    """|e_theta| over one trial [rad]: mean, std, max."""

    mean: float
    std: float
    max: float

    @classmethod
    def of(cls, s: Mapping[str, Any] | ErrorStats) -> HeadingStats:
        d = s.to_dict() if isinstance(s, ErrorStats) else s
        return cls(mean=d["mean"], std=d["std"], max=d["max"])


@dataclass(frozen=True)
class GnssCounts(_Record):
    """GNSS epochs of a trial and how many of each fix type (keys ``FixType.key``)."""

    epochs: int
    fix_types: Mapping[str, int]


@dataclass(frozen=True)
class SafetyCounts(_Record):
    """Departures (|e_y| > 0.5 m while GO), stops, and time spent SLOW / STOP [s]."""

    departures: int
    stops: int
    slow_s: float
    stop_s: float


@dataclass(frozen=True)
class RejectedCounts(_Record):
    """Measurements the navigator refused: gated positions and headings, non-finite
    values, implausible encoder readings."""

    position: int
    heading: int
    invalid: int
    encoder: int

    @property
    def total(self) -> int:
        """Rejected GNSS measurements: position + heading + invalid (not the encoders)."""
        return self.position + self.heading + self.invalid


@dataclass(frozen=True)
class TrialResult(_Record):
    """One trial of one method."""

    seed: int
    lateral: ErrorStats  # |e_y| against the truth [m]
    heading: HeadingStats  # |e_theta| against the truth [rad]
    lateral_measured: ErrorStats  # |e_y| of the GNSS fixes (a field test's view) [m]
    heading_measured: HeadingStats  # of the measured headings [rad]
    finished: bool  # the estimate reached the end of the path
    time_s: float  # when it finished, else the simulated time
    gnss: GnssCounts
    safety: SafetyCounts
    rejected: RejectedCounts


@dataclass(frozen=True)
class ErrorAggregate(_Record):
    """Across trials: the mean of the per-trial means (sd, 95 % Student-t CI), the mean
    per-trial std, the mean and largest per-trial maximum; for |e_y| also the mean per-trial
    RMSE (sd, CI, range) and the mean per-trial minimum (``None`` for headings)."""

    mean: float
    std: float
    mean_ci95: tuple[float, float]
    std_within_mean: float
    max_mean: float
    max_max: float
    rmse: float | None = None
    rmse_std: float | None = None
    rmse_ci95: tuple[float, float] | None = None
    rmse_range: tuple[float, float] | None = None
    min_mean: float | None = None

    @classmethod
    def of(cls, stats: Sequence[ErrorStats | HeadingStats]) -> ErrorAggregate:
        import numpy as np

        mc = mean_ci(np.array([s.mean for s in stats]))
        maxs = np.array([s.max for s in stats])
        kw: dict[str, Any] = dict(
            mean=mc["mean"],
            std=mc["std"],
            mean_ci95=mc["ci"],
            std_within_mean=float(np.nanmean([s.std for s in stats])),
            max_mean=float(np.nanmean(maxs)),
            max_max=float(np.nanmax(maxs)),
        )
        if isinstance(stats[0], ErrorStats):
            rmses = np.array([s.rmse for s in stats])  # type: ignore[union-attr]
            rc = mean_ci(rmses)
            kw.update(
                rmse=rc["mean"],
                rmse_std=rc["std"],
                rmse_ci95=rc["ci"],
                rmse_range=[float(np.nanmin(rmses)), float(np.nanmax(rmses))],
                min_mean=float(np.nanmean([s.min for s in stats])),  # type: ignore[union-attr]
            )
        return cls(**kw)


@dataclass(frozen=True)
class MethodAggregate(_Record):
    """The across-trial aggregate of one method (``summary.json`` ``methods.<m>.aggregate``)."""

    lateral: ErrorAggregate
    heading: ErrorAggregate
    lateral_measured: ErrorAggregate
    heading_measured: ErrorAggregate

    @classmethod
    def of(cls, trials: Sequence[TrialResult]) -> MethodAggregate:
        return cls(
            **{
                k: ErrorAggregate.of([getattr(t, k) for t in trials])
                for k in ("lateral", "heading", "lateral_measured", "heading_measured")
            }
        )


@dataclass(frozen=True)
class SafetyTotals(_Record):
    """Safety events summed over the trials of one method."""

    departures: int
    stops: int
    rejected_measurements: int
    stop_time_s: float
    slow_time_s: float

    @classmethod
    def of(cls, trials: Sequence[TrialResult]) -> SafetyTotals:
        return cls(
            departures=int(sum(t.safety.departures for t in trials)),
            stops=int(sum(t.safety.stops for t in trials)),
            rejected_measurements=int(sum(t.rejected.total for t in trials)),
            stop_time_s=float(sum(t.safety.stop_s for t in trials)),
            slow_time_s=float(sum(t.safety.slow_s for t in trials)),
        )


@dataclass(frozen=True)
class MethodSummary(_Record):
    """One method of a run: its trials, their aggregate and safety totals."""

    description: str
    trials: tuple[TrialResult, ...]
    aggregate: MethodAggregate
    safety: SafetyTotals
    rejected_measurements: int

    @classmethod
    def of(cls, description: str, trials: Sequence[TrialResult]) -> MethodSummary:
        safety = SafetyTotals.of(trials)
        return cls(
            description=description,
            trials=tuple(trials),
            aggregate=MethodAggregate.of(trials),
            safety=safety,
            rejected_measurements=safety.rejected_measurements,
        )


@dataclass(frozen=True)
class PairedReduction(_Record):
    """Paired RMSE reduction of a method against the reference, in percent.

    ``pct`` = 100 (mean(base) - mean(new)) / mean(base); ``per_trial_pct`` per trial, its
    mean and 95 % CI; ``wins`` = trials where the method's RMSE is lower.
    """

    pct: float
    per_trial_pct: tuple[float, ...]
    per_trial_mean_pct: float
    per_trial_ci95_pct: tuple[float, float]
    wins: int
    trials: int


__all__ = [
    "ErrorAggregate",
    "ErrorStats",
    "GnssCounts",
    "HeadingStats",
    "MethodAggregate",
    "MethodSummary",
    "PairedReduction",
    "RejectedCounts",
    "SafetyCounts",
    "SafetyTotals",
    "TrialResult",
]
