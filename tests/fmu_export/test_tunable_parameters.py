"""A tunable parameter set between steps acts as hydrahil's own mid-run override of it."""
from __future__ import annotations

import numpy as np
import pytest
from test_fmu_state import instantiated

from hydrahil.drives import get_drive


@pytest.mark.parametrize("fmi", ["3.0", "2.0"])
def test_a_parameter_set_between_steps_replaces_the_plants_from_that_step(fmus, fmi):
    description, slave = instantiated(fmus.get("valve-cylinder", fmi), fmi)
    refs = {v.name: v.valueReference for v in description.modelVariables}
    get, put = (slave.getFloat64, slave.setFloat64) if fmi == "3.0" else (slave.getReal, slave.setReal)
    plant = get_drive("valve-cylinder").make_plant()
    put([refs["ValveCommand"]], [0.3])
    plant.apply_command({"ValveCommand": 30.0})
    exported, native = [], []
    for k in range(60):
        if k == 30:   # a heavier load and a leaking piston from here on
            put([refs["m"], refs["Cl"]], [20.0, 1e-11])
            plant.params = plant.params.with_overrides(m=20.0, Cl=1e-11)
        slave.doStep(k * 1e-3, 1e-3)
        plant.advance(1e-3)
        exported.append(get([refs["state.x"], refs["state.p1"]]))
        native.append([plant.state[0], plant.state[2]])
    np.testing.assert_allclose(exported, native, rtol=1e-12, atol=0.0)
    unchanged = get_drive("valve-cylinder").make_plant()
    unchanged.apply_command({"ValveCommand": 30.0})
    for _ in range(60):
        unchanged.advance(1e-3)
    assert abs(unchanged.state[2] - exported[-1][1]) > 1e3   # the parameters changed the pressure [Pa]
    slave.terminate()
    slave.freeInstance()
