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
``proposed+slip``  issue 13: one EKF with the slip (i_l, i_r, alpha) and the GNSS bias as
              Gauss-Markov states + offset-free improved Stanley (slip-angle feed-forward,
              integral action) + slip compensation + traction control (speed and yaw-rate
              limit on the slip, a speed ramp; control/traction.py) (docs/estimation.md,
              docs/control.md).
``proposed+imu``  issue 13: ``proposed+slip`` with a z-axis rate gyro (``imu/data``): the
              same EKF with the gyro bias and an unmodelled yaw rate as two more states and
              the gyro reading as a measurement of the yaw rate (estimation/gyro_ekf.py).
              Not the paper's configuration (GNSS + encoders), which stays the default.
``ekf-robust``  a strong estimator baseline: a single EKF with chi-square (Mahalanobis)
              rejection and fix-type-aware noise, what a robot_localization user gets,
              + improved Stanley (docs/peers.md).

Each method declares its tunable parameters and their ranges (``tunable=``, next to its
definition below). The definitions here are the *reference*; the defaults in ``METHODS``
are the reference with the packaged tuned values applied (``navigation/tuned.toml``,
written by the equal-budget campaign of ``orchardnav tune``: docs/tuning.md). Scenario
``[methods.NAME]`` tables and ``--methods-file`` apply on top (navigation/config.py).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, replace
from importlib import resources
from typing import Any

from orchardnav.control.mpc import MpcGains
from orchardnav.control.offset_free import OffsetFreeStanleyGains
from orchardnav.control.pure_pursuit import PurePursuitGains
from orchardnav.control.stanley import (
    FrontAxleStanleyGains,
    ImprovedStanleyGains,
    PaperGains,
    StanleyGains,
)
from orchardnav.errors import UserError
from orchardnav.estimation.augmented import SlipBiasConfig
from orchardnav.estimation.gyro_ekf import SlipBiasGyroConfig
from orchardnav.estimation.tracked import (
    DEFAULT_HYPOTHESES,
    EstimatorConfig,
    GnssNoise,
    SlipHypothesis,
)
from orchardnav.navigation.config import apply_config, merge, parse_methods_table


@dataclass(frozen=True)
class Tunable:
    """One tunable parameter of a method: ``path`` is ``gains.FIELD`` or
    ``estimator.FIELD`` (a key of a ``[methods.NAME]`` table, navigation/config.py),
    searched in [low, high], on a log scale when ``log``."""

    path: str
    low: float
    high: float
    log: bool = False

    @property
    def section(self) -> str:
        return self.path.split(".", 1)[0]

    @property
    def key(self) -> str:
        return self.path.split(".", 1)[1]


def params_to_config(params: dict[str, float]) -> dict:
    """Tunable values {path: value} as one method table {"gains": {...}, ...}."""
    cfg: dict[str, dict] = {}
    for path, v in params.items():
        sec, key = path.split(".", 1)
        cfg.setdefault(sec, {})[key] = float(v)
    return cfg


#: ranges shared by several methods (log-scale: gains and noises span decades)
IMM_NOISE = (
    Tunable("estimator.inflation", 1.0, 30.0, log=True),  # float/DGPS/single accuracy x
    Tunable("estimator.process_noise", 0.03, 30.0, log=True),  # x the reference noise
)
FIXED_NOISE = (
    Tunable("estimator.sigma_pos", 0.01, 1.0, log=True),  # [m]
    Tunable("estimator.process_noise", 0.01, 100.0, log=True),
)
IMPROVED_GAINS = (
    Tunable("gains.k_e", 0.5, 50.0, log=True),  # [1/s]
    Tunable("gains.k_theta", 0.3, 10.0, log=True),
    Tunable("gains.preview_time", 0.0, 1.5),  # [s]
    Tunable("gains.sigma_ref", 0.01, 0.5, log=True),  # [m]
)
STANLEY_GAINS = (
    Tunable("gains.k", 0.3, 30.0, log=True),  # [1/s]
    Tunable("gains.k_soft", 0.05, 3.0, log=True),  # [m/s]
)


#: the longest ``Method.brief``: with a 20-character name, the listing fits 80 columns
BRIEF_MAX = 56


@dataclass(frozen=True)
class Method:
    """A complete estimator + controller combination."""

    name: str
    estimator: EstimatorConfig
    controller: str  # a name in orchardnav.control.registry.CONTROLLERS
    gains: Any  # that controller's gains (a frozen dataclass)
    slip_compensation: bool = False
    description: str = ""
    #: one line for ``orchardnav methods`` (at most BRIEF_MAX characters)
    brief: str = ""
    curvature_speed: bool = False  # slow down where the path needs > 70 % of the yaw-rate limit
    integrity_speed: bool = True  # the integrity monitor may slow down (it always may stop)
    tunable: tuple[Tunable, ...] = ()  # what `orchardnav tune` searches, with ranges
    # slip compensation with the mean of the two tracks' slip on both (the differential
    # part left to the feedback): per-track compensation with a *learned* differential slip
    # closes a loop through the estimator (docs/control.md, "Offset-free control")
    slip_compensation_common: bool = False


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
# each as for proposed/baseline; the grids and winners in docs/peers.md).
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
    tun = proposed.tunable
    no_preview = tuple(t for t in tun if t.key != "preview_time")
    no_dynamic = tuple(t for t in tun if t.key != "sigma_ref")  # sigma_ref: the schedule's
    variants = {
        "proposed-no-imm": (
            dict(estimator=one),
            "single EKF (the 'firm' model) with the same fix-aware noise and gating",
            "one EKF instead of the IMM",
        ),
        "proposed-no-ff": (
            dict(gains=replace(g, feedforward=False)),
            "no curvature feed-forward",
            "without the curvature feed-forward",
        ),
        "proposed-no-preview": (
            dict(gains=replace(g, preview_time=0.0), tunable=no_preview),
            "no preview",
            "without the preview",
        ),
        "proposed-no-dynamic": (
            dict(gains=replace(g, dynamic=False), tunable=no_dynamic),
            "no dynamic gains",
            "without the dynamic gains",
        ),
        "proposed-no-slipcomp": (
            dict(slip_compensation=False),
            "no slip compensation",
            "without the slip compensation",
        ),
    }
    return {
        name: replace(
            proposed,
            name=name,
            description=f"ablation: proposed, {desc}",
            brief=f"ablation: proposed, {brief}",
            **kw,
        )
        for name, (kw, desc, brief) in variants.items()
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
            brief="peer: IMM-EKF + regulated pure pursuit + slip comp.",
            tunable=(
                Tunable("gains.k_la", 0.05, 3.0, log=True),  # [s]
                Tunable("gains.l_min", 0.2, 2.0, log=True),  # [m]
                Tunable("gains.r_reg", 0.0, 10.0),  # [m], 0: off
                *IMM_NOISE,
            ),
        ),
        "mpc": Method(
            "mpc",
            PROPOSED_IMM,
            "mpc",
            PEER_MPC,
            slip_compensation=True,
            description="peer: IMM-EKF + LTV MPC (OSQP) + slip compensation",
            brief="peer: IMM-EKF + LTV MPC (OSQP) + slip compensation",
            tunable=(
                Tunable("gains.q_y", 1.0, 1.0e4, log=True),
                Tunable("gains.q_theta", 0.1, 300.0, log=True),
                Tunable("gains.r_rate", 1e-3, 1.0, log=True),
                *IMM_NOISE,
            ),
        ),
        "ekf-robust": Method(
            "ekf-robust",
            ROBUST_EKF,
            "improved",
            ROBUST_STANLEY,
            slip_compensation=False,
            description="peer: single EKF with chi-square rejection and fix-aware noise"
            " + improved Stanley",
            brief="peer: robust EKF (chi-square gate) + improved Stanley",
            tunable=(
                *IMPROVED_GAINS,
                Tunable("estimator.inflation", 1.0, 50.0, log=True),
                Tunable("estimator.process_noise", 0.01, 30.0, log=True),
            ),
        ),
    }


# proposed+slip (issue 13): slip and GNSS bias as states (one EKF, estimation/augmented.py)
# + the offset-free improved Stanley (slip-angle feed-forward, integral action with
# anti-windup; control/offset_free.py) + slip compensation with the estimated per-track
# slip + curvature speed limit. Gains: proposed's reference values, untuned (the lead tunes
# it with the same budget: docs/tuning.md).
SLIP_BIAS_EKF = SlipBiasConfig()
SLIP_STANLEY = OffsetFreeStanleyGains(k_e=5.0, k_theta=2.5, traction=True)
SLIP_TUNABLE = (
    *IMPROVED_GAINS,
    Tunable("gains.k_i", 0.01, 3.0, log=True),  # [rad/(m s)]
    # traction control (control/traction.py): the slow-down's onset and depth, the ramp
    Tunable("gains.slip_on", 0.05, 0.25),  # [-] slow-down onset (below slip_full 0.3)
    Tunable("gains.traction_min_factor", 0.05, 1.0),  # [-] 1: no slow-down
    Tunable("gains.max_accel", 0.1, 2.0, log=True),  # [m/s^2] speed ramp
    # the integrity monitor's 3-sigma lateral thresholds for this method [m] (reference:
    # the scenario's 0.15 / 0.25); capped below the 0.5 m row clearance (docs/faults.md)
    Tunable("gains.slow_sigma3", 0.15, 0.35),
    Tunable("gains.stop_sigma3", 0.25, 0.45),
    *IMM_NOISE,
    Tunable("estimator.slip_noise", 0.1, 10.0, log=True),  # x the slip prior's stds
    Tunable("estimator.slip_tau", 2.0, 100.0, log=True),  # [s]
    Tunable("estimator.bias_scale", 0.3, 3.0, log=True),  # x the GNSS bias stds
)


# proposed+imu (issue 13 item 4): proposed+slip + a yaw-rate gyro (ADIS16470 datasheet
# model, sensors/gyro.py); the same controller and reference gains; three more tunables
# for the gyro's noise, its bias walk and the unmodelled yaw rate (docs/estimation.md)
SLIP_GYRO_EKF = SlipBiasGyroConfig()
IMU_TUNABLE = (
    *SLIP_TUNABLE,
    Tunable("estimator.gyro_noise", 0.3, 100.0, log=True),  # x the datasheet white noise
    Tunable("estimator.gyro_walk", 0.1, 100.0, log=True),  # x the datasheet bias walk
    Tunable("estimator.yaw_disturbance", 0.1, 10.0, log=True),  # x sigma_d 0.01 rad/s
)


def uses_gyro(method: Method) -> bool:
    """Whether ``method``'s estimator fuses a yaw-rate gyro (the simulator then produces
    one, the node subscribes ``imu/data`` for it)."""
    return isinstance(method.estimator, SlipBiasGyroConfig)


def _slip_methods() -> dict[str, Method]:
    return {
        "proposed+slip": Method(
            "proposed+slip",
            SLIP_BIAS_EKF,
            "improved-offset-free",
            SLIP_STANLEY,
            slip_compensation=True,
            slip_compensation_common=True,
            curvature_speed=True,
            description="EKF with slip (i_l, i_r, alpha) and GNSS bias as states + offset-free"
            " improved Stanley (slip feed-forward, integral) + slip compensation + traction"
            " control",
            brief="EKF with slip and GNSS bias states + offset-free Stanley",
            tunable=SLIP_TUNABLE,
        ),
        "proposed+imu": Method(
            "proposed+imu",
            SLIP_GYRO_EKF,
            "improved-offset-free",
            SLIP_STANLEY,
            slip_compensation=True,
            slip_compensation_common=True,
            curvature_speed=True,
            description="proposed+slip with a yaw-rate gyro: gyro bias and unmodelled yaw"
            " rate as two more states, the gyro reading as a yaw-rate measurement",
            brief="proposed+slip with a yaw-rate gyro (imu/data)",
            tunable=IMU_TUNABLE,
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
            brief="IMM-EKF + improved Stanley + slip compensation",
            tunable=(*IMPROVED_GAINS, *IMM_NOISE),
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
            brief="the paper's method exactly: IMM-EKF + eq. (20)-(21)",
            # only what the paper leaves open: k_e, k_theta (not printed) and R, Q (not
            # given); the structure (no softening, no preview, fixed R, no gating, k_psi =
            # L_eq) stays as printed (docs/paper.md, docs/tuning.md)
            tunable=(
                Tunable("gains.k_e", 0.3, 30.0, log=True),
                Tunable("gains.k_theta", 0.1, 10.0, log=True),
                *FIXED_NOISE,
            ),
        ),
        "baseline": Method(
            "baseline",
            BASELINE_EKF,
            "stanley-front",
            BASELINE_FRONT_STANLEY,
            integrity_speed=False,
            description="single-model EKF + Hoffmann et al.'s Stanley on the front-axle point"
            " (the paper's baseline), constant speed",
            brief="the paper's baseline: EKF + Stanley on the front axle",
            tunable=(*STANLEY_GAINS, *FIXED_NOISE),
        ),
        "baseline-centre": Method(
            "baseline-centre",
            BASELINE_EKF,
            "stanley",
            BASELINE_STANLEY,
            description="the former 'baseline': single-model EKF + Stanley on the centre's"
            " cross-track error",
            brief="the former baseline: EKF + Stanley on the centre",
            tunable=(*STANLEY_GAINS, *FIXED_NOISE),
        ),
        "imm+stanley": Method(
            "imm+stanley",
            PROPOSED_IMM,
            "stanley-front",
            BASELINE_FRONT_STANLEY,
            description="ablation: IMM-EKF + original (front-axle) Stanley",
            brief="ablation: IMM-EKF + the baseline's Stanley",
            tunable=(*STANLEY_GAINS, *IMM_NOISE),
        ),
        "ekf+improved": Method(
            "ekf+improved",
            BASELINE_EKF,
            "improved",
            PROPOSED_STANLEY,
            slip_compensation=False,
            description="ablation: single EKF + improved Stanley",
            brief="ablation: single EKF + improved Stanley",
            # campaign 2 put k_e and sigma_pos on the low edges of the shared ranges
            # (0.536 of [0.5, 50], 0.0105 m of [0.01, 1]); widened and retuned
            tunable=(
                Tunable("gains.k_e", 0.05, 50.0, log=True),  # [1/s]
                *IMPROVED_GAINS[1:],
                Tunable("estimator.sigma_pos", 0.002, 1.0, log=True),  # [m]
                *FIXED_NOISE[1:],
            ),
        ),
    }


#: the reference definitions (the values written above, before any tuning)
REFERENCE: dict[str, Method] = _registry()
REFERENCE.update(_ablations(REFERENCE["proposed"]))
REFERENCE.update(_peers())
REFERENCE.update(_slip_methods())

#: what each ablation variant switches off: never inherited from proposed's tuned values
_ABLATION_FIXED = {
    "proposed-no-preview": ("preview_time",),
    "proposed-no-dynamic": ("dynamic",),
    "proposed-no-ff": ("feedforward",),
}
TUNED_FILE = "tuned.toml"


def _load_tuned() -> dict[str, dict]:
    """The packaged tuned values (navigation/tuned.toml), validated like any methods file."""
    res = resources.files("orchardnav.navigation").joinpath(TUNED_FILE)
    if not res.is_file():
        return {}
    data = tomllib.loads(res.read_text(encoding="utf-8"))
    return parse_methods_table(data.get("methods", {}), f"<package {TUNED_FILE}>", REFERENCE)


def _defaults(tuned: dict[str, dict]) -> dict[str, dict]:
    """Per method, the tuned table in effect: an ablation variant without its own tuned
    values takes proposed's (except the part it switches off)."""
    out = dict(tuned)
    for name in ABLATION_NAMES:
        if name in out or "proposed" not in tuned:
            continue
        base = {k: dict(v) if isinstance(v, dict) else v for k, v in tuned["proposed"].items()}
        for key in _ABLATION_FIXED.get(name, ()):
            base.get("gains", {}).pop(key, None)
        if name == "proposed-no-slipcomp":
            base.pop("slip_compensation", None)
        out[name] = base
    return out


TUNED: dict[str, dict] = _defaults(_load_tuned())
METHODS: dict[str, Method] = {n: apply_config(m, TUNED.get(n, {})) for n, m in REFERENCE.items()}


#: ``--methods-file`` tables of this process (set by the CLI): applied after a scenario's
_SESSION: dict[str, dict] = {}


def use_methods_file(path: str | None) -> dict[str, dict]:
    """Read and validate a methods file (``--methods-file``) and apply it to every
    :func:`get_methods` call of this process, after any scenario ``[methods.NAME]``
    tables; ``None`` clears it."""
    from orchardnav.navigation.config import load_methods_file

    _SESSION.clear()
    if path is not None:
        _SESSION.update(load_methods_file(path, REFERENCE))
    return dict(_SESSION)


def configured(overrides: dict[str, dict] | None = None) -> dict[str, Method]:
    """Every method with ``overrides`` (validated ``[methods.NAME]`` tables, later ones
    win per key) and then the ``--methods-file`` tables merged over the tuned defaults
    and applied to the reference."""
    if not overrides and not _SESSION:
        return METHODS
    cfg = merge(TUNED, overrides or {}, _SESSION)
    return {n: apply_config(m, cfg.get(n, {})) for n, m in REFERENCE.items()}


def get_methods(names: list[str], overrides: dict[str, dict] | None = None) -> list[Method]:
    """Methods by name; an unknown name is a one-line UserError listing the known ones.
    ``overrides``: method tables from a scenario or ``--methods-file`` (:func:`configured`)."""
    known = configured(overrides)
    out = []
    for n in names:
        if n not in known:
            raise UserError(f"--methods: unknown method '{n}' (known: {', '.join(known)})")
        out.append(known[n])
    if len({m.name for m in out}) != len(out):
        raise UserError("--methods: a method is listed twice")
    return out


__all__ = [
    "ABLATION_NAMES",
    "BASELINE_EKF",
    "BASELINE_FRONT_STANLEY",
    "BASELINE_STANLEY",
    "BRIEF_MAX",
    "METHODS",
    "PAPER_GAINS",
    "PAPER_IMM",
    "PEER_MPC",
    "PEER_NAMES",
    "PEER_PURE_PURSUIT",
    "PROPOSED_IMM",
    "PROPOSED_STANLEY",
    "REFERENCE",
    "ROBUST_EKF",
    "ROBUST_STANLEY",
    "SLIP_BIAS_EKF",
    "SLIP_GYRO_EKF",
    "SLIP_STANLEY",
    "TUNED",
    "Method",
    "Tunable",
    "configured",
    "get_methods",
    "params_to_config",
    "replace",
    "use_methods_file",
    "uses_gyro",
]
