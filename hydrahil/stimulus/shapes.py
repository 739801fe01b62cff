"""Time functions of a stimulus: a value [SI] at each time [s] from the start of the run.

A shape has no value before it begins (None: the target keeps its own value); after
its last point it holds the last value.
"""
from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Sequence
from dataclasses import dataclass

from hydrahil.errors import ConfigError
from hydrahil.faults.injector import EDGE_TOLERANCE_S


@dataclass(frozen=True)
class Shape:
    """A piecewise-linear or piecewise-constant function of time.

    Attributes
    ----------
    times : tuple of float
        Strictly increasing times [s].
    values : tuple of float
        The value at each time [SI].
    linear : bool
        Interpolate linearly between points (else hold each value to the next time).
    text : str
        How the stimulus file wrote it, for the summary.
    """

    times: tuple[float, ...]
    values: tuple[float, ...]
    linear: bool
    text: str

    def __call__(self, t: float) -> float | None:
        """The value at ``t`` [s]; None before the first time (a time within
        :data:`EDGE_TOLERANCE_S` before a point counts as the point: a tick's time rounded)."""
        k = bisect_right(self.times, t + EDGE_TOLERANCE_S)
        if k == 0:
            return None
        if k == len(self.times) or not self.linear:
            return self.values[k - 1]
        t0, t1 = self.times[k - 1], self.times[k]
        v0, v1 = self.values[k - 1], self.values[k]
        return v0 + (v1 - v0) * max(0.0, (t - t0) / (t1 - t0))

    @property
    def extremes(self) -> tuple[float, float]:
        """The smallest and largest value taken [SI] (linear pieces take none beyond their ends)."""
        return min(self.values), max(self.values)


def step(at_s: float, value: float) -> Shape:
    """``value`` from ``at_s`` [s] on."""
    return Shape((at_s,), (value,), False, f"step {value:g} at {at_s:g} s")


def ramp(start_s: float, end_s: float, start: float, end: float) -> Shape:
    """From ``start`` at ``start_s`` [s] linearly to ``end`` at ``end_s`` [s], held after."""
    return Shape((start_s, end_s), (start, end), True, f"ramp {start:g} to {end:g} over {start_s:g}..{end_s:g} s")


def table(times: Sequence[float], values: Sequence[float], linear: bool, text: str, where: str) -> Shape:
    """Points (``times`` [s] increasing, ``values``); :class:`ConfigError` after ``where`` naming what is wrong."""
    if len(times) != len(values) or not times:
        raise ConfigError(f"{where}: needs at least one (time, value) point")
    for k, (t, v) in enumerate(zip(times, values, strict=True)):
        if not (math.isfinite(t) and math.isfinite(v)):
            raise ConfigError(f"{where}: point {k + 1} is not finite: ({t}, {v})")
        if t < 0:
            raise ConfigError(f"{where}: point {k + 1}: time must be >= 0 s, got {t:g}")
        if k and t <= times[k - 1]:
            raise ConfigError(f"{where}: point {k + 1}: times must increase, {t:g} s after {times[k - 1]:g} s")
    return Shape(tuple(map(float, times)), tuple(map(float, values)), linear, text)
