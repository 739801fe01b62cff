"""Base class of the discrete-time control laws run by the controller node."""
from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import ClassVar

from hydrahil.errors import ConfigError


@dataclass(frozen=True)
class GainSpace:
    """The searchable gains of a law, declared by the law class.

    Attributes
    ----------
    names : tuple of str
        The gains, keyword options of the law (of :class:`~hydrahil.controllers.robust_pi.RobustPIPrinted`:
        multipliers of its Eq. (35) gains).
    low, high : tuple of float
        Search box, one bound per gain (the book gives none).
    printed : dict
        Label -> gain values of the book (``printed``) or of the project (``default``).
    """

    names: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]
    printed: dict

    def __post_init__(self):
        sizes = {len(self.names), len(self.low), len(self.high), *(len(v) for v in self.printed.values())}
        if len(sizes) != 1:
            raise ValueError(f"gain space {self.names}: names, bounds and values differ in length")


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
    #: Searchable gains: keyword option -> ``(low, high)`` of the search box (None: not searchable).
    gain_box: ClassVar[dict[str, tuple[float, float]] | None] = None
    #: What the keyword defaults of those gains are: the book's ``printed`` ones or the project's ``default``.
    gain_defaults = "printed"

    @classmethod
    def gain_space(cls) -> GainSpace | None:
        """The searchable gains, from :attr:`gain_box` and the defaults of the constructor."""
        if cls.gain_box is None:
            return None
        parameters = inspect.signature(cls).parameters
        names = tuple(cls.gain_box)
        low, high = zip(*cls.gain_box.values(), strict=False)
        return GainSpace(names, low, high, {cls.gain_defaults: tuple(parameters[n].default for n in names)})
    #: Sensor signals ``step`` reads (None: every one of the drive's); ``LoadPressure`` [bar] in a
    #: valve-cylinder law is ``PressureA - PressureB`` where the signals carry no load pressure.
    signals_used: tuple[str, ...] | None = None
    #: names of the printed gain sets the law takes as ``gains="..."`` (``--gains``)
    printed_gain_sets: tuple[str, ...] = ()

    def __init__(self, cycle_s: float):
        if not cycle_s > 0:
            raise ConfigError(f"controller cycle must be > 0 s, got {cycle_s}")
        self.cycle_s = float(cycle_s)

    def reset(self) -> None:
        """Clear the internal state."""

    def step(self, signals: dict[str, float], reference: float) -> dict[str, float]:
        """One controller cycle: signals [DBC units], reference [SI] -> commands [DBC units]."""
        raise NotImplementedError
