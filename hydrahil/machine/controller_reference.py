"""The closed loop's reference: each function's position over a cycle, as the machine itself
moves when its operator profile's commands, scaled by the controller's common factor
(:func:`~.controller_laws.common_scale`), drive it without a bus; and those commands, the
feed-forward that moved it. The scale makes the reference the path the controller plans:
the profile's path, slower where the pump cannot deliver what it asks."""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np

from hydrahil.errors import ConfigError
from hydrahil.machine.controller_laws import common_scale, pump_flow_l_min, rated_flows
from hydrahil.plants.machine import layout as L
from hydrahil.plants.machine.cycle import DIGGING_CYCLE, TRACTOR_CYCLE, commands_at, duration
from hydrahil.plants.machine.plant import MachinePlant
from hydrahil.plants.machine.plot import START
from hydrahil.plants.machine.presets import preset

#: The operator profile and the start positions of each preset's cycle.
PRESET_CYCLES: dict[str, tuple[dict[str, tuple[tuple[float, float], ...]], dict[str, float]]] = {
    "excavator": (DIGGING_CYCLE, START),
    "tractor": (TRACTOR_CYCLE, {}),
}


@dataclass(frozen=True)
class MachineReference:
    """Positions and feed-forward commands per function over time, linear in between, held after the end.

    Attributes
    ----------
    t : numpy.ndarray
        Times [s], from 0, evenly spaced.
    positions : dict of numpy.ndarray
        Per function [m or rad].
    feedforward : dict of numpy.ndarray
        Per function the command that moves it so [% of rated flow].
    """

    t: np.ndarray
    positions: dict[str, np.ndarray]
    feedforward: dict[str, np.ndarray]

    def __post_init__(self) -> None:
        steps = np.diff(self.t)
        if self.t[0] != 0.0 or steps.size == 0 or not np.allclose(steps, steps[0]):
            raise ConfigError("a machine reference needs evenly spaced times from 0")

    @property
    def duration_s(self) -> float:
        """Its last time [s]."""
        return float(self.t[-1])

    def _between(self, values: np.ndarray, t: float) -> float:
        """``values`` at ``t`` [s], linear between the samples (held outside)."""
        position = min(max(t, 0.0), self.duration_s) / (self.t[1] - self.t[0])
        k = min(int(position), len(values) - 2)
        share = position - k
        return float(values[k] + (values[k + 1] - values[k]) * share)

    def position_at(self, name: str, t: float) -> float:
        """Position of ``name`` at ``t`` [s] [m or rad]."""
        return self._between(self.positions[name], t)

    def feedforward_at(self, name: str, t: float) -> float:
        """Feed-forward command of ``name`` at ``t`` [s] [%]; 0 after the end."""
        return self._between(self.feedforward[name], t) if t <= self.duration_s else 0.0


def profile_reference(preset_name: str, profile: Mapping[str, Sequence[tuple[float, float]]] | None = None,
                      start: Mapping[str, float] | None = None, dt: float = 1e-3,
                      scaled: bool = True) -> MachineReference:
    """The reference of ``preset_name`` driven through ``profile`` (default: its cycle,
    :data:`PRESET_CYCLES`) from ``start`` at ``dt`` [s] ticks; ``scaled`` False: the profile's
    commands as they are (what an operator's levers ask for, the operator mode's reference)."""
    if profile is None and start is None:
        return _preset_reference(preset_name, dt, scaled)
    default_profile, default_start = PRESET_CYCLES.get(preset_name, (DIGGING_CYCLE, {}))
    profile = profile or default_profile
    params = preset(preset_name)
    plant = MachinePlant(params, default_start if start is None else start)
    flows, pump = rated_flows(params), pump_flow_l_min(params)
    steps = round(duration(profile) / dt)
    at = [L.PUMP_STATES + i * L.FUNCTION_STATES + L.POSITION for i in range(len(params.names))]
    positions, feedforward = np.empty((steps + 1, len(at))), np.empty((steps + 1, len(at)))
    for k in range(steps + 1):
        commands = commands_at(profile, k * dt)
        scale = common_scale(commands, flows, pump) if scaled else 1.0
        positions[k] = [plant.state[i] for i in at]
        feedforward[k] = [scale * commands[name] for name in params.names]
        plant.apply_command({signal: u for signal, u in zip(plant.signals, feedforward[k], strict=True)})
        if k < steps:
            plant.advance(dt)
    return MachineReference(np.arange(steps + 1) * dt, {n: positions[:, i] for i, n in enumerate(params.names)},
                            {n: feedforward[:, i] for i, n in enumerate(params.names)})


@cache
def _preset_reference(preset_name: str, dt: float, scaled: bool) -> MachineReference:
    profile, start = PRESET_CYCLES[preset_name]
    return profile_reference(preset_name, profile, start, dt, scaled)
