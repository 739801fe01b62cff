"""Sine-cosine algorithm (SCA), as used to refine the robust gains of chapter 1.

Each agent moves around the best position found so far, ``B``:

    X <- X + r1 sin(r2) |r3 B - X|    if r4 < 0.5
    X <- X + r1 cos(r2) |r3 B - X|    otherwise

with ``r1 = a (1 - t / T)`` falling linearly from ``a`` to 0 over the ``T`` iterations
(exploration, then exploitation), ``r2`` uniform in [0, 2 pi], ``r3`` in [0, 2] and
``r4`` in [0, 1], drawn per agent and dimension; positions are clipped to the box.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from hydrahil.tuning.population import PopulationSearch, SearchResult

#: Start value of r1 (the book does not give it: 2, the algorithm's usual choice).
R1_START = 2.0


class SineCosineSearch(PopulationSearch):
    """SCA with ``size`` agents; ``a`` is the start value of r1."""

    def __init__(self, size: int = 10, iterations: int = 29, seed: int = 0, a: float = R1_START):
        super().__init__(size, iterations, seed)
        self.a = float(a)

    def move(self, t, positions):
        r1 = self.a - t * self.a / self.iterations
        r2 = self.rng.uniform(0.0, 2.0 * math.pi, positions.shape)
        r3 = self.rng.uniform(0.0, 2.0, positions.shape)
        r4 = self.rng.uniform(0.0, 1.0, positions.shape)
        wave = np.where(r4 < 0.5, np.sin(r2), np.cos(r2))
        return np.clip(positions + r1 * wave * np.abs(r3 * self.best - positions), self.low, self.high)


def sine_cosine(objective: Callable[[np.ndarray], float], low: ArrayLike, high: ArrayLike, agents: int = 10,
                iterations: int = 29, seed: int = 0, a: float = R1_START, **options: Any) -> SearchResult:
    """SCA with ``agents`` agents for ``iterations`` iterations (29 shown in chapter 1).

    ``options`` (``start``, ``executor``, ``progress``) as :meth:`PopulationSearch.run`.
    """
    return SineCosineSearch(agents, iterations, seed, a).run(objective, low, high, **options)
