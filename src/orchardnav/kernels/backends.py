"""The backend object: the numeric steps of the navigation pipeline and of the simulated
world, by name, from the numpy reference or from the compiled kernels.

A backend is chosen once, when a pipeline (and the world it drives) is built
(:func:`select`, the one reader of ``ORCHARDNAV_KERNELS``, called only by
``NavigationPipeline.default_backend``; the simulated world takes its pipelines'), and
handed to it; the modules that hold the reference code never ask which backend is active
and never import their compiled copies. Two kinds of step:

- functions with the reference's signature (``advance``, ``gnss_epoch``,
  ``slip_from_physics``, ``encoder_speeds``, ``density``, ``integrity_step``,
  ``speed_factor``, ``improved_stanley``, ``curvature_speed_limit``, ``drive_expected``,
  ``track_command``): :class:`Backend` gives the reference itself, :class:`CompiledBackend`
  the kernel behind the same signature;
- views and prepared calls (``path``, ``estimator``, ``vehicles``, ``recorder``,
  ``score``, ``command``, ``events``): the reference's object itself, or None where
  the caller's own reference code runs (decided once, at construction).

tests/test_kernels.py, tests/test_sim_kernels.py and tests/test_bit_identity.py compare
the two backends step by step.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from orchardnav.paths.path import Path


class ReferenceVehicles:
    """``kernels.vehicle.CompiledVehicles``'s calls by the numpy reference."""

    def __init__(
        self, terrain: Any, vehicle: Any, encoders: Any, gnss: Any, dt: float, n_sub: int
    ) -> None:
        self.terrain, self.vehicle, self.encoders, self.gnss = terrain, vehicle, encoders, gnss
        self.dt, self.n_sub = dt, n_sub

    def encoder_speeds(self, phi: np.ndarray, phi_prev: np.ndarray, normals: np.ndarray) -> Any:
        """``sensors.encoders.encoder_speeds`` before its faults (B, 2) [rad/s]."""
        from orchardnav.sensors.encoders import encoder_speeds

        return encoder_speeds(phi, phi_prev, self.dt, normals, self.encoders)

    def density(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """``Terrain.density`` (B,)."""
        return self.terrain.density(x, y)

    def gnss_epoch(
        self, state: Any, pose: np.ndarray, density: np.ndarray, t: float,
        normals: np.ndarray, uniforms: np.ndarray,
    ) -> Any:  # fmt: skip
        """``sensors.gnss.gnss_epoch`` of this receiver."""
        from orchardnav.sensors.gnss import gnss_epoch

        return gnss_epoch(state, pose, density, t, normals, uniforms, self.gnss)

    def advance(self, world: Any, target: np.ndarray, normals: np.ndarray) -> Any:
        """``world.truth.advance`` of one control period."""
        from orchardnav.world.truth import advance

        return advance(world, target, self.dt, self.n_sub, normals, self.terrain, self.vehicle)


class Backend:
    """The numpy reference: every step is the readable function of its own module."""

    name = "numpy"

    # --- views and prepared calls (None: the caller's reference) ----------------------
    def path(self, path: Path) -> Path:
        """``path`` as the pipeline and its controllers query it (projection, curvature)."""
        return path

    def estimator(self, est: Any) -> Any:
        """The estimator the pipeline runs (``est`` itself, or its compiled twin)."""
        return est

    def vehicles(
        self, terrain: Any, vehicle: Any, encoders: Any, gnss: Any, dt: float, n_sub: int
    ) -> Any:
        """The simulated vehicles' sensor and world calls with their constant arguments
        bound (``encoder_speeds``, ``density``, ``gnss_epoch``, ``advance``)."""
        return ReferenceVehicles(terrain, vehicle, encoders, gnss, dt, n_sub)

    def recorder(self) -> Any:
        """The compiled recording of the series (None: the reference)."""
        return None

    def score(self, path: Path) -> Any:
        """The compiled scoring of a control period on ``path`` (None: the reference)."""
        return None

    def command(self, pipe: Any) -> Any:
        """The compiled command of a pipeline (None: the reference)."""
        return None

    def events(self, pipe: Any) -> Any:
        """The event steps of a pipeline (``navigation.events.ReferenceEvents``' calls;
        None: that reference)."""
        return None

    # --- functions with the reference's signature --------------------------------------
    @property
    def advance(self) -> Any:
        """``world.truth.advance``."""
        from orchardnav.world.truth import advance

        return advance

    @property
    def gnss_epoch(self) -> Any:
        """``sensors.gnss.gnss_epoch``."""
        from orchardnav.sensors.gnss import gnss_epoch

        return gnss_epoch

    @property
    def slip_from_physics(self) -> Any:
        """``world.terramechanics.slip_from_physics``."""
        from orchardnav.world.terramechanics import slip_from_physics

        return slip_from_physics

    @property
    def encoder_speeds(self) -> Any:
        """``sensors.encoders.encoder_speeds``."""
        from orchardnav.sensors.encoders import encoder_speeds

        return encoder_speeds

    def density(self, terrain: Any, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """``world.truth.Terrain.density`` (B,)."""
        return terrain.density(x, y)

    @property
    def integrity_step(self) -> Any:
        """``safety.integrity.integrity_step``."""
        from orchardnav.safety.integrity import integrity_step

        return integrity_step

    @property
    def speed_factor(self) -> Any:
        """``safety.integrity.speed_factor``."""
        from orchardnav.safety.integrity import speed_factor

        return speed_factor

    @property
    def improved_stanley(self) -> Any:
        """``control.stanley.improved_stanley``."""
        from orchardnav.control.stanley import improved_stanley

        return improved_stanley

    @property
    def curvature_speed_limit(self) -> Any:
        """``control.tracks.curvature_speed_limit``."""
        from orchardnav.control.tracks import curvature_speed_limit

        return curvature_speed_limit

    def drive_expected(self, pipe: Any) -> Any:
        """The pipeline's encoder-check drive model (its reference method)."""
        return pipe._drive_expected_reference

    def track_command(self, pipe: Any) -> Any:
        """The end of the pipeline's command (its reference method)."""
        return pipe._track_command_reference

    def __repr__(self) -> str:
        return f"<{self.name} backend>"


class CompiledBackend(Backend):
    """The numba kernels (``orchardnav.kernels``): the same bits as the reference."""

    name = "numba"

    def path(self, path: Path) -> Path:
        from orchardnav.kernels.paths import compiled_path

        return compiled_path(path)

    def estimator(self, est: Any) -> Any:
        from orchardnav.kernels.estimator import compiled_estimator

        return compiled_estimator(est)

    def vehicles(self, *args: Any) -> Any:
        from orchardnav.kernels.vehicle import CompiledVehicles

        return CompiledVehicles(*args)

    def recorder(self) -> Any:
        from orchardnav.kernels import record_nb

        return record_nb

    def score(self, path: Path) -> Any:
        from orchardnav.kernels.score import CompiledScore

        return CompiledScore(path)

    def command(self, pipe: Any) -> Any:
        from orchardnav.kernels import command as kc

        return kc.CompiledCommand(pipe) if kc.eligible(pipe) else None

    def events(self, pipe: Any) -> Any:
        from orchardnav.kernels.events import CompiledEvents

        return CompiledEvents(pipe)

    @property
    def advance(self) -> Any:
        return _advance

    @property
    def gnss_epoch(self) -> Any:
        return _gnss_epoch

    @property
    def slip_from_physics(self) -> Any:
        return _slip_from_physics

    @property
    def encoder_speeds(self) -> Any:
        return _encoder_speeds

    def density(self, terrain: Any, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        if terrain._zone_box.shape[0] == 0:
            return terrain.density(x, y)
        from orchardnav.kernels.vehicle_nb import density

        c = np.ascontiguousarray
        return density(
            c(x, float), c(y, float), terrain._zone_box, terrain._zone_density,
            float(terrain.canopy.open_density),
        )  # fmt: skip

    @property
    def integrity_step(self) -> Any:
        return _integrity_step

    @property
    def speed_factor(self) -> Any:
        return _speed_factor

    @property
    def improved_stanley(self) -> Any:
        from orchardnav.kernels.control import improved_stanley

        return improved_stanley

    @property
    def curvature_speed_limit(self) -> Any:
        from orchardnav.kernels.paths import curvature_speed_limit

        return curvature_speed_limit

    def drive_expected(self, pipe: Any) -> Any:
        from orchardnav.kernels.command import drive_expected

        return drive_expected(pipe)

    def track_command(self, pipe: Any) -> Any:
        from orchardnav.kernels.command import track_command

        return track_command(pipe)


# --- the compiled steps behind the reference's signatures ---------------------------------
def _advance(
    world: Any, target: np.ndarray, dt_control: float, n_sub: int, normals: np.ndarray,
    terrain: Any, vehicle: Any,
) -> Any:  # fmt: skip
    """``world.truth.advance`` by ``kernels.world.advance``."""
    from orchardnav.kernels.world import advance
    from orchardnav.world.terramechanics import jh_table

    sigma, tau = terrain.ou_sigma, terrain.ou_tau
    return advance(
        world, target, dt_control, n_sub, normals, terrain, vehicle, sigma, tau, *jh_table()
    )


def _gnss_epoch(
    state: Any, pose: np.ndarray, density: np.ndarray, t: float, normals: np.ndarray,
    uniforms: np.ndarray, p: Any,
) -> Any:  # fmt: skip
    """``sensors.gnss.gnss_epoch`` by ``kernels.world.gnss_epoch``."""
    from orchardnav.kernels.world import gnss_epoch
    from orchardnav.sensors.gnss import outage_flags

    forced_all, forced_head = outage_flags(p, t)
    return gnss_epoch(state, pose, density, normals, uniforms, p, forced_all, forced_head)


def _slip_from_physics(*args: Any, **kw: Any) -> np.ndarray:
    """``world.terramechanics.slip_from_physics`` by ``kernels.world.slip_from_physics``
    (the same arguments, by position or name)."""
    import inspect

    from orchardnav.kernels.world import slip_from_physics
    from orchardnav.world import terramechanics as tm

    bound = inspect.signature(tm.slip_from_physics).bind(*args, **kw)
    bound.apply_defaults()
    return slip_from_physics(*bound.args, *tm.jh_table())


def _encoder_speeds(
    phi: np.ndarray, phi_prev: np.ndarray, dt: float, normals: np.ndarray, p: Any,
    t: float | None = None, last: np.ndarray | None = None,
) -> np.ndarray:  # fmt: skip
    """``sensors.encoders.encoder_speeds`` by ``kernels.vehicle_nb.encoder_speeds`` (batched
    (B, 2) inputs; any other shape: the reference)."""
    from orchardnav.sensors import encoders as enc

    shape = np.shape(phi)
    if not (len(shape) == 2 and shape == np.shape(phi_prev) == np.shape(normals)):
        return enc.encoder_speeds(phi, phi_prev, dt, normals, p, t, last)
    from orchardnav.kernels.vehicle_nb import encoder_speeds

    c = np.ascontiguousarray
    q = 2.0 * np.pi / p.cpr
    u = encoder_speeds(c(phi, float), c(phi_prev, float), q, float(dt), float(p.sigma),
                       c(normals, float))  # fmt: skip
    if t is None or not p.faults:
        return u
    return enc.apply_faults(u, t, dt, p.faults, last)


def _integrity_step(
    state: Any, t: Any, sigma_lat: np.ndarray, fix_used: np.ndarray, e_y: np.ndarray,
    e_theta: np.ndarray, p: Any,
) -> Any:  # fmt: skip
    """``safety.integrity.integrity_step`` by ``kernels.pipeline_nb.integrity_step``."""
    from orchardnav.kernels import pipeline_nb
    from orchardnav.safety.integrity import IntegrityState, integrity_step

    if not p.enabled:
        return integrity_step(state, t, sigma_lat, fix_used, e_y, e_theta, p)
    n = sigma_lat.shape[0]
    f = float
    tt = np.asarray(t, f)
    tt = tt.copy() if tt.shape == (n,) else np.broadcast_to(tt, (n,)).copy()
    status, reason, t_fix = pipeline_nb.integrity_step(
        np.asarray(state.status, np.int64), np.asarray(state.t_last_fix, f),
        tt, np.asarray(sigma_lat, f),
        np.asarray(fix_used, np.bool_), np.asarray(e_y, f), np.asarray(e_theta, f),
        f(p.slow_sigma3), f(p.stop_sigma3), f(p.slow_fix_age), f(p.stop_fix_age),
        f(p.stop_lateral), f(p.stop_heading), f(p.resume_factor),
    )  # fmt: skip
    return IntegrityState(status, reason, t_fix)


def _speed_factor(status: np.ndarray, p: Any) -> np.ndarray:
    """``safety.integrity.speed_factor`` by ``kernels.pipeline_nb.speed_factor``."""
    from orchardnav.kernels import pipeline_nb

    return pipeline_nb.speed_factor(np.asarray(status, np.int64), float(p.slow_speed_factor))


def kernel_array(a: Any, dtype: Any) -> np.ndarray:
    """``a`` as a writable C-contiguous array of ``dtype`` (what the kernels are compiled
    for: one signature), copied only when it is not one already."""
    a = np.asarray(a, dtype=dtype)
    if a.flags.c_contiguous and a.flags.writeable:
        return a
    return np.array(a, dtype=dtype, order="C")


#: the numpy reference (a backend holds no state: one instance serves every pipeline)
REFERENCE = Backend()
#: the compiled kernels
COMPILED = CompiledBackend()


def select() -> Backend:
    """The backend the user asked for: ``ORCHARDNAV_KERNELS`` (``numba``, the default when
    numba is installed, or ``numpy``); read here only, when a pipeline is built."""
    from orchardnav.kernels import backend

    return COMPILED if backend() == "numba" else REFERENCE


__all__ = ["COMPILED", "REFERENCE", "Backend", "CompiledBackend", "kernel_array", "select"]
