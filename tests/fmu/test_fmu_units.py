"""An FMU variable's unit converts by name through hydrahil's table, else by the FMU's definition."""
from __future__ import annotations

import pytest
from fmpy.model_description import BaseUnit, DisplayUnit, ModelDescription, ModelVariable, SimpleType, Unit

from hydrahil.errors import UnitError
from hydrahil.plants.fmu.units import factor_from_fmu


def description(*units: Unit) -> ModelDescription:
    made = ModelDescription()
    made.unitDefinitions = list(units)
    return made


def variable(unit: str | None = None, declared: str | None = None) -> ModelVariable:
    made = ModelVariable(name="y", valueReference=0, type="Float64")
    made.unit = unit
    made.declaredType = None if declared is None else SimpleType(name="T", type="Float64", unit=declared)
    return made


def test_a_unit_of_the_table_converts_by_name():
    assert factor_from_fmu(variable("mm"), "m", description(), "y") == pytest.approx(1e-3)
    assert factor_from_fmu(variable(declared="kPa"), "bar", description(), "y") == pytest.approx(1e-2)


def test_a_unit_the_table_lacks_converts_by_its_definition():
    pressure = Unit(name="hbar", baseUnit=BaseUnit(kg=1, m=-1, s=-2, factor=1e7))   # hectobar, 1e7 Pa
    assert factor_from_fmu(variable("hbar"), "bar", description(pressure), "y") == pytest.approx(100.0)


def test_a_display_unit_converts_by_its_factor():
    pressure = Unit(name="Pa", baseUnit=BaseUnit(kg=1, m=-1, s=-2), displayUnits=[DisplayUnit(name="MPa_display",
                                                                                              factor=1e-6)])
    assert factor_from_fmu(variable("Pa"), "MPa_display", description(pressure), "y") == pytest.approx(1e-6)


@pytest.mark.parametrize(("unit", "units", "says"), [
    ("Pa", (), "cannot convert"),
    ("furlong", (), "is not one hydrahil converts"),
    ("degF", (Unit(name="degF", baseUnit=BaseUnit(K=1, factor=5 / 9, offset=255.37)),), "has an offset"),
    ("mol/s", (Unit(name="mol/s", baseUnit=BaseUnit(mol=1, s=-1)),), "no quantity hydrahil converts"),
])
def test_a_unit_that_does_not_convert_is_refused(unit, units, says):
    with pytest.raises(UnitError, match=says):
        factor_from_fmu(variable(unit), "m", description(*units), "output y")
