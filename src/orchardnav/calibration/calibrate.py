"""``calibrate(drive)``: kinematic fit + actuator fit -> :class:`CalibrationResult`.

Radius and slip: GNSS and encoders observe only the rolling radius ``rho = r (1 - i)`` of
each track, never ``r`` and a common slip ``i`` apart. The fit therefore estimates
``rho_l``, ``rho_r``; the nominal firm-ground slip is an assumption (default 0.03, the
estimator's "firm" hypothesis, so the estimator's nominal rolling radius equals the
calibrated one), and the vehicle file's ``sprocket_radius = mean(rho) / (1 - slip)``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from typing import Any

import numpy as np

from orchardnav._types import Array
from orchardnav.calibration.actuator import ActuatorFit, fit_actuator
from orchardnav.calibration.model import (
    PARAMETERS,
    UNITS,
    DriveData,
    FitOptions,
    KinematicFit,
    default_prior,
    fit_kinematics,
    residual_rms,
)
from orchardnav.vehicle.file import CalibrationInfo, VehicleFile
from orchardnav.vehicle.params import TrackedVehicleParams


@dataclass(frozen=True)
class Estimate:
    """One reported parameter: ``value`` and ``std`` are None when unobservable or held."""

    name: str
    value: float | None
    std: float | None
    unit: str
    status: str  # "observable", "unobservable", "held" (not estimated), "assumed", "derived"
    reason: str = ""

    @property
    def observable(self) -> bool:
        """True when the drive determined the parameter."""
        return self.status in ("observable", "derived")


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """Everything ``orchardnav calibrate`` reports (named attributes, SI units)."""

    kinematic: KinematicFit
    actuator: ActuatorFit | None
    nominal_slip: float
    base: VehicleFile
    source: str
    checks: dict[str, Any] = field(default_factory=dict)
    actuator_reason: str = ""

    # ------------------------------------------------------------------ estimates
    def estimates(self) -> list[Estimate]:
        """All parameters in report order (kinematic, derived, assumed, actuator)."""
        k = self.kinematic
        out = []
        for i, name in enumerate(PARAMETERS):
            ok = k.status[i] == "observable"
            reason = k.reasons.get(name, "")
            if k.status[i] == "held":
                reason = reason or "not estimated (held at the prior)"
            out.append(
                Estimate(
                    name,
                    float(k.value[i]) if ok else None,
                    float(k.std[i]) if ok else None,
                    UNITS[name],
                    k.status[i],
                    reason,
                )
            )
        r = self.sprocket_radius()
        out.append(
            Estimate(
                "sprocket_radius",
                r[0],
                r[1],
                "m",
                "derived" if r[0] is not None else "unobservable",
                "mean rolling radius / (1 - nominal slip)",
            )
        )
        out.append(
            Estimate(
                "nominal_slip",
                self.nominal_slip,
                None,
                "-",
                "assumed",
                "not observable apart from the radius (r (1 - i) is)",
            )
        )
        a = self.actuator
        for name, val, sd, ok in (
            (
                "actuator_tau",
                a.tau if a else None,
                a.std_tau if a else None,
                a.observable_tau if a else False,
            ),
            (
                "actuator_latency",
                a.latency if a else None,
                a.std_latency if a else None,
                a.observable_latency if a else False,
            ),
        ):
            if a is None:
                out.append(
                    Estimate(
                        name,
                        None,
                        None,
                        "s",
                        "held",
                        self.actuator_reason or "no commands recorded",
                    )
                )
            else:
                out.append(
                    Estimate(
                        name,
                        val if ok else None,
                        sd if ok else None,
                        "s",
                        "observable" if ok else "unobservable",
                        "" if ok else f"standard error {sd:.3g} s too large",
                    )
                )
        return out

    def estimate(self, name: str) -> Estimate:
        """The :class:`Estimate` called ``name``."""
        for e in self.estimates():
            if e.name == name:
                return e
        raise KeyError(name)

    def sprocket_radius(self) -> tuple[float | None, float | None]:
        """(value, std) [m] of mean(rho_l, rho_r) / (1 - nominal slip), None if unobservable."""
        k = self.kinematic
        if k.status[0] != "observable" or k.status[1] != "observable":
            return None, None
        c = k.cov[:2, :2]
        mean = 0.5 * (k.value[0] + k.value[1])
        sd = 0.5 * math.sqrt(max(c[0, 0] + c[1, 1] + 2 * c[0, 1], 0.0))
        f = 1.0 / (1.0 - self.nominal_slip)
        return float(mean * f), float(sd * f)

    def correlation(self) -> tuple[list[str], Array]:
        """Names and correlation matrix of the observable kinematic parameters."""
        k = self.kinematic
        idx = [i for i, s in enumerate(k.status) if s == "observable"]
        return [PARAMETERS[i] for i in idx], k.correlation()[np.ix_(idx, idx)]

    # ------------------------------------------------------------------ outputs
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (None for withheld values)."""
        names, corr = self.correlation()
        k = self.kinematic
        return {
            "source": self.source,
            "parameters": [asdict(e) | {"observable": e.observable} for e in self.estimates()],
            "correlation": {
                "parameters": names,
                "matrix": [[round(float(v), 6) for v in row] for row in corr],
            },
            "residual_rms": {
                "position_m": k.rms_position,
                "heading_rad": k.rms_heading,
                "encoder_rad_s": self.actuator.rms if self.actuator else None,
            },
            "fixes": k.n_fixes,
            "headings": k.n_headings,
            "windows": k.n_windows,
            "variance_factor": k.s2,
            "drive": self.checks,
        }

    def vehicle_file(self) -> VehicleFile:
        """The calibrated vehicle file: observable values replace those of ``base``."""
        b = self.base
        veh = asdict(b.vehicle)
        r, _ = self.sprocket_radius()
        if r is not None:
            veh["sprocket_radius"] = r
        ests = {e.name: e for e in self.estimates()}
        if ests["gauge"].value is not None:
            veh["track_gauge"] = ests["gauge"].value
        if ests["actuator_tau"].value is not None:
            veh["actuator_tau"] = ests["actuator_tau"].value
        ant = {
            k: getattr(b, k) for k in ("lever_forward", "lever_left", "heading_offset", "latency")
        }
        for key, name in (
            ("lever_forward", "lever_forward"),
            ("lever_left", "lever_left"),
            ("heading_offset", "heading_offset"),
            ("latency", "gnss_latency"),
        ):
            if ests[name].value is not None:
                ant[key] = ests[name].value
        ant["latency"] = max(ant["latency"], 0.0)
        names, corr = self.correlation()
        k = self.kinematic
        info = CalibrationInfo(
            source=self.source,
            created=datetime.now(UTC).isoformat(timespec="seconds"),
            nominal_slip=self.nominal_slip,
            radius_left=ests["radius_left"].value,
            radius_right=ests["radius_right"].value,
            actuator_latency=ests["actuator_latency"].value,
            residual_rms_position=_fin(k.rms_position),
            residual_rms_heading=_fin(k.rms_heading),
            residual_rms_encoder=self.actuator.rms if self.actuator else None,
            parameters=names,
            correlation=[[float(v) for v in row] for row in corr],
            value={e.name: e.value for e in ests.values() if e.value is not None},
            std={e.name: e.std for e in ests.values() if e.std is not None},
            observable={e.name: e.observable for e in ests.values()},
            reason={e.name: e.reason for e in ests.values() if e.reason},
        )
        return VehicleFile(vehicle=TrackedVehicleParams(**veh), calibration=info, **ant)


def _fin(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def prior_from(base: VehicleFile, nominal_slip: float) -> Array:
    """Initial values of :data:`PARAMETERS` from a vehicle file."""
    g = default_prior(base.vehicle.sprocket_radius, base.vehicle.track_gauge, nominal_slip)
    g[3:7] = [base.lever_forward, base.lever_left, base.heading_offset, base.latency]
    return g


def calibrate(
    data: DriveData,
    base: VehicleFile | None = None,
    nominal_slip: float = 0.03,
    options: FitOptions | None = None,
    encoder_model: str = "mean",
    checks: dict[str, Any] | None = None,
) -> CalibrationResult:
    """Calibrate from one drive; ``base`` gives the prior (default vehicle when None)."""
    base = base or VehicleFile()
    kin = fit_kinematics(data, prior_from(base, nominal_slip), options)
    act, why = None, ""
    if data.has_commands:
        try:
            act = fit_actuator(
                data.t_cmd,
                data.cmd_left,
                data.cmd_right,  # type: ignore[arg-type]
                data.t_enc,
                data.omega_left,
                data.omega_right,
                encoder_model=encoder_model,
                tau0=base.vehicle.actuator_tau,
            )
        except ValueError as exc:
            why = str(exc)
    return CalibrationResult(
        kinematic=kin,
        actuator=act,
        nominal_slip=nominal_slip,
        base=base,
        source=data.source,
        checks=dict(checks or {}),
        actuator_reason=why,
    )


_CHECK_KEYS = {
    "radius_left": ("radius_left", None),
    "radius_right": ("radius_right", None),
    "gauge": ("track_gauge", "vehicle"),
    "lever_forward": ("lever_forward", ""),
    "lever_left": ("lever_left", ""),
    "heading_offset": ("heading_offset", ""),
    "actuator_tau": ("actuator_tau", "vehicle"),
    "actuator_latency": ("actuator_latency", None),
}


def check_against(
    vf: VehicleFile,
    result: CalibrationResult,
    data: DriveData,
    options: FitOptions | None = None,
) -> dict[str, Any]:
    """Compare a second drive's calibration ``result`` with the file ``vf``.

    Per parameter: the difference and its size in units of the combined sigma
    sqrt(std_file^2 + std_drive^2); and the residual RMS of the second drive under the file's
    parameters (window poses fitted, nothing else) next to its own fit's.
    """
    cal = vf.calibration
    rows = []
    for e in result.estimates():
        if e.name not in _CHECK_KEYS:
            continue
        file_v = cal.value.get(e.name) if cal else None
        if file_v is None and cal is None:
            attr, where = _CHECK_KEYS[e.name]
            if where == "vehicle":
                file_v = getattr(vf.vehicle, attr)
            elif where == "":
                file_v = getattr(vf, attr)
        file_s = cal.std.get(e.name) if cal else None
        row: dict[str, Any] = {
            "name": e.name,
            "unit": e.unit,
            "file": file_v,
            "file_std": file_s,
            "drive": e.value,
            "drive_std": e.std,
            "diff": None,
            "sigmas": None,
        }
        if file_v is not None and e.value is not None:
            row["diff"] = e.value - file_v
            comb = math.hypot(file_s or 0.0, e.std or 0.0)
            row["sigmas"] = abs(row["diff"]) / comb if comb > 0 else None
        rows.append(row)
    g = prior_from(vf, cal.nominal_slip if cal else 0.03)
    if cal and cal.radius_left and cal.radius_right:
        g[0], g[1] = cal.radius_left, cal.radius_right
    rp, rh = residual_rms(data, g, options)
    worst = max((r["sigmas"] for r in rows if r["sigmas"] is not None), default=None)
    return {
        "parameters": rows,
        "max_sigmas": worst,
        "residual_rms_under_file": {"position_m": rp, "heading_rad": rh},
        "residual_rms_own_fit": {
            "position_m": result.kinematic.rms_position,
            "heading_rad": result.kinematic.rms_heading,
        },
    }


__all__ = ["CalibrationResult", "Estimate", "calibrate", "check_against", "prior_from"]
