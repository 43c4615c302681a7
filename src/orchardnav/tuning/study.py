"""Optuna studies over a method's declared tunable parameters (``orchardnav tune``).

TPE, seeded. A study lives in Optuna storage: in memory (one worker, no ``--storage``), or
an RDB URL (``sqlite:///study.db`` on one machine; ``postgresql://user:pw@host/db`` for a
cluster, every worker pointing at the same URL) that makes it resumable and shareable.
``workers`` > 1 starts that many processes on the same storage (Optuna's own distributed
mode): the budget is split between them.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import time
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any

from orchardnav.errors import UserError

EDGE_FRACTION = 0.02  # a best value within 2 % of the range (log range if log) is on the edge


@dataclass(frozen=True)
class TuneSpec:
    """What a study tunes and on what (stored with the study; a resume must match)."""

    method: str
    scenarios: tuple[str, ...]  # scenario names/files; () = the tuning family
    seeds: tuple[int, ...]
    family_size: int
    sampler_seed: int

    def attrs(self) -> dict[str, Any]:
        return dict(
            method=self.method,
            scenarios=list(self.scenarios),
            seeds=list(self.seeds),
            family_size=self.family_size,
        )


def build_scenarios(spec: TuneSpec) -> list[Any]:
    """The scenarios a study scores on: the named ones, or the tuning family."""
    if spec.scenarios:
        from orchardnav.sim.scenario import load_scenario

        return [load_scenario(s) for s in spec.scenarios]
    from orchardnav.tuning.family import family

    return family(spec.seeds[0], spec.family_size)


def method_with(name: str, params: dict[str, float]) -> Any:
    """Method ``name``: its tuned defaults with ``params`` {tunable path: value} on top."""
    from orchardnav.navigation.config import apply_config, merge
    from orchardnav.navigation.methods import REFERENCE, TUNED, params_to_config

    cfg = merge({name: TUNED.get(name, {})}, {name: params_to_config(params)})[name]
    return apply_config(REFERENCE[name], cfg)


def _objective(spec: TuneSpec, scenarios: list[Any]):
    from orchardnav.navigation.methods import REFERENCE
    from orchardnav.tuning.objective import PENALTY_M, evaluate

    tunables = REFERENCE[spec.method].tunable

    def objective(trial: Any) -> float:
        params = {t.path: trial.suggest_float(t.path, t.low, t.high, log=t.log) for t in tunables}
        try:
            s = evaluate(method_with(spec.method, params), scenarios, list(spec.seeds))
        except Exception as exc:  # a configuration the controller cannot run: it loses
            trial.set_user_attr("error", f"{type(exc).__name__}: {exc}"[:200])
            return 2.0 * PENALTY_M + 1.0
        trial.set_user_attr("cpu_s", s.cpu_s)
        trial.set_user_attr("rmse_mean", s.rmse_mean)
        trial.set_user_attr("failed", s.failed)
        trial.set_user_attr("trials", s.trials)
        return s.value

    return objective


def _storage(url: str | None) -> Any:
    import optuna

    if url is None:
        return optuna.storages.InMemoryStorage()
    kw: dict[str, Any] = {}
    if url.startswith("sqlite"):
        kw["engine_kwargs"] = {"connect_args": {"timeout": 60}}
    try:
        return optuna.storages.RDBStorage(url, **kw)
    except Exception as exc:
        raise UserError(f"--storage {url}: cannot open: {type(exc).__name__}: {exc}") from None


def open_study(spec: TuneSpec, storage: Any, name: str, seed_offset: int = 0) -> Any:
    """Create or load the study ``name``; a stored study must have been tuning the same
    method on the same scenarios and seeds (one-line UserError otherwise)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        study_name=name, storage=storage, direction="minimize", load_if_exists=True
    )
    attrs = spec.attrs()
    old = study.user_attrs
    if old:
        for k, v in attrs.items():
            if old.get(k) != v:
                raise UserError(
                    f"study '{name}': stored {k} = {old.get(k)!r}, not {v!r} "
                    "(give another --study name or the same inputs)"
                )
    else:
        for k, v in attrs.items():
            study.set_user_attr(k, v)
    # seeded TPE; the seed moves on with the trials already stored so that a resumed
    # study does not redraw its first random points, and with the worker index
    n_done = len(study.trials)
    study.sampler = optuna.samplers.TPESampler(seed=spec.sampler_seed + 7919 * seed_offset + n_done)
    return study


def _worker(spec: TuneSpec, url: str, name: str, n_trials: int, index: int) -> None:
    """One worker process on shared RDB storage."""
    study = open_study(spec, _storage(url), name, seed_offset=index)
    study.optimize(_objective(spec, build_scenarios(spec)), n_trials=n_trials)


def run_study(
    spec: TuneSpec,
    budget: int,
    storage: str | None,
    workers: int,
    name: str,
    progress: Any = None,
) -> Any:
    """Run ``budget`` more trials (split over ``workers`` processes) and return the study.
    ``progress(done, total)`` is called as trials complete."""
    import optuna

    if workers > 1 and storage is None:
        raise UserError("--workers > 1 needs --storage (an RDB URL the workers share)")
    st = _storage(storage)
    study = open_study(spec, st, name)
    start = len(study.trials)
    target = start + budget
    if workers <= 1:
        cb = []
        if progress is not None:
            cb = [lambda s, t: progress(len(s.trials) - start, budget)]
        study.optimize(_objective(spec, build_scenarios(spec)), n_trials=budget, callbacks=cb)
        return study
    ctx = mp.get_context("spawn")
    shares = [budget // workers + (1 if i < budget % workers else 0) for i in range(workers)]
    procs = [
        ctx.Process(target=_worker, args=(spec, storage, name, n, i + 1), daemon=True)
        for i, n in enumerate(shares)
        if n > 0
    ]
    for p in procs:
        p.start()
    import signal

    def _stop(signum: int, frame: Any) -> None:  # SIGTERM: stop the workers too
        raise SystemExit(128 + signum)

    old = signal.signal(signal.SIGTERM, _stop)
    try:
        while any(p.is_alive() for p in procs):
            time.sleep(1.0)
            if progress is not None:
                done = len(study.get_trials(deepcopy=False, states=_finished(optuna)))
                progress(min(done - start, budget), budget)
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()
            p.join()
        signal.signal(signal.SIGTERM, old)
    bad = [p.exitcode for p in procs if p.exitcode != 0]
    if bad:
        raise UserError(f"tune: a worker exited with code {bad[0]}")
    study = open_study(spec, st, name)
    if len(study.trials) < target:
        raise UserError(f"tune: {len(study.trials)} trials stored, expected {target}")
    return study


def _finished(optuna: Any) -> tuple:
    s = optuna.trial.TrialState
    return (s.COMPLETE, s.FAIL, s.PRUNED)


def edge_hits(method: str, best: dict[str, float]) -> list[dict[str, Any]]:
    """Tunables whose best value lies within EDGE_FRACTION of a range end."""
    from orchardnav.navigation.methods import REFERENCE

    out = []
    for t in REFERENCE[method].tunable:
        v = best.get(t.path)
        if v is None:
            continue
        if t.log:
            f = (math.log(v) - math.log(t.low)) / (math.log(t.high) - math.log(t.low))
        else:
            f = (v - t.low) / (t.high - t.low)
        if f <= EDGE_FRACTION or f >= 1.0 - EDGE_FRACTION:
            out.append(
                dict(
                    param=t.path,
                    value=v,
                    low=t.low,
                    high=t.high,
                    edge="low" if f <= 0.5 else "high",
                )
            )
    return out


def best_toml(method: str, params: dict[str, float], header: str) -> str:
    """A methods file (``run --methods-file``, scenario ``[methods.NAME]``) of the best."""
    from orchardnav.navigation.methods import params_to_config
    from orchardnav.toml_text import toml_value

    cfg = params_to_config(params)
    lines = [f"# {ln}" for ln in header.splitlines()]
    for sec in ("gains", "estimator"):
        if sec in cfg:
            lines += ["", f'[methods."{method}".{sec}]']
            lines += [f"{k} = {toml_value(float(f'{v:.6g}'))}" for k, v in sorted(cfg[sec].items())]
    return "\n".join(lines) + "\n"


def write_outputs(study: Any, spec: TuneSpec, out: FsPath, plot: bool = True) -> dict[str, Any]:
    """best.toml, trials.csv, summary.json and convergence.png in ``out``; the summary."""
    import optuna

    out.mkdir(parents=True, exist_ok=True)
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not done:
        raise UserError("tune: no completed trial")
    best = min(done, key=lambda t: (t.value, t.number))
    params = {k: float(v) for k, v in best.params.items()}
    cpu = float(sum(t.user_attrs.get("cpu_s", 0.0) for t in done))
    edges = edge_hits(spec.method, params)
    summary = dict(
        method=spec.method,
        study=study.study_name,
        scenarios=list(spec.scenarios) or f"tuning family ({spec.family_size} members)",
        seeds=[spec.seeds[0], spec.seeds[-1]],
        trials=len(done),
        best_trial=best.number,
        best_value=float(best.value),
        best_rmse_mean=best.user_attrs.get("rmse_mean"),
        best_failed=best.user_attrs.get("failed"),
        best_params=params,
        edge_hits=edges,
        cpu_s=cpu,
    )
    header = (
        f"orchardnav tune --method {spec.method}: best of {len(done)} trials "
        f"(trial {best.number}), objective {best.value:.6g} m\n"
        f"seeds {spec.seeds[0]}-{spec.seeds[-1]}, "
        + (", ".join(spec.scenarios) if spec.scenarios else f"tuning family x {spec.family_size}")
    )
    (out / "best.toml").write_text(best_toml(spec.method, params, header), encoding="utf-8")
    keys = [t.path for t in _tunables(spec.method)]
    rows = ["number,value,rmse_mean,failed,cpu_s," + ",".join(keys)]
    for t in done:
        ua = t.user_attrs
        rows.append(
            ",".join(
                [str(t.number), f"{t.value:.6g}", f"{ua.get('rmse_mean', float('nan')):.6g}"]
                + [str(ua.get("failed", "")), f"{ua.get('cpu_s', 0.0):.3f}"]
                + [f"{t.params.get(k, float('nan')):.6g}" for k in keys]
            )
        )
    (out / "trials.csv").write_text("\n".join(rows) + "\n", encoding="utf-8")
    (out / "summary.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    if plot:
        convergence_plot([(t.number, t.value) for t in done], out / "convergence.png", spec.method)
    return summary


def _tunables(method: str) -> tuple:
    from orchardnav.navigation.methods import REFERENCE

    return REFERENCE[method].tunable


def convergence_plot(points: list[tuple[int, float]], path: FsPath, title: str) -> None:
    """Objective per trial and the best so far (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    pts = sorted(points)
    n = np.array([p[0] for p in pts])
    v = np.array([p[1] for p in pts])
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=100)
    ax.semilogy(n, v, ".", color="0.6", label="trial")
    ax.semilogy(n, np.minimum.accumulate(v), "-", color="C0", label="best so far")
    ax.set_xlabel("trial")
    ax.set_ylabel("objective [m]")
    ax.set_title(f"orchardnav tune --method {title}")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


__all__ = [
    "TuneSpec",
    "best_toml",
    "build_scenarios",
    "edge_hits",
    "method_with",
    "open_study",
    "run_study",
    "write_outputs",
]
