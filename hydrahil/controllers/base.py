"""Base class of the discrete-time control laws run by the controller node."""
from __future__ import annotations


class ControlLaw:
    """A control law seen through the CAN matrix.

    ``step`` takes the newest decoded sensor signals in DBC names and units (for the
    valve cylinder: ``PistonPosition`` m, ``PistonVelocity`` m/s, ``PressureA`` and
    ``PressureB`` bar, ``SpoolPosition`` %) and the reference in SI units, and returns
    the command signals in DBC names and units (``{"ValveCommand": percent}``).
    Laws keep their own state (integrators); ``reset`` clears it.
    """

    #: name used by ``--law``
    name = "base"
    #: names of the printed gain sets the law takes as ``gains="..."`` (``--gains``)
    printed_gain_sets: tuple[str, ...] = ()

    def __init__(self, cycle_s: float):
        if not cycle_s > 0:
            raise ValueError(f"controller cycle must be > 0 s, got {cycle_s}")
        self.cycle_s = float(cycle_s)

    def reset(self) -> None:
        """Clear the internal state."""

    def step(self, signals: dict[str, float], reference: float) -> dict[str, float]:
        """One controller cycle: signals [DBC units], reference [SI] -> commands [DBC units]."""
        raise NotImplementedError
