"""Where a control period of the simulator goes: wrapped timers around the parts of
``sim.loop._step`` and around every compiled kernel it calls (docs/speed.md).

    python benchmarks/period_profile.py [--methods proposed] [--trials 6] [--json]

One closed loop of the vineyard route (the default run's scenario, every trial
recorded), after a one-trial loop that loads the kernels. Prints, per part, the seconds
of the run and the microseconds per control period: the navigators (``navigate``), the
sensors (``sense``), the world step (``drive``), the recording (``rec.add``), the rest of
``_step`` (the scoring and the loop), and each kernel's calls (``k.NAME``: dispatch,
boxing of its results and the kernel itself; they sit inside the parts above). The
timers cost about 1 us per wrapped call. Compare runs side by side: the machine's speed
changes.
"""

from __future__ import annotations

import argparse
import collections
import json
import time
from collections.abc import Callable
from typing import Any

#: the parts of a period (sim.loop) and the kernel modules whose calls are timed
PARTS = (("_Vehicles", "sense"), ("_Vehicles", "drive"), ("", "_navigate"), ("_Recorder", "add"))
KERNELS = {
    "world_nb": ("advance",),
    "vehicle_nb": ("encoder_speeds", "density"),
    "gnss_nb": ("gnss_epoch",),
    "score_nb": ("score_period",),
    "pipeline_nb": ("encoder_step", "gnss_step", "command_compiled"),
    "record_nb": ("vehicles_row", "method_row"),
    "imm_nb": ("outputs_rows",),
}


def _timed(f: Callable[..., Any], key: str, acc: collections.Counter) -> Callable[..., Any]:
    def w(*a: Any, **k: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return f(*a, **k)
        finally:
            acc[key] += time.perf_counter() - t0

    return w


def profile(methods: list[str], trials: int) -> dict[str, Any]:
    import importlib

    from orchardnav.kernels import use_numba
    from orchardnav.sim import loop
    from orchardnav.sim.methods import get_methods
    from orchardnav.sim.scenario import load_scenario

    sc = load_scenario("vineyard")
    meths = get_methods(methods, sc.methods)
    loop.run_closed_loop(sc, meths, [0], record={0})  # the kernels from their cache
    acc: collections.Counter = collections.Counter()
    for owner, name in PARTS:
        obj = getattr(loop, owner) if owner else loop
        setattr(obj, name, _timed(getattr(obj, name), name.strip("_"), acc))
    if use_numba():
        for mod_name, names in KERNELS.items():
            mod = importlib.import_module(f"orchardnav.kernels.{mod_name}")
            for n in names:
                if hasattr(mod, n):  # (an older commit may lack one)
                    setattr(mod, n, _timed(getattr(mod, n), f"k.{n}", acc))
    t0 = time.perf_counter()
    res = loop.run_closed_loop(sc, meths, list(range(trials)), record=set(range(trials)))
    total = time.perf_counter() - t0
    periods = max(len(s.data["t"]) for run in res.runs.values() for s in run.series.values())
    parts = {k: acc[k] for k in ("navigate", "sense", "drive", "add")}
    rest = total - sum(parts.values())
    rows = {**{("rec.add" if k == "add" else k): v for k, v in parts.items()}, "rest": rest}
    rows.update(sorted(((k, v) for k, v in acc.items() if k.startswith("k.")),
                       key=lambda kv: -kv[1]))  # fmt: skip
    return dict(
        methods=methods, trials=trials, periods=periods, total_s=total,
        kernels="numba" if use_numba() else "numpy",
        parts={k: dict(s=v, us_per_period=1e6 * v / periods) for k, v in rows.items()},
    )  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", default="proposed", help="comma-separated method names")
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    a = ap.parse_args()
    r = profile([m.strip() for m in a.methods.split(",") if m.strip()], a.trials)
    if a.json:
        print(json.dumps(r, indent=2))
        return
    print(f"{','.join(r['methods'])}: {r['trials']} trials, {r['periods']} control periods, "
          f"{r['total_s']:.2f} s ({r['kernels']})")  # fmt: skip
    for k, v in r["parts"].items():
        print(f"  {k:20s} {v['s']:7.3f} s {v['us_per_period']:8.1f} us/period")


if __name__ == "__main__":
    main()
