"""Tracked (skid-steer) vehicle kinematics with slip."""

from orchardnav.vehicle.kinematics import (
    body_velocity,
    jac_input,
    jac_state,
    step,
)
from orchardnav.vehicle.params import TrackedVehicleParams

__all__ = [
    "TrackedVehicleParams",
    "body_velocity",
    "jac_input",
    "jac_state",
    "step",
]
