"""Every plant of the registry exported as FMI 3.0 and 2.0: FMPy validates it and its
``simulate_fmu`` equals the native plant advanced with the same held inputs."""
from __future__ import annotations

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu
from fmu_export_harness import CASES, DURATION_S, fmu_input, held_commands, held_loads, native_run

from hydrahil.drives import get_drive
from hydrahil.nodes.factory import build_plant_node

#: Start values that change each model's result: a parameter and the initial position.
START_VALUES = {
    "valve-cylinder": {"m": 13.4, "x0": 0.1},
    "valve-cylinder-j1939": {"d": 300.0, "x0": 0.2},
    "eha": {"m": 15.0, "x0": 0.1},
    "identified": {"a2": 400.0, "x0": 0.05},
    "pump-cylinder": {"m": 120.0, "x0": 0.02},
    "arm2": {"m2": 7.0, "x0": 0.2},
}


def simulate(path, drive, tick_s, commands, loads, start_values=None):
    outputs = [f"state.{n}" for n in drive.make_plant().state_names] + list(drive.make_plant().sensors())
    result = fmpy.simulate_fmu(str(path), stop_time=len(next(iter(commands.values()))) * tick_s,
                               output_interval=tick_s, input=fmu_input(drive, tick_s, commands, loads),
                               output=outputs, start_values=start_values or {})
    return {name: result[name] for name in outputs}


def assert_equal_runs(exported, native):
    assert set(exported) == set(native)
    for name, values in native.items():
        assert len(exported[name]) == len(values), name
        scale = max(np.abs(values).max(), 1e-300)
        np.testing.assert_allclose(exported[name], values, rtol=1e-9, atol=1e-9 * scale, err_msg=name)


def case(model):
    drive = get_drive(model)
    tick_s = build_plant_node(drive, record=False).period_s
    ticks = round(DURATION_S / tick_s)
    return drive, tick_s, held_commands(drive, ticks), held_loads(drive, ticks)


@pytest.mark.parametrize("model, fmi", CASES)
def test_fmpy_validates_the_exported_fmu(fmus, model, fmi):
    assert validate_fmu(str(fmus.get(model, fmi))) == []


@pytest.mark.parametrize("model, fmi", CASES)
def test_simulate_fmu_equals_the_native_plant_with_the_same_held_inputs(fmus, model, fmi):
    drive, tick_s, commands, loads = case(model)
    exported = simulate(fmus.get(model, fmi), drive, tick_s, commands, loads)
    native = native_run(drive, tick_s, commands, loads)
    assert_equal_runs(exported, native)
    moved = native[f"state.{drive.make_plant().state_names[0]}"]
    assert np.ptp(moved) > 1e-4   # the inputs moved the drive


@pytest.mark.parametrize("model, fmi", CASES)
def test_start_values_change_the_result_as_in_the_native_plant(fmus, model, fmi):
    drive, tick_s, commands, loads = case(model)
    start = START_VALUES[model]
    exported = simulate(fmus.get(model, fmi), drive, tick_s, commands, loads, start)
    params = {name: value for name, value in start.items() if name != "x0"}
    changed = native_run(drive, tick_s, commands, loads, params, start["x0"])
    assert_equal_runs(exported, changed)
    nominal = native_run(drive, tick_s, commands, loads)
    for name in nominal:   # every output of the changed run is another one (the first state by x0 at least)
        if name.startswith("state.") and name.endswith(drive.make_plant().state_names[0]):
            assert np.abs(changed[name] - nominal[name]).max() > 1e-3 * start["x0"], name
    parameter_only = native_run(drive, tick_s, commands, loads, params)
    first_sensor = next(iter(drive.make_plant().sensors()))
    assert np.abs(parameter_only[first_sensor] - nominal[first_sensor]).max() > 1e-9
