"""What an exported FMU's modelDescription says: names, causality, SI units, display units, step."""
from __future__ import annotations

from dataclasses import fields

import pytest
from fmpy import read_model_description
from fmu_export_harness import CASES

from hydrahil import __version__
from hydrahil.drives import get_drive
from hydrahil.errors import ConfigError
from hydrahil.fmu_export.si_units import base_exponents
from hydrahil.nodes.factory import build_plant_node

#: Units every valve-cylinder export must state: variable -> (unit, display unit).
VALVE_CYLINDER_UNITS = {
    "ValveCommand": ("1", "%"), "Ps": ("Pa", None), "F0": ("N", None), "m": ("kg", None), "d": ("N s/m", None),
    "beta": ("Pa", None), "A": ("m^2", None), "Cl": ("m^3/(s Pa)", None), "Cd": ("-", None), "x0": ("m", None),
    "PistonPosition": ("m", None), "PistonVelocity": ("m/s", None), "PressureA": ("Pa", "bar"),
    "SpoolPosition": ("1", "%"), "state.p1": ("Pa", None), "state.xv": ("m", None),
}


def variables_of(path):
    description = read_model_description(str(path))
    return description, {v.name: v for v in description.modelVariables}


@pytest.mark.parametrize("model, fmi", CASES)
def test_names_and_causalities_are_the_drives(fmus, model, fmi):
    drive = get_drive(model)
    description, variables = variables_of(fmus.get(model, fmi))
    plant = drive.make_plant()
    commands = {c.name for c in drive.contract if c.sender == "controller"}
    loads = {f.name for f in fields(plant.params) if f.name in ("F0", "FL", "Ps")}
    parameters = {f.name for f in fields(plant.params)} - loads | {"x0"}
    outputs = set(plant.sensors()) | {f"state.{n}" for n in plant.state_names}
    by_causality = {c: {n for n, v in variables.items() if v.causality == c}
                    for c in ("input", "parameter", "output", "independent")}
    assert by_causality == {"input": commands | loads, "parameter": parameters, "output": outputs,
                            "independent": {"time"} if fmi == "3.0" else set()}
    assert description.fmiVersion == fmi and description.coSimulation is not None
    assert description.modelExchange is None
    assert float(description.defaultExperiment.stepSize) == build_plant_node(drive, record=False).period_s
    assert variables["x0"].variability == "fixed"
    assert {v.variability for n, v in variables.items() if v.causality == "parameter" and n not in ("x0", "p0")} \
        == {"tunable"}
    units = {u.name: u for u in description.unitDefinitions}
    for name, variable in variables.items():
        if name == "time":
            continue
        assert variable.unit in units, name
        assert variable.type == "Real" if fmi == "2.0" else variable.type == "Float64"
    for unit in units.values():   # every unit's base units are the ones its name says
        exponents = {k: getattr(unit.baseUnit, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")}
        assert {k: e for k, e in exponents.items() if e} == base_exponents(unit.name), unit.name


@pytest.mark.parametrize("fmi", ["3.0", "2.0"])
def test_the_valve_cylinder_states_its_si_units_and_can_display_units(fmus, fmi):
    description, variables = variables_of(fmus.get("valve-cylinder", fmi))
    for name, (unit, display) in VALVE_CYLINDER_UNITS.items():
        assert (variables[name].unit, variables[name].displayUnit) == (unit, display), name
    units = {u.name: u for u in description.unitDefinitions}
    pascal = units["Pa"]
    assert (pascal.baseUnit.kg, pascal.baseUnit.m, pascal.baseUnit.s) == (1, -1, -2)
    assert [(d.name, d.factor) for d in pascal.displayUnits] == [("bar", 1e-5)]
    assert [(d.name, d.factor) for d in units["1"].displayUnits] == [("%", 100.0)]
    assert float(variables["m"].start) == 12.3 and float(variables["Ps"].start) == 17e6
    assert variables["m"].description == "load mass"
    assert (description.description, description.version) == ("hydrahil's valve-cylinder plant", __version__)


def test_the_pump_speeds_display_in_rpm(fmus):
    _, variables = variables_of(fmus.get("pump-cylinder", "3.0"))
    for name in ("MotorSpeed", "MotorSpeedCommand"):
        assert (variables[name].unit, variables[name].displayUnit) == ("rad/s", "rpm")
    assert variables["p0"].variability == "fixed"


@pytest.mark.parametrize("unit, exponents", [
    ("N s/m", {"kg": 1, "s": -1}), ("m^3/(s Pa)", {"m": 4, "s": 1, "kg": -1}), ("rad/s/V", {"rad": 1, "s": 2, "kg": -1,
     "m": -2, "A": 1}), ("m V^-1 s^-3", {"m": -1, "kg": -1, "A": 1}), ("1/s^2", {"s": -2}), ("-", {}), ("1", {}),
    ("N m s/rad", {"kg": 1, "m": 2, "s": -1, "rad": -1}), ("kg m^2", {"kg": 1, "m": 2})])
def test_si_unit_strings_read_as_base_units(unit, exponents):
    assert base_exponents(unit) == exponents


@pytest.mark.parametrize("unit", ["furlong", "m^3/(s Pa", "m//s", "bar"])
def test_a_unit_the_grammar_does_not_read_is_refused(unit):
    with pytest.raises(ConfigError, match="unit"):
        base_exponents(unit)
