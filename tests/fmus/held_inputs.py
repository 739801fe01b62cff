"""FMPy runs of an FMU with inputs held over fixed steps, sampled at the step ends.

The form a plant sees from the bus: one value per tick, held until the next. FMPy takes a
signal table whose repeated time stamps mark the steps' discontinuities; Model Exchange
then meets each as a time event and Co-Simulation applies the value after it.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np


def held_signal(dt: float, inputs: Mapping[str, Sequence[float]]) -> np.ndarray:
    """FMPy input table: ``inputs[name][k]`` held over ``[k dt, (k+1) dt)`` [s].

    Every sequence has the same length ``n``. The table has a row at the start and the end
    of every run of steps whose inputs do not change, so each change is a discontinuity
    (a time event of Model Exchange) and nothing else is.
    """
    names = list(inputs)
    values = np.array([inputs[n] for n in names], dtype=float).reshape(len(names), -1)
    n = values.shape[1]
    starts = [0, *(k for k in range(1, n) if not np.array_equal(values[:, k], values[:, k - 1]))]
    ends = [*starts[1:], n]
    rows = np.empty(2 * len(starts), dtype=[("time", float)] + [(name, float) for name in names])
    rows["time"][0::2] = dt * np.array(starts)
    rows["time"][1::2] = dt * np.array(ends)
    for name, column in zip(names, values, strict=True):
        rows[name][0::2] = column[starts]
        rows[name][1::2] = column[starts]
    return rows


def simulate_held(fmu: Path, dt: float, inputs: Mapping[str, Sequence[float]], outputs: Sequence[str],
                  **options) -> np.ndarray:
    """``fmpy.simulate_fmu`` over ``len(inputs[...])`` steps of ``dt`` [s] with the inputs held,
    sampled after each step: array of shape ``(n + 1, len(outputs))``, row 0 the start.

    Where an event adds rows at a sample time, the last (after the event) is kept.
    ``options`` go to ``simulate_fmu`` (``fmi_type``, ``relative_tolerance``, ``validate``...).
    """
    from fmpy import simulate_fmu

    n = len(next(iter(inputs.values())))
    result = simulate_fmu(str(fmu), stop_time=n * dt, output_interval=dt, input=held_signal(dt, inputs),
                          output=list(outputs), **options)
    return on_grid(result, dt * np.arange(n + 1), outputs)


def on_grid(result: np.ndarray, times: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """Rows of an FMPy result at ``times`` [s] (the last row of each time), columns ``names``."""
    last = np.searchsorted(result["time"], times + 1e-9 * max(1.0, float(times[-1])), side="right") - 1
    if not np.allclose(result["time"][last], times, rtol=0.0, atol=1e-9):
        raise ValueError("the result has no row at some of the sample times")
    return np.column_stack([np.asarray(result[name][last], dtype=float) for name in names])
