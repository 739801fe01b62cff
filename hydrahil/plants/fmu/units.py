"""The unit of an FMU variable, converted through hydrahil's one unit table.

An FMU names a variable's unit (``unit``, or that of its ``declaredType``) and may define
it in ``UnitDefinitions``: SI base-unit exponents, a factor and an offset, and display
units. A unit name in :data:`hydrahil.matrix.units.UNITS` converts as on the DBC side; an
other name converts through its definition (factor to the SI unit its exponents make);
a model unit that is one of the variable's display units converts by the display factor.
"""
from __future__ import annotations

from typing import Any

from hydrahil.errors import UnitError
from hydrahil.matrix.units import UNITS, factor_to

#: SI base-unit exponents (kg, m, s, A, K, rad) -> SI unit of :data:`UNITS`.
_SI_BY_EXPONENTS = {
    (0, 1, 0, 0, 0, 0): "m", (1, -1, -2, 0, 0, 0): "Pa", (0, 0, 0, 0, 0, 0): "1", (0, 1, -1, 0, 0, 0): "m/s",
    (0, 1, -2, 0, 0, 0): "m/s^2", (0, 0, -1, 0, 0, 1): "rad/s", (0, 0, 0, 0, 0, 1): "rad", (0, 0, -1, 0, 0, 0): "rad/s",
    (1, 1, -2, 0, 0, 0): "N", (1, 2, -2, 0, 0, 0): "N m", (0, 3, -1, 0, 0, 0): "m^3/s", (0, 0, 1, 0, 0, 0): "s",
    (0, 0, 0, 1, 0, 0): "A", (1, 2, -3, -1, 0, 0): "V", (0, 0, 0, 0, 1, 0): "K",
}


def variable_unit(variable: Any) -> str:
    """The unit name of an FMU variable (its own, else its declared type's; "" when none)."""
    declared = variable.declaredType
    return variable.unit or (declared.unit if declared is not None else None) or ""


def factor_from_fmu(variable: Any, model_unit: str, description: Any, what: str) -> float:
    """Factor turning a value of FMU ``variable`` into ``model_unit`` (``model = fmu * factor``).

    ``description`` is the FMU's model description; a :class:`UnitError` naming ``what`` when
    the units are of different quantities, or the FMU's unit is neither in hydrahil's table
    nor defined by the FMU.
    """
    unit = variable_unit(variable)
    definition = next((u for u in description.unitDefinitions if u.name == unit), None)
    if definition is not None:
        shown = next((d for d in definition.displayUnits if d.name == model_unit), None)
        if shown is not None:
            if shown.offset:
                raise UnitError(f"{what}: display unit {model_unit!r} of {unit!r} has an offset")
            return shown.factor
    if unit in UNITS or definition is None or definition.baseUnit is None:
        return factor_to(unit, model_unit, what)
    base = definition.baseUnit
    if base.offset:
        raise UnitError(f"{what}: FMU unit {unit!r} has an offset ({base.offset}); hydrahil converts by factors")
    si = _SI_BY_EXPONENTS.get((base.kg, base.m, base.s, base.A, base.K, base.rad))
    if si is None or base.mol or base.cd:
        raise UnitError(f"{what}: FMU unit {unit!r} is no quantity hydrahil converts")
    return base.factor * factor_to(si, model_unit, what)
