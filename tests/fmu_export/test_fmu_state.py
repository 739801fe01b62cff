"""An exported FMU gets and sets its state: a run continued from a saved state repeats itself."""
from __future__ import annotations

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave


def instantiated(path, fmi):
    description = read_model_description(str(path))
    token = description.instantiationToken if fmi == "3.0" else description.guid
    slave = (FMU3Slave if fmi == "3.0" else FMU2Slave)(
        guid=token, unzipDirectory=extract(str(path)), modelIdentifier=description.coSimulation.modelIdentifier,
        instanceName="state")
    slave.instantiate()
    if fmi == "2.0":
        slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    return description, slave


@pytest.mark.parametrize("fmi", ["3.0", "2.0"])
def test_a_saved_state_restored_repeats_the_run(fmus, fmi):
    description, slave = instantiated(fmus.get("pump-cylinder", fmi), fmi)
    assert description.coSimulation.canGetAndSetFMUstate
    refs = {v.name: v.valueReference for v in description.modelVariables}
    get, put = (slave.getFloat64, slave.setFloat64) if fmi == "3.0" else (slave.getReal, slave.setReal)
    outputs = [refs[n] for n in ("state.x", "state.p1", "MotorCurrent")]
    put([refs["MotorSpeedCommand"]], [60.0])
    for k in range(20):
        slave.doStep(k * 1e-3, 1e-3)
    saved = slave.getFMUState()

    def run_on():
        put([refs["MotorSpeedCommand"], refs["F0"]], [-40.0, 300.0])
        rows = []
        for k in range(20, 50):
            slave.doStep(k * 1e-3, 1e-3)
            rows.append(get(outputs))
        return rows

    first = run_on()
    slave.setFMUState(saved)
    assert get(outputs) != first[-1]
    put([refs["MotorSpeedCommand"], refs["F0"]], [60.0, 0.0])   # the inputs as saved, then the same run
    assert run_on() == first
    slave.setFMUState(saved)   # a state restores more than once
    assert run_on() == first
    slave.freeFMUState(saved)
    slave.terminate()
    slave.freeInstance()
