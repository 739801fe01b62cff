"""Particle swarm optimisation (PSO), as used to tune the chapter-3 laws.

    V <- w V + c1 r1 (pbest - X) + c2 r2 (gbest - X)
    X <- X + V

``r1``, ``r2`` uniform in [0, 1] per particle and dimension; positions clipped to the
box (the velocity component that pushed out is zeroed). The book gives swarm 20,
50 iterations and c1 = c2 = 2. Not given: the inertia weight ``w``, here falling
linearly from 0.9 to 0.4 over the run (the inertia-weight PSO of 1998 the book
refers to), and a velocity limit of 20 % of the box per iteration.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from hydrahil.tuning.population import PopulationSearch, SearchResult

SWARM = 20
ITERATIONS = 50
C1 = C2 = 2.0
INERTIA = (0.9, 0.4)
VELOCITY_LIMIT = 0.2


class ParticleSwarmSearch(PopulationSearch):
    """PSO with ``size`` particles, weights ``c1``, ``c2`` and inertia from ``inertia[0]`` to ``[1]``."""

    def __init__(self, size: int = SWARM, iterations: int = ITERATIONS, seed: int = 0,
                 c1: float = C1, c2: float = C2, inertia: tuple[float, float] = INERTIA):
        super().__init__(size, iterations, seed)
        self.c1, self.c2, self.inertia = float(c1), float(c2), tuple(inertia)

    def begin(self, positions, costs):
        self.limit = VELOCITY_LIMIT * (self.high - self.low)
        self.velocities = self.rng.uniform(-self.limit, self.limit, positions.shape)
        self.personal, self.personal_cost = positions.copy(), costs.copy()

    def move(self, t, positions):
        first, last = self.inertia
        w = first + (last - first) * t / max(self.iterations - 1, 1)
        r1 = self.rng.uniform(0.0, 1.0, positions.shape)
        r2 = self.rng.uniform(0.0, 1.0, positions.shape)
        v = (w * self.velocities + self.c1 * r1 * (self.personal - positions)
             + self.c2 * r2 * (self.best - positions))
        v = np.clip(v, -self.limit, self.limit)
        moved = positions + v
        clipped = np.clip(moved, self.low, self.high)
        self.velocities = np.where(moved == clipped, v, 0.0)
        return clipped

    def remember(self, positions, costs):
        improved = costs < self.personal_cost
        self.personal[improved], self.personal_cost[improved] = positions[improved], costs[improved]


def particle_swarm(objective: Callable[[np.ndarray], float], low: ArrayLike, high: ArrayLike, swarm: int = SWARM,
                   iterations: int = ITERATIONS, c1: float = C1, c2: float = C2,
                   inertia: tuple[float, float] = INERTIA, seed: int = 0, **options: Any) -> SearchResult:
    """PSO with ``swarm`` particles for ``iterations`` iterations (chapter 3: 20, 50).

    ``options`` (``start``, ``executor``, ``progress``) as :meth:`PopulationSearch.run`.
    """
    return ParticleSwarmSearch(swarm, iterations, seed, c1, c2, inertia).run(objective, low, high, **options)
