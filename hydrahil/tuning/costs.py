"""Tracking costs the searches minimise, and how costs over several plants combine.

Every cost takes sample times ``t`` [s] and errors ``e = r - x`` [m] and returns a
float; a non-finite error anywhere makes the cost infinite (a diverged candidate).
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from hydrahil.errors import ConfigError
from hydrahil.metrics.performance import itse


def sum_abs_error(t: ArrayLike, e: ArrayLike) -> float:
    """``sum |e|`` over the samples [m] (chapter 3's PSO fitness J)."""
    return float(np.sum(np.abs(e)))


def mean_square_error(t: ArrayLike, e: ArrayLike) -> float:
    """``mean(e**2)`` over the samples [m^2]."""
    return float(np.mean(np.square(e)))


#: Cost name -> function of ``(t, e)``.
COSTS = {"itse": itse, "sum-abs": sum_abs_error, "mse": mean_square_error}
#: How costs at several plants (grid points) combine.
AGGREGATES = {"mean": lambda values: float(np.mean(values)), "max": lambda values: float(np.max(values))}


def cost_function(name: str) -> Callable[[ArrayLike, ArrayLike], float]:
    """The cost called ``name``; unknown names give a :class:`ConfigError`."""
    try:
        return COSTS[name]
    except KeyError:
        raise ConfigError(f"unknown cost {name!r}; choose from: {', '.join(COSTS)}") from None


def evaluate_cost(name: str, t: ArrayLike, e: ArrayLike) -> float:
    """Cost ``name`` of the errors ``e`` at times ``t``; ``inf`` when any error is not finite."""
    e = np.asarray(e, dtype=float)
    if e.size == 0 or not np.all(np.isfinite(e)):
        return math.inf
    return cost_function(name)(np.asarray(t, dtype=float), e)


def aggregate(name: str, values: ArrayLike) -> float:
    """Costs over several plants combined by ``name`` (``mean`` or ``max``)."""
    try:
        return AGGREGATES[name](np.asarray(values, dtype=float))
    except KeyError:
        raise ConfigError(f"unknown aggregate {name!r}; choose from: {', '.join(AGGREGATES)}") from None
