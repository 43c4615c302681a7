"""Seeds, once and for all (docs/tuning.md).

Evaluation seeds are 0-99,999: every number in a table, a test threshold or a paper
comparison comes from them. Tuning seeds are >= 100,000: everything that chooses a gain,
a noise level or a grid winner runs on them, and a tool that tunes refuses evaluation
seeds (:func:`require_tuning_seeds`), so no reported number was ever fitted to.
"""

from __future__ import annotations

from collections.abc import Iterable

from orchardnav.errors import UserError

#: the largest evaluation seed; tuning seeds start at TUNING_SEED_MIN
EVALUATION_SEED_MAX = 99_999
TUNING_SEED_MIN = 100_000


def is_tuning_seed(seed: int) -> bool:
    """True for a tuning seed (>= 100,000)."""
    return int(seed) >= TUNING_SEED_MIN


def require_tuning_seeds(seeds: Iterable[int], tool: str = "tuning") -> list[int]:
    """The seeds as a list; a one-line UserError if any is an evaluation seed (< 100,000)."""
    out = [int(s) for s in seeds]
    bad = [s for s in out if not is_tuning_seed(s)]
    if bad:
        raise UserError(
            f"{tool}: seed {bad[0]} is an evaluation seed (0-{EVALUATION_SEED_MAX:,}); "
            f"tune on seeds >= {TUNING_SEED_MIN:,} (docs/tuning.md)"
        )
    if not out:
        raise UserError(f"{tool}: no tuning seeds given")
    return out


__all__ = [
    "EVALUATION_SEED_MAX",
    "TUNING_SEED_MIN",
    "is_tuning_seed",
    "require_tuning_seeds",
]
