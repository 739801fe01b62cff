"""The one table of units a DBC may give its signals, each with its factor to SI.

A DBC's unit string is free text; :func:`factor_to` converts between two of the units
below through their SI factors (``value_in_to = value_in_from * factor``). A unit that
is not in the table, or a pair of different quantities, is a :class:`UnitError`.

Spellings real J1939 and CANopen files use are in the table as they stand (``Bar``,
``kph``, ``revs``, ``degrees/s``, ``degree C``, ``Volts``). Temperatures convert by a
factor only within one scale: degrees Celsius and kelvin differ by an offset, so
they are two quantities here (``degC``, ``K``).
"""
from __future__ import annotations

import math

from hydrahil.errors import UnitError

#: Unit string -> (factor to the SI unit, SI unit). Dimensionless ratios share "1".
UNITS: dict[str, tuple[float, str]] = {
    # length
    "m": (1.0, "m"), "cm": (1e-2, "m"), "mm": (1e-3, "m"), "um": (1e-6, "m"), "\u00b5m": (1e-6, "m"),
    "\u03bcm": (1e-6, "m"), "in": (0.0254, "m"),
    # pressure
    "Pa": (1.0, "Pa"), "hPa": (1e2, "Pa"), "kPa": (1e3, "Pa"), "MPa": (1e6, "Pa"), "bar": (1e5, "Pa"),
    "Bar": (1e5, "Pa"), "mbar": (1e2, "Pa"), "psi": (6894.757293168361, "Pa"), "PSI": (6894.757293168361, "Pa"),
    # ratios
    "%": (1e-2, "1"), "1": (1.0, "1"), "-": (1.0, "1"), "": (1.0, "1"), "permille": (1e-3, "1"),
    # velocity
    "m/s": (1.0, "m/s"), "mm/s": (1e-3, "m/s"), "cm/s": (1e-2, "m/s"), "km/h": (1 / 3.6, "m/s"),
    "kph": (1 / 3.6, "m/s"),
    # acceleration
    "m/s^2": (1.0, "m/s^2"), "m/s2": (1.0, "m/s^2"), "m/s\u00b2": (1.0, "m/s^2"), "mm/s^2": (1e-3, "m/s^2"),
    "g": (9.80665, "m/s^2"),
    # angular velocity (speed)
    "rad/s": (1.0, "rad/s"), "rpm": (2 * math.pi / 60, "rad/s"), "RPM": (2 * math.pi / 60, "rad/s"),
    "1/min": (2 * math.pi / 60, "rad/s"), "r/min": (2 * math.pi / 60, "rad/s"), "rev/min": (2 * math.pi / 60, "rad/s"),
    "rev/s": (2 * math.pi, "rad/s"), "deg/s": (math.pi / 180, "rad/s"), "degrees/s": (math.pi / 180, "rad/s"),
    "\u00b0/s": (math.pi / 180, "rad/s"),
    # angle (position of a shaft or a joint)
    "rad": (1.0, "rad"), "mrad": (1e-3, "rad"), "deg": (math.pi / 180, "rad"), "degree": (math.pi / 180, "rad"),
    "degrees": (math.pi / 180, "rad"), "\u00b0": (math.pi / 180, "rad"), "rev": (2 * math.pi, "rad"),
    "revs": (2 * math.pi, "rad"),
    # temperature: one factor per scale (Celsius and kelvin differ by an offset)
    "degC": (1.0, "degC"), "\u00b0C": (1.0, "degC"), "deg C": (1.0, "degC"), "degree C": (1.0, "degC"),
    "C": (1.0, "degC"),  # as DBCs label temperatures (a charge in coulomb never travels on CAN)
    "K": (1.0, "K"), "degK": (1.0, "K"),
    # electric
    "A": (1.0, "A"), "mA": (1e-3, "A"), "V": (1.0, "V"), "mV": (1e-3, "V"), "Volts": (1.0, "V"),
    # force, torque, flow, time
    "N": (1.0, "N"), "kN": (1e3, "N"), "Nm": (1.0, "N m"), "N*m": (1.0, "N m"), "N m": (1.0, "N m"),
    "m^3/s": (1.0, "m^3/s"), "l/min": (1e-3 / 60, "m^3/s"), "L/min": (1e-3 / 60, "m^3/s"),
    "l/h": (1e-3 / 3600, "m^3/s"), "L/h": (1e-3 / 3600, "m^3/s"), "cm3/s": (1e-6, "m^3/s"),
    "s": (1.0, "s"), "ms": (1e-3, "s"), "us": (1e-6, "s"),
}


def to_si(unit: str | None, what: str = "signal") -> tuple[float, str]:
    """``(factor, SI unit)`` of ``unit`` (None or blank: dimensionless); ``what`` names it in the error."""
    key = (unit or "").strip()
    try:
        return UNITS[key]
    except KeyError:
        raise UnitError(f"{what}: unit {key!r} is not one hydrahil converts "
                        f"(known: {', '.join(sorted(u for u in UNITS if u))})") from None


def factor_to(from_unit: str | None, to_unit: str | None, what: str = "signal") -> float:
    """Factor turning a value in ``from_unit`` into ``to_unit``; :class:`UnitError` across quantities."""
    f_from, si_from = to_si(from_unit, what)
    f_to, si_to = to_si(to_unit, what)
    if si_from != si_to:
        raise UnitError(f"{what}: unit {from_unit!r} ({si_from}) cannot convert to {to_unit!r} ({si_to})")
    return f_from / f_to
