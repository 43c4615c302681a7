"""What a navigator is built from, as one value: the node, ``replay`` and a scenario share it.

:class:`NavigatorSetup` carries the path, the vehicle, the command limits, the integrity
parameters and the pipeline parameters (speed, control period, the antenna the navigator
believes in) plus the control rate; the simulator's scenarios turn into one with
:func:`orchardnav.sim.build.navigator_setup`, the node builds its
:class:`~orchardnav.runtime.Navigator` from it. :func:`gnss_only_method` is the method
of a navigator without encoders (``replay`` of a GNSS-only log, a node without encoders).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

#: Process noise [m^2/s, m^2/s, rad^2/s] of a navigator without encoders (gnss_only_method).
GNSS_ONLY_Q: tuple[float, float, float] = (0.5, 0.5, 0.05)


@dataclass(frozen=True)
class NavigatorSetup:
    """A navigator's configuration: ``path`` (a :class:`~orchardnav.paths.path.Path` in
    ENU m), ``vehicle`` (TrackedVehicleParams), ``limits`` (CommandLimits), ``integrity``
    (IntegrityParams), ``params`` (PipelineParams: speed [m/s], control period [s], lever
    arm [m], heading offset [rad]), ``rate_hz`` the control rate [Hz], ``speed`` [m/s]."""

    path: Any
    vehicle: Any
    limits: Any
    integrity: Any
    params: Any
    rate_hz: float
    speed: float


def gnss_only_method(method: Any, q_add: tuple[float, float, float] = GNSS_ONLY_Q) -> Any:
    """``method`` with every motion model's additive process noise set to ``q_add``.

    Without encoders the sprocket input is zero and the motion model cannot move the
    vehicle; a random-walk density of 0.5 m^2/s (about 0.22 m per 0.1 s epoch, enough for
    ~2 m/s) lets the position follow the fixes, and 0.05 rad^2/s lets a receiver heading
    be followed. Gating, fix-aware noise and the IMM structure stay as they are.
    """
    est = method.estimator
    hyps = tuple(replace(h, q_add=tuple(float(q) for q in q_add)) for h in est.hypotheses)
    return replace(method, name=f"{method.name}/gnss-only", estimator=replace(est, hypotheses=hyps))


__all__ = ["GNSS_ONLY_Q", "NavigatorSetup", "gnss_only_method"]
