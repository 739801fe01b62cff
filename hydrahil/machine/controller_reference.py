"""The closed loop's reference: each function's position and speed over a cycle, as the
machine itself moves when its operator profile drives it without a bus."""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np

from hydrahil.plants.machine import layout as L
from hydrahil.plants.machine.cycle import DIGGING_CYCLE, TRACTOR_CYCLE
from hydrahil.plants.machine.plot import START
from hydrahil.plants.machine.presets import preset
from hydrahil.plants.machine.run import run_profile

#: The operator profile and the start positions of each preset's cycle.
PRESET_CYCLES: dict[str, tuple[dict[str, tuple[tuple[float, float], ...]], dict[str, float]]] = {
    "excavator": (DIGGING_CYCLE, START),
    "tractor": (TRACTOR_CYCLE, {}),
}


@dataclass(frozen=True)
class MachineReference:
    """Positions and speeds per function over time, linear in between, held after the end.

    Attributes
    ----------
    t : numpy.ndarray
        Times [s].
    positions, rates : dict of numpy.ndarray
        Per function [m or rad], [m/s or rad/s].
    """

    t: np.ndarray
    positions: dict[str, np.ndarray]
    rates: dict[str, np.ndarray]

    @property
    def duration_s(self) -> float:
        """Its last time [s]."""
        return float(self.t[-1])

    def at(self, name: str, t: float) -> tuple[float, float]:
        """Position [m or rad] and speed [m/s or rad/s] of ``name`` at ``t`` [s]."""
        return (float(np.interp(t, self.t, self.positions[name])),
                float(np.interp(t, self.t, self.rates[name])) if t <= self.t[-1] else 0.0)


def profile_reference(preset_name: str, profile: Mapping[str, Sequence[tuple[float, float]]] | None = None,
                      start: Mapping[str, float] | None = None, dt: float = 1e-3) -> MachineReference:
    """The reference of ``preset_name`` driven through ``profile`` (default: its cycle,
    :data:`PRESET_CYCLES`) from ``start`` at ``dt`` [s] ticks."""
    if profile is None and start is None:
        return _preset_reference(preset_name, dt)
    default_profile, default_start = PRESET_CYCLES.get(preset_name, (DIGGING_CYCLE, {}))
    params = preset(preset_name)
    run = run_profile(params, profile or default_profile, default_start if start is None else start, dt)
    positions, rates = {}, {}
    for i, name in enumerate(params.names):
        at = L.PUMP_STATES + i * L.FUNCTION_STATES
        positions[name] = run.states[:, at + L.POSITION].copy()
        rates[name] = run.states[:, at + L.RATE].copy()
    return MachineReference(run.t, positions, rates)


@cache
def _preset_reference(preset_name: str, dt: float) -> MachineReference:
    profile, start = PRESET_CYCLES[preset_name]
    return profile_reference(preset_name, profile, start, dt)
