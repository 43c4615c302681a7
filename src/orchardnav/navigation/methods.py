"""The methods compared in the closed loop: an estimator, a controller and their options.

``paper``     the paper's method exactly (docs/paper.md): its IMM-EKF (three slip
              hypotheses, fixed measurement noise, no gating) + eq. (20)-(21) as printed
              on the filter-corrected errors, constant speed, no preview, no softening,
              no slip compensation, no integrity slow-downs.
``proposed``  IMM-EKF (three slip hypotheses, fix-aware noise, chi-square gating) +
              improved Stanley (preview curvature feed-forward, dynamic gains) + slip
              compensation of the sprocket commands + curvature speed limit.
``baseline``  single-model EKF (nominal slip, fixed measurement noise, no gating) +
              Hoffmann et al.'s Stanley on a front-axle-equivalent point (the paper's
              comparison, at full strength), constant speed.
``baseline-centre``  the former ``baseline``: the same EKF + Stanley on the centre's
              cross-track error (no curvature handling), kept for old scripts.
``imm+stanley``, ``ekf+improved``  the two cross ablations.
``proposed-no-imm``, ``-no-ff``, ``-no-preview``, ``-no-dynamic``, ``-no-slipcomp``
              the proposed method with one part switched off (docs/benchmark.md).
``pure-pursuit``, ``mpc``  peer controllers (regulated pure pursuit; LTV MPC with OSQP)
              with the proposed estimator and slip compensation.
``ekf-robust``  a strong estimator baseline: a single EKF with chi-square (Mahalanobis)
              rejection and fix-type-aware noise, what a robot_localization user gets,
              + improved Stanley (docs/peers.md).

Gains were tuned on seeds disjoint from the evaluation seeds with the same grid effort
for both families: see docs/tuning.md and benchmarks/tune_gains.py.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

from orchardnav.control.mpc import MpcGains
from orchardnav.control.pure_pursuit import PurePursuitGains
from orchardnav.control.stanley import (
    FrontAxleStanleyGains,
    ImprovedStanleyGains,
    PaperGains,
    StanleyGains,
)
from orchardnav.errors import UserError
from orchardnav.estimation.tracked import (
    DEFAULT_HYPOTHESES,
    EstimatorConfig,
    GnssNoise,
    SlipHypothesis,
)


@dataclass(frozen=True)
class Method:
    """A complete estimator + controller combination."""

    name: str
    estimator: EstimatorConfig
    controller: str  # a name in orchardnav.control.registry.CONTROLLERS
    gains: Any  # that controller's gains (a frozen dataclass)
    slip_compensation: bool = False
    description: str = ""
    curvature_speed: bool = False  # slow down where the path needs > 70 % of the yaw-rate limit
    integrity_speed: bool = True  # the integrity monitor may slow down (it always may stop)


# Tuned with benchmarks/tune_gains.py (seeds 100000-100003, vineyard; docs/tuning.md):
# baseline stage 1 Stanley k = 3.0, k_soft = 0.3; stage 2 sigma_pos = 0.1 m and 0.1 x the
# initial process noise (sigma_u 0.2 rad/s, q_add 2e-4/2e-4/1e-4).
BASELINE_EKF = EstimatorConfig(
    hypotheses=(SlipHypothesis("nominal", slip=0.03, sigma_u=0.02, q_add=(2e-5, 2e-5, 1e-5)),),
    sojourn_s=(1.0,),
    noise=GnssNoise(fix_aware=False, sigma_pos=0.1, sigma_heading=0.005),
    gate_prob=None,
    mu_floor=0.0,
    encoder_tolerance=None,  # the paper's EKF takes the encoders as they come
)
# proposed: stage 1 k_e = 5.0, k_theta = 2.5; stage 2 float/DGPS/single accuracy
# inflation 3.0 and 0.3 x the initial process noise (the defaults of estimation.tracked).
PROPOSED_IMM = EstimatorConfig()
BASELINE_STANLEY = StanleyGains(k=3.0, k_soft=0.3)
# Hoffmann et al.'s Stanley on the front-axle-equivalent point L_eq ahead: k and k_soft
# are the centre variant's tuned values, not yet retuned (equal-budget retuning: issue 11
# part 2); yaw-rate damping off (an option: FrontAxleStanleyGains.k_yaw_damping).
BASELINE_FRONT_STANLEY = FrontAxleStanleyGains(k=3.0, k_soft=0.3)

# paper: the paper's IMM-EKF. The paper gives the model structure (state, input, slip
# parameters, H = I), not the bank, the transition matrix or R: the bank and the dwell
# times are orchardnav's (DEFAULT_HYPOTHESES, 20/10/5 s); R is fixed (the paper adapts
# nothing to the fix type; the baseline EKF's sigma_pos 0.1 m, sigma_theta 0.005 rad, so
# that paper and baseline differ only in IMM vs EKF and the control law); no gating,
# re-acquisition, fix-upgrade inflation or encoder check (the paper has none).
PAPER_IMM = EstimatorConfig(
    hypotheses=DEFAULT_HYPOTHESES,
    noise=GnssNoise(fix_aware=False, sigma_pos=0.1, sigma_heading=0.005),
    gate_prob=None,
    reacquire_after=None,
    inflate_on_fix_upgrade=False,
    encoder_tolerance=None,
)
# eq. (20)-(21): k_e, k_theta are not given by the paper; these are the proposed method's
# tuned gains at 1 m/s (k_e = 5 / (k_soft 0.5 + v 1.0), k_theta = 2.5), untuned for paper.
PAPER_GAINS = PaperGains(k_e=5.0 / 1.5, k_theta=2.5)
PROPOSED_STANLEY = ImprovedStanleyGains(k_e=5.0, k_theta=2.5)


# --- peers: tuned with benchmarks/tune_peers.py (seeds 100000-100003, vineyard, 27 configs
# each as for proposed/baseline; docs/peers.md, benchmarks/tune_peers_result.json.txt).
# pure pursuit: stage 1 k_la = 0.6 s (L_d 0.6 m at 1 m/s; 0.5 m oscillates), regulation
# off (r_reg = 0: shortening L_d in the 2.5 m turns pushed it towards that limit);
# stage 2 inflation 3.0, noise x 0.3: the proposed estimator unchanged. Tuning RMSE 0.0153 m.
PEER_PURE_PURSUIT = PurePursuitGains(k_la=0.6, l_min=0.5, l_max=5.0, r_reg=0.0)
# MPC: stage 1 q_y = 300, q_theta = 3 (r = 1, r_rate = 0.02, 20 stages of 0.1 s; flat in
# q_theta); stage 2 inflation 3.0, noise x 0.3: the proposed estimator. Tuning RMSE 0.0153 m.
PEER_MPC = MpcGains(q_y=300.0, q_theta=3.0)
# ekf-robust: one nominal-slip model, the reported accuracy x inflation per fix type
# (the NavSatFix covariance a driver publishes), Mahalanobis rejection; no IMM, no
# re-acquisition logic and no fix-upgrade inflation (robot_localization has neither).
# Its one model must absorb every unmodelled slip (the IMM has soft and turn-skid models
# for that): with the firm model's noise (or 1-3 x its initial guess) the gate locks the
# filter out in the headland turns (2600-6500 rejected epochs per vineyard trial).
# Tuned (benchmarks/tune_peers.py, docs/peers.md): the best configuration of the three
# bracketing runs on the tuning seeds: improved Stanley k_e = 12, k_theta = 4; inflation
# 8 for float/DGPS/single; process noise 30 x the firm model's initial guess (sigma_u
# 0.1 rad/s, q_add 1e-4/1e-4/5e-5). Tuning RMSE 0.0132 m.
ROBUST_EKF = EstimatorConfig(
    hypotheses=(SlipHypothesis("nominal", slip=0.03, sigma_u=3.0, q_add=(3e-3, 3e-3, 1.5e-3)),),
    sojourn_s=(1.0,),
    noise=GnssNoise(fix_aware=True, inflation=(1.0, 8.0, 8.0, 8.0, 1.0)),
    gate_prob=0.9995,
    mu_floor=0.0,
    reacquire_after=None,
    inflate_on_fix_upgrade=False,
    encoder_tolerance=None,
)
ROBUST_STANLEY = ImprovedStanleyGains(k_e=12.0, k_theta=4.0)


def _ablations(proposed: Method) -> dict[str, Method]:
    """The proposed method with one part switched off at a time (everything else equal)."""
    est, g = proposed.estimator, proposed.gains
    firm = (est.hypotheses[0],)
    one = replace(est, hypotheses=firm, sojourn_s=(est.sojourn_s[0],))
    variants = {
        "proposed-no-imm": (
            dict(estimator=one),
            "single EKF (the 'firm' model) with the same fix-aware noise and gating",
        ),
        "proposed-no-ff": (
            dict(gains=replace(g, feedforward=False)),
            "no curvature feed-forward",
        ),
        "proposed-no-preview": (dict(gains=replace(g, preview_time=0.0)), "no preview"),
        "proposed-no-dynamic": (dict(gains=replace(g, dynamic=False)), "no dynamic gains"),
        "proposed-no-slipcomp": (dict(slip_compensation=False), "no slip compensation"),
    }
    return {
        name: replace(proposed, name=name, description=f"ablation: proposed, {desc}", **kw)
        for name, (kw, desc) in variants.items()
    }


def _peers() -> dict[str, Method]:
    return {
        "pure-pursuit": Method(
            "pure-pursuit",
            PROPOSED_IMM,
            "pure-pursuit",
            PEER_PURE_PURSUIT,
            slip_compensation=True,
            description="peer: IMM-EKF + regulated pure pursuit + slip compensation",
        ),
        "mpc": Method(
            "mpc",
            PROPOSED_IMM,
            "mpc",
            PEER_MPC,
            slip_compensation=True,
            description="peer: IMM-EKF + LTV MPC (OSQP) + slip compensation",
        ),
        "ekf-robust": Method(
            "ekf-robust",
            ROBUST_EKF,
            "improved",
            ROBUST_STANLEY,
            slip_compensation=False,
            description="peer: single EKF with chi-square rejection and fix-aware noise"
            " + improved Stanley",
        ),
    }


#: the peer methods and the ablations, by name (subsets of METHODS)
PEER_NAMES = ("pure-pursuit", "mpc", "ekf-robust")
ABLATION_NAMES = (
    "proposed-no-imm",
    "proposed-no-ff",
    "proposed-no-preview",
    "proposed-no-dynamic",
    "proposed-no-slipcomp",
)


def _registry() -> dict[str, Method]:
    return {
        "proposed": Method(
            "proposed",
            PROPOSED_IMM,
            "improved",
            PROPOSED_STANLEY,
            slip_compensation=True,
            curvature_speed=True,
            description="IMM-EKF + improved Stanley (feed-forward, dynamic gains)"
            " + slip compensation",
        ),
        "paper": Method(
            "paper",
            PAPER_IMM,
            "paper",
            PAPER_GAINS,
            slip_compensation=False,
            curvature_speed=False,
            integrity_speed=False,
            description="the paper's method: IMM-EKF + eq. (20)-(21) as printed, constant speed",
        ),
        "baseline": Method(
            "baseline",
            BASELINE_EKF,
            "stanley-front",
            BASELINE_FRONT_STANLEY,
            integrity_speed=False,
            description="single-model EKF + Hoffmann et al.'s Stanley on the front-axle point"
            " (the paper's baseline), constant speed",
        ),
        "baseline-centre": Method(
            "baseline-centre",
            BASELINE_EKF,
            "stanley",
            BASELINE_STANLEY,
            description="the former 'baseline': single-model EKF + Stanley on the centre's"
            " cross-track error",
        ),
        "imm+stanley": Method(
            "imm+stanley",
            PROPOSED_IMM,
            "stanley-front",
            BASELINE_FRONT_STANLEY,
            description="ablation: IMM-EKF + original (front-axle) Stanley",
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
METHODS.update(_ablations(METHODS["proposed"]))
METHODS.update(_peers())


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


__all__ = [
    "ABLATION_NAMES",
    "BASELINE_EKF",
    "BASELINE_FRONT_STANLEY",
    "BASELINE_STANLEY",
    "METHODS",
    "PAPER_GAINS",
    "PAPER_IMM",
    "PEER_MPC",
    "PEER_NAMES",
    "PEER_PURE_PURSUIT",
    "PROPOSED_IMM",
    "PROPOSED_STANLEY",
    "ROBUST_EKF",
    "ROBUST_STANLEY",
    "Method",
    "get_methods",
    "replace",
]
