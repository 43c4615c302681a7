"""``orchardnav run --bag``: one navigation record (ROS 2 bag, specification §11 topics) per
recorded trial, with the metadata a bit-for-bit replay needs (``/orchardnav/meta``)."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path as FsPath
from typing import Any

from orchardnav.sim.loop import LoopResult, TrialSeries, pipeline_params
from orchardnav.sim.scenario import Scenario

#: format tag of the metadata (a reader refuses other major versions)
META_FORMAT = "orchardnav-record/1"


def trial_meta(scenario: Scenario, method: str, series: TrialSeries) -> dict[str, Any]:
    """JSON-safe metadata of a recorded trial: what the navigator was configured with."""
    route = dataclasses.asdict(scenario.route)
    return {
        "format": META_FORMAT,
        "source": "orchardnav run",
        "scenario": scenario.name,
        "method": method,
        "seed": int(series.seed),
        "trial": int(series.trial),
        "route": route,
        "route_dir": os.path.abspath(scenario.source_dir),
        "vehicle": dataclasses.asdict(scenario.vehicle),
        "limits": dataclasses.asdict(scenario.limits),
        "integrity": dataclasses.asdict(scenario.integrity),
        "pipeline": dataclasses.asdict(pipeline_params(scenario)),
        "mode_names": list(series.mode_names),
    }


def write_run_bags(res: LoopResult, out: str | os.PathLike[str]) -> list[FsPath]:
    """``out/<method>_trial<i>.mcap`` for every recorded series of a run."""
    from orchardnav.io.bagwriter import write_trial_bag

    d = FsPath(out)
    d.mkdir(parents=True, exist_ok=True)
    files = []
    for name, run in res.runs.items():
        for n, ser in run.series.items():
            p = d / f"{name.replace('+', '_')}_trial{n}.mcap"
            meta = trial_meta(res.scenario, name, ser)
            files.append(write_trial_bag(ser, p, reference=res.path, meta=meta, overwrite=True))
    return files


__all__ = ["META_FORMAT", "trial_meta", "write_run_bags"]
