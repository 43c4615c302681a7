"""Traction control: less speed and yaw rate while a track slips, a speed ramp.

A track spins when its thrust demand exceeds what the soil can carry (world: the
Janosi-Hanamoto relation saturates at F_max; the demand per track is rolling resistance +
grade + m a / 2 + the turning moment / B). The navigator cannot lower the grade, but it
can lower the two parts it commands: the acceleration (a speed ramp) and the turning
moment (the yaw rate), and it can stop feeding a spin (the slip compensation speeds a
slipping track up by 1 / (1 - i)). Three pure laws, used by ``proposed+slip``
(``OffsetFreeStanleyGains.traction``; docs/control.md, "Traction control"):

1. **Slip factor.** With the estimated slip i_hat = max(|i_l|, |i_r|) [-]

       f = 1 - (1 - f_min) clip((i_hat - i_on) / (i_full - i_on), 0, 1)

   is 1 below i_on, falls linearly to f_min at i_full and stays there. The speed command
   and the yaw-rate limit are both scaled: v <= f v_cmd, |omega| <= max(f, f_yaw)
   omega_max, so the radius v / omega (and with it the world's turning moment) does not
   shrink, while the heading loop keeps the authority f_yaw omega_max at a crawl.
2. **Speed ramp.** v_k <= v_{k-1} + a_max dt (start and SLOW -> GO steps); a decrease is
   never limited (a stop stays immediate).
   The slip that feeds f is the larger of the estimated track slip and the *apparent*
   slip of the yaw-rate deficit (below): a spinning track is often not in the estimate
   (the slip prior's sigma is 0.05, a spin is 0.95; the heading that would show it is
   gated out), but the vehicle turning against the command shows it at once.
2b. **Apparent slip.** A slip difference di between the tracks turns the vehicle at
   about v di / B away from the command, so with the estimated yaw rate w_hat (the
   filter's heading differenced over the control period, low-passed with time constant
   tau_w) i_app = B |w_cmd,prev - w_hat| / max(v, v_min).
3. **Compensation cap.** The slip used by the sprocket mapping is clipped to i_comp: a
   track that slips more is not sped up further.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from orchardnav._types import Array


class TractionGains(Protocol):
    """The traction-control fields of a gains class (``OffsetFreeStanleyGains``)."""

    traction: bool
    slip_on: float  # [-] estimated slip where the slow-down starts
    slip_full: float  # [-] estimated slip where it reaches f_min
    traction_min_factor: float  # [-] f_min
    yaw_min_factor: float  # [-] floor of the yaw-rate limit's factor
    max_accel: float  # [m/s^2] speed ramp
    slip_comp_max: float  # [-] cap of the slip compensation
    yaw_tau: float  # [s] low-pass time constant of the estimated yaw rate


V_MIN = 0.2  # [m/s] speed floor of the apparent-slip division


def slip_factor(
    slip: Array | None, g: TractionGains, apparent: Array | float = 0.0
) -> Array | float:
    """The factor f (N,) of the module docstring for the estimated slip (N, >=2) [-] and
    the apparent slip (N,) [-] (the estimated slip taken as 0 where unknown)."""
    if slip is None:
        i_hat = np.asarray(apparent, dtype=float)
    else:
        i_hat = np.max(np.abs(np.nan_to_num(np.asarray(slip)[..., :2])), axis=-1)
        i_hat = np.maximum(i_hat, np.nan_to_num(apparent))
    span = max(g.slip_full - g.slip_on, 1e-9)
    x = np.clip((i_hat - g.slip_on) / span, 0.0, 1.0)
    return 1.0 - (1.0 - g.traction_min_factor) * x


def apparent_slip(w_prev: Array, w_hat: Array, v: Array, gauge: float) -> Array:
    """Apparent track slip difference (N,) [-] of a yaw-rate deficit: B |w_prev - w_hat| /
    max(|v|, V_MIN), w_prev the previous yaw-rate command and w_hat the estimated yaw rate
    [rad/s], v the speed command [m/s], B the track gauge [m]."""
    return gauge * np.abs(w_prev - w_hat) / np.maximum(np.abs(v), V_MIN)


def yaw_rate_lowpass(w_hat: Array, w_raw: Array, dt: float, tau: float) -> Array:
    """First-order low pass (N,) [rad/s] of the raw yaw-rate estimate: w + (1 - exp(-dt /
    tau)) (w_raw - w)."""
    k = 1.0 - np.exp(-dt / max(tau, 1e-6))
    return w_hat + k * (w_raw - w_hat)


def ramp_speed(v: Array, v_prev: Array, dt: float, a_max: float) -> Array:
    """Speed command (N,) [m/s] with increases limited to a_max [m/s^2] over dt [s] from the
    previous command v_prev (magnitudes >= 0); decreases pass unchanged."""
    return np.minimum(v, np.maximum(v_prev, 0.0) + a_max * dt)


def limit_yaw(w: Array, factor: Array | float, max_yaw_rate: float) -> Array:
    """Yaw-rate command (N,) [rad/s] clipped to +-factor * max_yaw_rate."""
    lim = np.asarray(factor) * max_yaw_rate
    return np.clip(w, -lim, lim)


def cap_compensation(slip: Array | None, g: TractionGains) -> Array | None:
    """The slip (N, 3) for the sprocket mapping with i_l, i_r clipped to +-slip_comp_max."""
    if slip is None:
        return None
    out = np.array(slip, dtype=float, copy=True)
    out[..., :2] = np.clip(out[..., :2], -g.slip_comp_max, g.slip_comp_max)
    return out


__all__ = [
    "TractionGains",
    "apparent_slip",
    "cap_compensation",
    "limit_yaw",
    "ramp_speed",
    "slip_factor",
    "yaw_rate_lowpass",
]
