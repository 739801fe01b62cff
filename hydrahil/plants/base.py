"""Base class of the emulated drives: a state, a held input and fixed-step advance."""
from __future__ import annotations

import math

from hydrahil.errors import PlantDiverged


class Plant:
    """An emulated drive stepped between CAN frames.

    Subclasses set ``state`` (SI), implement ``apply_command`` (DBC signals in, held until
    the next call), ``fail_safe`` and ``sensors`` (DBC signals out) and ``_advance``.
    """

    name = "base"
    state_names: tuple[str, ...] = ()
    #: SI unit of each state.
    state_units: tuple[str, ...] = ()
    #: Name and SI unit of each input held between frames (the node's ``held_commands``).
    held_command_names: tuple[str, ...] = ()
    held_command_units: tuple[str, ...] = ()

    def __init__(self):
        self.t = 0.0
        self.state: list[float] = []

    def apply_command(self, signals: dict[str, float]) -> None:
        """Hold the command ``signals`` [DBC units] from now on."""
        raise NotImplementedError

    def fail_safe(self) -> None:
        """Hold the fail-safe input (valve closed, motor stopped)."""
        raise NotImplementedError

    def sensors(self) -> dict[str, float]:
        """Sensor signals of the present state [DBC units], before quantisation."""
        raise NotImplementedError

    def advance(self, dt: float) -> None:
        """Integrate ``dt`` seconds with the held input; raise :class:`PlantDiverged` on NaN.

        A state that is not finite before the step, or arithmetic that fails during it
        (overflow, math domain), is reported the same way.
        """
        self._check_finite()
        try:
            self._advance(dt)
        except (ArithmeticError, ValueError) as exc:
            raise PlantDiverged(f"{self.name} integration failed at t={self.t:.6f} s: {exc}") from None
        self.t += dt
        self._check_finite()

    def _check_finite(self) -> None:
        if not all(map(math.isfinite, self.state)):
            raise PlantDiverged(f"{self.name} state not finite at t={self.t:.6f} s: "
                                + ", ".join(f"{n}={s}" for n, s in zip(self.state_names, self.state, strict=False)))

    def _advance(self, dt: float) -> None:
        raise NotImplementedError
