"""One seeded generator per trial, drawn in fixed-size blocks so that a trial's draws
do not depend on the batch it runs in (bit-identical results for any batch size or
worker count, and common random numbers across methods)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def ou_step(x: Array, n: Array, sigma: Array | float, tau: Array | float, dt: float) -> Array:
    """Exact discretisation over dt [s] of an Ornstein-Uhlenbeck process with stationary
    std ``sigma`` and time constant ``tau`` [s], driven by standard normals ``n``."""
    a = np.exp(-dt / np.asarray(tau, dtype=float))
    return a * x + np.asarray(sigma, dtype=float) * np.sqrt(1.0 - a * a) * n


class TrialNoise:
    """Per-step standard normals (B, n_normal) and uniforms (B, n_uniform) for B trials.

    Each trial owns ``np.random.default_rng(seed)``; every step consumes the same number
    of draws whatever happens in the simulation, so two methods run on one seed see the
    same world noise.
    """

    def __init__(self, seeds: list[int], n_normal: int, n_uniform: int, block: int = 200):
        self.gens = [np.random.default_rng(int(s)) for s in seeds]
        self.n_normal, self.n_uniform, self.block = n_normal, n_uniform, block
        self._i = block
        self._normal = np.empty((len(seeds), block, n_normal))
        self._uniform = np.empty((len(seeds), block, n_uniform))

    def initial(self, n: int) -> Array:
        """Draws for the initial condition: (B, n) standard normals (call before ``step``)."""
        return np.stack([g.standard_normal(n) for g in self.gens])

    def initial_uniform(self, n: int) -> Array:
        """Per-trial uniforms (B, n) for the trial's fixed draws (call before ``step``)."""
        return np.stack([g.random(n) for g in self.gens])

    def step(self) -> tuple[Array, Array]:
        if self._i == self.block:
            for b, g in enumerate(self.gens):
                self._normal[b] = g.standard_normal((self.block, self.n_normal))
                self._uniform[b] = g.random((self.block, self.n_uniform))
            self._i = 0
        i = self._i
        self._i += 1
        return self._normal[:, i], self._uniform[:, i]
