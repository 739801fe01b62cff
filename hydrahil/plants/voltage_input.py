"""Drives commanded by a valve voltage: the held input and its fail-safe value."""
from __future__ import annotations

from typing import Any

from hydrahil.plants.base import Plant


def saturate_voltage(u: float, p: Any) -> float:
    """Valve voltage clipped to the input range ``+-p.u_max`` [V]."""
    return min(max(u, -p.u_max), p.u_max)


class VoltageDrivenPlant(Plant):
    """A plant whose only command is ``ValveVoltage`` [V], held between frames.

    ``params`` is the model's parameter set (with ``u_max`` [V]); subclasses saturate the
    voltage in their model and set ``state``.
    """

    def __init__(self, params):
        super().__init__()
        self.params = params
        self.voltage = 0.0
        self.substeps_used = 0

    def apply_command(self, signals: dict[str, float]) -> None:
        """Hold ``ValveVoltage`` [V]."""
        self.voltage = signals["ValveVoltage"]

    def fail_safe(self) -> None:
        """Zero valve voltage: the valve returns to centre."""
        self.voltage = 0.0

    @property
    def held_commands(self) -> tuple[float, ...]:
        """The valve voltage held now [V]."""
        return (self.voltage,)
