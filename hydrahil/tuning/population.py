"""What the population searches (SCA, PSO) share: the loop, bounds, batch evaluation, result.

Candidates are evaluated a population at a time through any ``concurrent.futures``
executor (``executor.map``); without one, a :class:`~concurrent.futures.ProcessPoolExecutor`
is made for the run. Objectives must therefore be picklable callables
``objective(x) -> float`` (module-level classes, see :mod:`hydrahil.gain_search`).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from concurrent.futures import Executor
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from hydrahil.errors import ConfigError
from hydrahil.executors import open_executor


@dataclass(frozen=True)
class SearchResult:
    """Outcome of a search.

    Attributes
    ----------
    best : ndarray
        Best position found.
    best_cost : float
        Its cost.
    history : list of float
        Best cost after each iteration (the first entry: after the initial population).
    evaluations : int
        Objective evaluations made.
    """

    best: np.ndarray
    best_cost: float
    history: list = field(default_factory=list)
    evaluations: int = 0


def check_bounds(low: ArrayLike, high: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Bounds as float arrays; refuses ``low >= high`` and mismatched lengths."""
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    if low.shape != high.shape or low.ndim != 1 or not np.all(low < high):
        raise ConfigError(f"search bounds must be two equal-length vectors with low < high, got {low}, {high}")
    return low, high


def initial_population(rng: np.random.Generator, size: int, low: np.ndarray, high: np.ndarray,
                       start: ArrayLike | None = None) -> np.ndarray:
    """``size`` positions uniform in the box; the first is ``start`` when given (clipped)."""
    if size < 1:
        raise ConfigError(f"population size must be >= 1, got {size}")
    positions = rng.uniform(low, high, size=(size, len(low)))
    if start is not None:
        positions[0] = np.clip(np.asarray(start, dtype=float), low, high)
    return positions


def evaluate(executor: Executor, objective: Callable[[np.ndarray], float], positions: np.ndarray) -> np.ndarray:
    """Costs of every position, NaN counted as infinite."""
    costs = np.array(list(executor.map(objective, [np.array(p) for p in positions])), dtype=float)
    return np.where(np.isnan(costs), math.inf, costs)


@contextmanager
def executor_for(executor: Executor | None) -> Iterator[Executor]:
    """``executor`` as given, or a process pool for the duration of the block."""
    if executor is not None:
        yield executor
        return
    with open_executor("process") as pool:
        yield pool


class PopulationSearch:
    """A seeded search that moves a whole population each iteration.

    Subclasses implement :meth:`begin` (after the first evaluation) and :meth:`move`
    (new positions), and may override :meth:`remember` (after each evaluation).

    Parameters
    ----------
    size : int
        Population size.
    iterations : int
        Moves after the initial population.
    seed : int
        Seed of every random draw.
    """

    def __init__(self, size: int, iterations: int, seed: int = 0):
        self.size, self.iterations = int(size), int(iterations)
        self.rng = np.random.default_rng(seed)

    def begin(self, positions: np.ndarray, costs: np.ndarray) -> None:
        """The evaluated initial population."""

    def move(self, t: int, positions: np.ndarray) -> np.ndarray:
        """Positions for iteration ``t`` (0-based), inside the box."""
        raise NotImplementedError

    def remember(self, positions: np.ndarray, costs: np.ndarray) -> None:
        """An evaluated population."""

    def run(self, objective: Callable[[np.ndarray], float], low: ArrayLike, high: ArrayLike,
            start: ArrayLike | None = None, executor: Executor | None = None,
            progress: Callable[[int, int, float], None] | None = None) -> SearchResult:
        """Minimise ``objective`` over the box ``[low, high]``.

        Parameters
        ----------
        objective : callable
            Picklable ``f(x) -> cost``.
        low, high : array_like
            Box bounds per dimension.
        start : array_like, optional
            Position of the first member (e.g. the gains to refine).
        executor : concurrent.futures.Executor, optional
            Evaluates each population; a process pool by default.
        progress : callable, optional
            ``progress(iteration, iterations, best_cost)`` after each iteration.
        """
        self.low, self.high = check_bounds(low, high)
        positions = initial_population(self.rng, self.size, self.low, self.high, start)
        with executor_for(executor) as pool:
            costs = evaluate(pool, objective, positions)
            self.best, self.best_cost = positions[int(np.argmin(costs))].copy(), float(costs.min())
            self.begin(positions, costs)
            history = [self.best_cost]
            for t in range(self.iterations):
                positions = self.move(t, positions)
                costs = evaluate(pool, objective, positions)
                self.remember(positions, costs)
                i = int(np.argmin(costs))
                if costs[i] < self.best_cost:
                    self.best, self.best_cost = positions[i].copy(), float(costs[i])
                history.append(self.best_cost)
                if progress is not None:
                    progress(t + 1, self.iterations, self.best_cost)
        return SearchResult(self.best, self.best_cost, history, self.size * (self.iterations + 1))
