"""Fuzzing: the property tests of tests/test_properties.py with many more examples.

    python benchmarks/fuzz.py                      # 5000 examples per property, random seed
    python benchmarks/fuzz.py --examples 20000 --seed 7 --only filters,nmea

Not part of CI (the suite runs the same properties with 50-200 derandomized examples).
Prints, per property and parameter, the examples tried, the time and the outcome; a
failure prints hypothesis' falsifying example and its ``@reproduce_failure`` blob, and the
exit code is 1.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import random
import sys
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _load(examples: int, seed: int):
    os.environ["ORCHARDNAV_FUZZ_EXAMPLES"] = str(examples)
    os.environ["ORCHARDNAV_FUZZ_SEED"] = str(seed)
    spec = importlib.util.spec_from_file_location(
        "fuzz_props", ROOT / "tests" / "test_properties.py"
    )
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


def _param_sets(fn):
    """pytest.mark.parametrize marks -> list of (id, kwargs) (cartesian product)."""
    sets = [("", {})]
    for mark in getattr(fn, "pytestmark", []):
        if mark.name != "parametrize":
            continue
        names = (
            [n.strip() for n in mark.args[0].split(",")]
            if isinstance(mark.args[0], str)
            else list(mark.args[0])
        )
        values = mark.args[1]
        ids = mark.kwargs.get("ids")
        new = []
        for pid, kw in sets:
            for i, v in enumerate(values):
                vals = v if len(names) > 1 else (v,)
                tag = ids[i] if ids else "-".join(str(x) for x in vals)
                new.append(
                    (
                        (pid + "-" if pid else "") + str(tag),
                        {**kw, **dict(zip(names, vals, strict=True))},
                    )
                )
        sets = new
    return sets


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--examples", type=int, default=5000, help="examples per property")
    ap.add_argument("--seed", type=int, default=None, help="hypothesis seed (default: random)")
    ap.add_argument("--only", default="", help="comma-separated substrings of property names")
    args = ap.parse_args()
    seed = args.seed if args.seed is not None else random.randrange(2**32)
    mod = _load(args.examples, seed)
    from hypothesis import seed as hseed

    only = [o for o in args.only.split(",") if o]
    props = [
        (n, f) for n, f in vars(mod).items() if n.startswith("test_") and hasattr(f, "hypothesis")
    ]
    print(f"fuzz: {args.examples} examples per property, seed {seed}, {len(props)} properties")
    failures = 0
    total = 0
    t_all = time.perf_counter()
    for name, fn in props:
        if only and not any(o in name for o in only):
            continue
        for pid, kwargs in _param_sets(fn):
            before = sum(mod.CALLS.values())
            t0 = time.perf_counter()
            try:
                hseed(seed)(fn)(**kwargs)
                outcome = "ok"
            except Exception as exc:  # a falsified property: report it, go on
                failures += 1
                outcome = "FAILED"
                msg = "".join(traceback.format_exception_only(type(exc), exc)).strip()
                print(f"  {name}[{pid}] FAILED:\n{msg}\n")
            tried = sum(mod.CALLS.values()) - before
            total += tried
            print(
                f"  {name}[{pid}]: {tried} cases in {time.perf_counter() - t0:.1f} s: {outcome}",
                flush=True,
            )
    wall = time.perf_counter() - t_all
    print(f"fuzz: {total} cases tried in {wall:.0f} s, {failures} failing properties (seed {seed})")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
