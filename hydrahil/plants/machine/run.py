"""A machine driven through an operator profile without a bus: the recording the figure and
the checks read."""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from hydrahil.plants.machine import layout as L
from hydrahil.plants.machine.cycle import commands_at, duration
from hydrahil.plants.machine.parameters import MachineParams
from hydrahil.plants.machine.plant import MachinePlant, command_signal


@dataclass(frozen=True)
class MachineRun:
    """Samples of one run, one row per tick.

    Attributes
    ----------
    t : numpy.ndarray
        Times [s].
    states : numpy.ndarray
        State arrays (:func:`~hydrahil.plants.machine.plant.state_names` order).
    commands : numpy.ndarray
        Section commands held [fraction of rated flow].
    flows : numpy.ndarray
        Flow arrays (:mod:`.layout`).
    names : tuple of str
        The functions' names.
    """

    t: np.ndarray
    states: np.ndarray
    commands: np.ndarray
    flows: np.ndarray
    names: tuple[str, ...]

    def position(self, name: str) -> np.ndarray:
        """Positions of function ``name`` [m or rad]."""
        return self.states[:, L.PUMP_STATES + self.names.index(name) * L.FUNCTION_STATES + L.POSITION]

    def supply_flow(self, name: str) -> np.ndarray:
        """Flow the section of ``name`` drew from the pump [m^3/s]."""
        return self.flows[:, L.PUMP_FLOWS + self.names.index(name) * L.FUNCTION_FLOWS + L.SUPPLY_FLOW]

    @property
    def pump_pressure(self) -> np.ndarray:
        """Pump pressures [Pa]."""
        return self.states[:, L.PUMP_PRESSURE]

    @property
    def saturated(self) -> np.ndarray:
        """Whether the pump was at its flow limit, per tick."""
        return self.flows[:, L.SATURATED] > 0.5


def run_profile(params: MachineParams, profile: Mapping[str, Sequence[tuple[float, float]]],
                positions: Mapping[str, float] | None = None, dt: float = 1e-3) -> MachineRun:
    """Run ``params`` through ``profile`` (function -> key frames, :mod:`.cycle`) at ``dt`` [s] ticks."""
    plant = MachinePlant(params, positions)
    steps = round(duration(profile) / dt)
    t, states, commands, flows = [], [], [], []
    for k in range(steps + 1):
        t.append(k * dt)
        states.append(list(plant.state))
        commands.append(plant.commands.copy())
        flows.append(plant.flows())
        plant.apply_command({command_signal(name): c for name, c in commands_at(profile, (k + 1) * dt).items()})
        if k < steps:
            plant.advance(dt)
    return MachineRun(np.array(t), np.array(states), np.array(commands), np.array(flows), params.names)
