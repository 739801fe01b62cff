"""The ideal loop: the machine controller's law on the plant itself, no bus in between.

The plant ticks at ``plant_dt`` [s]; the law (:class:`~.controller_laws.MachineLaw`) reads
the plant's positions and its saturation flag every ``period_s`` and holds its commands in
between: the sampled-data loop the bus run is compared with (its ITSE is the denominator of
the price of the bus).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from hydrahil.machine.controller_laws import FunctionLaw
from hydrahil.machine.controller_loop import MachineLaw
from hydrahil.machine.controller_reference import MachineReference
from hydrahil.metrics.performance import itse
from hydrahil.plants.machine import layout as L
from hydrahil.plants.machine.parameters import MachineParams
from hydrahil.plants.machine.plant import MachinePlant


@dataclass(frozen=True)
class IdealRun:
    """Law steps of the ideal loop: ``t`` [s], per function ``errors`` [m or rad] and ``commands`` [%]."""

    t: np.ndarray
    errors: dict[str, np.ndarray]
    commands: dict[str, np.ndarray]

    def itse(self, name: str) -> float:
        """ITSE of function ``name`` over the run [m^2 s^2 or rad^2 s^2]."""
        return itse(self.t, self.errors[name])


def ideal_loop(params: MachineParams, reference: MachineReference, start: Mapping[str, float],
               function_laws: Mapping[str, FunctionLaw] | None = None, period_s: float = 0.02,
               plant_dt: float = 1e-3, duration_s: float | None = None) -> IdealRun:
    """Run the law on ``params`` from positions ``start`` [m or rad] for ``duration_s`` [s]
    (default: the reference's)."""
    plant = MachinePlant(params, start)
    law = MachineLaw(params, reference, function_laws, period_s)
    duration = reference.duration_s if duration_s is None else duration_s
    ticks_per_step = round(period_s / plant_dt)
    steps = round(duration / period_s)
    index = {name: L.PUMP_STATES + i * L.FUNCTION_STATES + L.POSITION for i, name in enumerate(params.names)}
    t: list[float] = []
    errors: dict[str, list[float]] = {n: [] for n in params.names}
    commands: dict[str, list[float]] = {n: [] for n in params.names}
    for k in range(steps + 1):
        now = k * period_s
        positions = {name: plant.state[at] for name, at in index.items()}
        saturated = bool(plant.flows()[L.SATURATED] > 0.5)
        out = law.step(now, positions, saturated)
        t.append(now)
        for name in params.names:
            errors[name].append(law.error(name, now, positions[name]))
            commands[name].append(out[name])
        plant.apply_command({plant.signals[i]: out[name] for i, name in enumerate(params.names)})
        if k < steps:
            for _ in range(ticks_per_step):
                plant.advance(plant_dt)
    return IdealRun(np.array(t), {n: np.array(v) for n, v in errors.items()},
                    {n: np.array(v) for n, v in commands.items()})
