"""FMUs with events, discrete states and direct feedthrough, as a real user's FMU has them.

``accumulator_charger`` (C, FMI 2.0 ME + CS): a pump charges an accumulator under a pressure
switch with hysteresis. Its pressure is piecewise linear in time, so the reference below is
exact: the time event (controller enabled at 0.1 s), every state event (switch at 10 and
12 MPa), the discrete states (``pump_on``, the ``starts`` counter) and the pressure follow
from the parameters in closed form.

``ValveAmplifier`` (Python, pythonfmu3, FMI 3.0 CS): coil current as a direct feedthrough of
the command, a step counter and a watchdog time event met at a communication point.

``ServoValve`` (Python, pythonfmu, FMI 2.0 CS): a first-order spool lag integrated exactly over
each step, a discrete ``saturated`` output, and no units (pythonfmu writes none).
"""
from __future__ import annotations

import math

import fmpy
import fmpy.validation
import numpy as np
import pytest
from fmpy import instantiate_fmu, read_model_description
from held_inputs import held_signal, on_grid, simulate_held

DT = 1e-3  # [s]
STEPS = 2000
DEMAND = np.where(np.arange(STEPS) < 1250, 5e-6, 1e-5)  # held consumer flow [m^3/s], a step at 1.25 s
# the FMU's parameters and start value
BETA, VOLUME, PUMP_FLOW, P_LOW, P_HIGH, T_ENABLE, P_START = 1e9, 1e-3, 2e-5, 10e6, 12e6, 0.1, 5.25e6


def accumulator_reference(demand: np.ndarray, dt: float):
    """Exact run of the charging circuit with ``demand[k]`` held over step k.

    Returns ``(samples, events)``: ``samples`` rows ``(pressure [Pa], pump_on, starts)`` at the
    start and after each step; ``events`` rows ``(time [s], pump_on, starts)`` after each event.
    """
    t, pressure, pump_on, starts, enabled = 0.0, P_START, False, 0, False
    samples, events = [(pressure, pump_on, starts)], []
    for k, flow in enumerate(demand):
        end = (k + 1) * dt
        while True:
            rate = BETA / VOLUME * (PUMP_FLOW * pump_on - flow)
            if not enabled:
                due = T_ENABLE
            elif pump_on:
                due = t + (P_HIGH - pressure) / rate if rate > 0 else np.inf
            else:
                due = t + (pressure - P_LOW) / -rate if rate < 0 else np.inf
            if due > end:
                pressure += rate * (end - t)
                t = end
                break
            pressure += rate * (due - t)
            t = due
            if not enabled:
                enabled = True
            if pump_on and pressure >= P_HIGH * (1 - 1e-12):
                pump_on = False
            elif not pump_on and pressure <= P_LOW * (1 + 1e-12):
                pump_on, starts = True, starts + 1
            events.append((t, pump_on, starts))
        samples.append((pressure, pump_on, starts))
    return np.array(samples, dtype=float), np.array(events, dtype=float)


SAMPLES, EVENTS = accumulator_reference(DEMAND, DT)
OUTPUTS = ("pressure", "pump_on", "starts", "net_flow")


def test_reference_has_the_time_event_and_several_switchings():
    assert EVENTS[0, 0] == T_ENABLE and EVENTS[0, 1:].tolist() == [1.0, 1.0]
    assert len(EVENTS) >= 7 and EVENTS[-1, 2] >= 4


def test_accumulator_passes_fmpy_validation(c_accumulator_fmu):
    assert fmpy.validation.validate_fmu(str(c_accumulator_fmu)) == []


def switchings(result: np.ndarray) -> np.ndarray:
    """Rows ``(time, pump_on, starts)`` where the result's ``pump_on`` changes, after the change."""
    after = np.flatnonzero(np.diff(result["pump_on"].astype(int))) + 1
    return np.column_stack([result["time"][after], result["pump_on"][after], result["starts"][after]])


def test_model_exchange_meets_every_event_at_its_time(c_accumulator_fmu):
    """FMPy's CVode locates the switchings within 1e-9 s (measured 2e-10 s) and meets the
    time event exactly; pressure and discrete states between events are the exact ones."""
    result = fmpy.simulate_fmu(str(c_accumulator_fmu), fmi_type="ModelExchange", stop_time=STEPS * DT,
                               output_interval=DT, input=held_signal(DT, {"demand": DEMAND}),
                               relative_tolerance=1e-10, output=list(OUTPUTS))
    found = switchings(result)
    assert found.shape == EVENTS.shape
    assert np.abs(found[:, 0] - EVENTS[:, 0]).max() < 1e-9
    assert np.array_equal(found[:, 1:], EVENTS[:, 1:])
    sampled = on_grid(result, DT * np.arange(STEPS + 1), OUTPUTS)
    assert np.abs(sampled[:, 0] - SAMPLES[:, 0]).max() < 1e-2  # [Pa] of 12 MPa; measured 2e-3
    assert np.array_equal(sampled[:, 1:3], SAMPLES[:, 1:])


def test_model_exchange_shows_the_direct_feedthrough_at_the_input_step(c_accumulator_fmu):
    """At 1.25 s the demand steps: ``net_flow`` jumps at that instant, the pressure does not."""
    result = fmpy.simulate_fmu(str(c_accumulator_fmu), fmi_type="ModelExchange", stop_time=STEPS * DT,
                               output_interval=DT, input=held_signal(DT, {"demand": DEMAND}),
                               relative_tolerance=1e-10, output=list(OUTPUTS))
    at_step = result[np.isclose(result["time"], 1.25, rtol=0.0, atol=1e-12)]
    before, after = at_step[0], at_step[-1]
    assert before["pressure"] == pytest.approx(after["pressure"], rel=1e-12)
    assert before["net_flow"] - after["net_flow"] == pytest.approx(DEMAND[1250] - DEMAND[1249], rel=1e-9)


def test_co_simulation_steps_through_the_events(c_accumulator_fmu):
    """The FMU's own RK4 meets the time event and bisects each state event to 1e-13 s inside a
    step; the discrete outputs show each event at the first communication point after it."""
    sampled = simulate_held(c_accumulator_fmu, DT, {"demand": DEMAND}, OUTPUTS, fmi_type="CoSimulation")
    assert np.abs(sampled[:, 0] - SAMPLES[:, 0]).max() < 1e-3  # [Pa] of 12 MPa
    assert np.array_equal(sampled[:, 1:3], SAMPLES[:, 1:])


def instantiated(fmu_file, into):
    """``(fmu, value references by name)``: the Co-Simulation of ``fmu_file`` unzipped ``into`` a folder."""
    description = read_model_description(str(fmu_file))
    refs = {v.name: v.valueReference for v in description.modelVariables}
    return instantiate_fmu(fmpy.extract(str(fmu_file), str(into)), description, fmi_type="CoSimulation"), refs


def test_net_flow_follows_the_input_without_a_step(c_accumulator_fmu, tmp_path):
    """Direct feedthrough through the FMI calls: set ``demand``, read ``net_flow``, no step between."""
    fmu, refs = instantiated(c_accumulator_fmu, tmp_path)
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        for demand in (0.0, 3e-6, 7e-6):
            fmu.setReal([refs["demand"]], [demand])
            assert fmu.getReal([refs["net_flow"]]) == [-demand]
        fmu.terminate()
    finally:
        fmu.freeInstance()


AMPLIFIER_STEP = 0.01  # [s]
COMMAND = np.repeat([10.0, 50.0, -20.0, 80.0], 25)  # held command [%]
GAIN, WATCHDOG_TIME = 0.004, 0.5  # [A/%], [s]


def test_amplifier_passes_fmpy_validation(python_amplifier_fmu):
    assert fmpy.validation.validate_fmu(str(python_amplifier_fmu)) == []
    assert read_model_description(str(python_amplifier_fmu)).fmiVersion == "3.0"


def test_amplifier_counts_steps_and_trips_its_watchdog_at_its_time(python_amplifier_fmu):
    """After step k (at ``(k+1) h``) the current is ``gain`` times the command held in it while
    enabled; the watchdog trips at the first communication point at or after 0.5 s."""
    sampled = simulate_held(python_amplifier_fmu, AMPLIFIER_STEP, {"command": COMMAND},
                            ("current", "steps", "enabled"), fmi_type="CoSimulation")
    times = AMPLIFIER_STEP * np.arange(1, len(COMMAND) + 1)
    enabled = times < WATCHDOG_TIME - 1e-9
    assert np.array_equal(sampled[1:, 1], np.arange(1, len(COMMAND) + 1))
    assert np.array_equal(sampled[1:, 2], enabled.astype(float))
    assert np.allclose(sampled[1:, 0], np.where(enabled, GAIN * COMMAND, 0.0), rtol=1e-15, atol=0.0)


def test_amplifier_current_follows_the_command_without_a_step(python_amplifier_fmu, tmp_path):
    """Direct feedthrough through the FMI 3 calls: set ``command``, read ``current``, no step between."""
    fmu, refs = instantiated(python_amplifier_fmu, tmp_path)
    try:
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        for command in (0.0, 25.0, -75.0):
            fmu.setFloat64([refs["command"]], [command])
            assert fmu.getFloat64([refs["current"]]) == [pytest.approx(GAIN * command, rel=1e-15)]
        fmu.terminate()
    finally:
        fmu.freeInstance()


SERVO_COMMAND = np.repeat([50.0, 150.0, -20.0, -300.0], 10)  # held command [%]
SERVO_TAU = 0.005  # [s]


def test_servo_valve_passes_fmpy_validation_without_units(python_servo_valve_fmu):
    description = read_model_description(str(python_servo_valve_fmu))
    assert fmpy.validation.validate_fmu(str(python_servo_valve_fmu)) == []
    assert description.fmiVersion == "2.0" and description.unitDefinitions == []
    assert all(v.unit is None for v in description.modelVariables)


def test_servo_valve_lags_the_clipped_command_exactly(python_servo_valve_fmu):
    """After each step of 1 ms the spool is the exact lag of the command held in it, clipped
    to +-100 %; ``saturated`` says whether the clip acted in that step."""
    sampled = simulate_held(python_servo_valve_fmu, DT, {"command": SERVO_COMMAND}, ("spool", "saturated"),
                            fmi_type="CoSimulation")
    spool, expected = 0.0, [0.0]
    for command in SERVO_COMMAND:
        target = min(max(command, -100.0), 100.0)
        spool = target + (spool - target) * math.exp(-DT / SERVO_TAU)
        expected.append(spool)
    assert np.allclose(sampled[:, 0], expected, rtol=1e-14, atol=1e-12)
    assert np.array_equal(sampled[1:, 1], (np.abs(SERVO_COMMAND) > 100.0).astype(float))
