"""The methods compared in the closed loop: an estimator, a controller and their options.

``proposed``  IMM-EKF (three slip hypotheses, fix-aware noise, chi-square gating) +
              improved Stanley (preview curvature feed-forward, dynamic gains) + slip
              compensation of the sprocket commands.
``baseline``  single-model EKF (nominal slip, fixed measurement noise, no gating) +
              original Stanley (the paper's comparison).
``imm+stanley``, ``ekf+improved``  the two cross ablations.

Gains were tuned on seeds disjoint from the evaluation seeds with the same grid effort
for both families: see docs/tuning.md and benchmarks/tune_gains.py.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from orchardnav.control.stanley import ImprovedStanleyGains, StanleyGains
from orchardnav.errors import UserError
from orchardnav.estimation.tracked import EstimatorConfig, GnssNoise, SlipHypothesis


@dataclass(frozen=True)
class Method:
    """A complete estimator + controller combination."""

    name: str
    estimator: EstimatorConfig
    controller: str  # a name in orchardnav.control.registry.CONTROLLERS
    gains: Any  # that controller's gains (a frozen dataclass)
    slip_compensation: bool = False
    description: str = ""


# Tuned with benchmarks/tune_gains.py (seeds 100000-100003, vineyard; docs/tuning.md):
# baseline stage 1 Stanley k = 3.0, k_soft = 0.3; stage 2 sigma_pos = 0.1 m and 0.1 x the
# initial process noise (sigma_u 0.2 rad/s, q_add 2e-4/2e-4/1e-4).
BASELINE_EKF = EstimatorConfig(
    hypotheses=(SlipHypothesis("nominal", slip=0.03, sigma_u=0.02, q_add=(2e-5, 2e-5, 1e-5)),),
    sojourn_s=(1.0,),
    noise=GnssNoise(fix_aware=False, sigma_pos=0.1, sigma_heading=0.005),
    gate_prob=None,
    mu_floor=0.0,
)
# proposed: stage 1 k_e = 5.0, k_theta = 2.5; stage 2 float/DGPS/single accuracy
# inflation 3.0 and 0.3 x the initial process noise (the defaults of estimation.tracked).
PROPOSED_IMM = EstimatorConfig()
BASELINE_STANLEY = StanleyGains(k=3.0, k_soft=0.3)
PROPOSED_STANLEY = ImprovedStanleyGains(k_e=5.0, k_theta=2.5)


def _registry() -> dict[str, Method]:
    return {
        "proposed": Method(
            "proposed",
            PROPOSED_IMM,
            "improved",
            PROPOSED_STANLEY,
            slip_compensation=True,
            description="IMM-EKF + improved Stanley (feed-forward, dynamic gains)"
            " + slip compensation",
        ),
        "baseline": Method(
            "baseline",
            BASELINE_EKF,
            "stanley",
            BASELINE_STANLEY,
            description="single-model EKF + original Stanley (the paper's baseline)",
        ),
        "imm+stanley": Method(
            "imm+stanley",
            PROPOSED_IMM,
            "stanley",
            BASELINE_STANLEY,
            description="ablation: IMM-EKF + original Stanley",
        ),
        "ekf+improved": Method(
            "ekf+improved",
            BASELINE_EKF,
            "improved",
            PROPOSED_STANLEY,
            slip_compensation=False,
            description="ablation: single EKF + improved Stanley",
        ),
    }


METHODS: dict[str, Method] = _registry()


def get_methods(names: list[str]) -> list[Method]:
    """Methods by name; an unknown name is a one-line UserError listing the known ones."""
    out = []
    for n in names:
        if n not in METHODS:
            raise UserError(f"--methods: unknown method '{n}' (known: {', '.join(METHODS)})")
        out.append(METHODS[n])
    if len({m.name for m in out}) != len(out):
        raise UserError("--methods: a method is listed twice")
    return out


__all__ = ["METHODS", "Method", "get_methods", "replace"]
