"""Vehicle parameters (documented once; see docs/world-parameters.md for sources)."""

from __future__ import annotations

from typing import Annotated

from pydantic import ConfigDict, Field
from pydantic.dataclasses import dataclass

Pos = Annotated[float, Field(gt=0)]


@dataclass(config=ConfigDict(extra="forbid", frozen=True))
class TrackedVehicleParams:
    """Geometry and drive of a small rubber-track orchard chassis.

    Attributes:
        sprocket_radius: effective drive-sprocket (track pitch) radius r [m].
        track_gauge: centre-to-centre distance of the two tracks B [m].
        wheelbase_eq: equivalent wheelbase L_eq [m] mapping a steering angle to a
            yaw rate, omega = v tan(delta) / L_eq.
        max_sprocket_speed: sprocket speed saturation [rad/s].
        max_sprocket_accel: sprocket speed rate limit [rad/s^2].
        actuator_tau: first-order lag time constant of the drive [s].
        mass: vehicle mass [kg] (the world's terramechanics).
        track_width: width b of one track [m].
        contact_length: ground contact length L of a track [m].
        cg_height: height of the centre of gravity [m] (load transfer on a cross slope).

    The drive fields (``max_sprocket_*``, ``actuator_tau``) and the last four are the
    simulated world's truth; the navigator's encoder check uses its own drive model
    (``navigation.drive.DriveModel``), and no estimator reads mass or contact geometry.
    """

    sprocket_radius: Pos = 0.15
    track_gauge: Pos = 0.90
    wheelbase_eq: Pos = 1.0
    max_sprocket_speed: Pos = 20.0
    max_sprocket_accel: Pos = 15.0
    actuator_tau: Pos = 0.10
    mass: Pos = 450.0
    track_width: Pos = 0.18
    contact_length: Pos = 0.90
    cg_height: Pos = 0.45
