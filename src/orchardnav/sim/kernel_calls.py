"""The compiled kernels a method's closed loop calls, with their argument types (what
``kernels/signatures.txt`` records for ``kernels.warm``)."""

from __future__ import annotations

import dataclasses
import importlib
import pkgutil
from collections.abc import Sequence

from orchardnav.kernels.warm import format_types
from orchardnav.navigation.methods import get_methods
from orchardnav.sim.loop import run_closed_loop
from orchardnav.sim.scenario import load_scenario


def short_run(methods: Sequence[str], duration: float = 5.0) -> None:
    """A closed loop of ``methods`` on the vineyard scenario, ``duration`` [s], two
    trials (one recorded): what calls every kernel of the methods' runs."""
    sc = load_scenario("vineyard")
    sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=duration))
    run_closed_loop(sc, get_methods(list(methods)), [0, 1], record={0})


def record(methods: Sequence[str], duration: float = 5.0) -> list[tuple[str, str]]:
    """The entry kernels and argument types that a short closed loop of ``methods`` on
    the vineyard scenario calls, as ``(kernel, types)``, sorted. Run it in a fresh
    process whose cache holds them: a kernel compiled in the process also lists the
    kernels it calls."""
    import numba

    import orchardnav.kernels as pkg

    short_run(methods, duration)
    out = set()
    for info in pkgutil.iter_modules(pkg.__path__):
        if not info.name.endswith("_nb"):
            continue
        mod = importlib.import_module(f"{pkg.__name__}.{info.name}")
        for name, obj in vars(mod).items():
            mine = (
                isinstance(obj, numba.core.registry.CPUDispatcher)
                and obj.__module__ == mod.__name__
            )
            if mine:
                for sig in obj.signatures:
                    out.add((f"{mod.__name__}.{name}", format_types(sig)))
    return sorted(out)
