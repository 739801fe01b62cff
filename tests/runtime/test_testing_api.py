"""hydrahil.testing used as a user would: a controller under test on the same bus."""
import threading

import numpy as np
import pytest

from hydrahil.bus.link import CanLink
from hydrahil.bus.transport import open_bus
from hydrahil.nodes.factory import build_controller_node, build_plant_node
from hydrahil.nodes.plant_node import PlantState
from hydrahil.runtime.lockstep import drive_nodes
from hydrahil.runtime.realtime import run_realtime
from hydrahil.testing import PlantUnderTest, Trace


def _controller_in_thread(channel, duration, stop):
    node = build_controller_node(reference="step:0.1")
    bus = open_bus("virtual", channel)

    def target():
        try:
            run_realtime(node, bus, duration, stop, spin_s=0.0)
        finally:
            bus.shutdown()

    thread = threading.Thread(target=target, name="ecu-under-test")
    thread.start()
    return thread


LOAD_STEP_N = 100.0


def _oil_spring(params, x):
    """Stiffness of the oil columns and load spring with the valve closed at position ``x`` [N/m]."""
    v1, v2 = params.V0 + params.A * x, params.V0 + params.A * (params.L - x)
    return params.beta * params.A ** 2 * (1.0 / v1 + 1.0 / v2) + params.k


def test_user_ecu_settles_and_rides_a_load_step():
    with PlantUnderTest(channel="hil-ecu-1") as hil:
        stop = threading.Event()
        ecu = _controller_in_thread("hil-ecu-1", 2.0, stop)
        hil.at(1.0, F0=LOAD_STEP_N)
        trace = hil.run(2.0)
        ecu.join()
        params = hil.node.plant.params
    trace.assert_settles(0.1, within_s=1.0, band=0.05)
    assert trace.first_time_in(PlantState.RUNNING) is not None
    assert trace.latency_us()["n"] > 100
    with pytest.raises(AssertionError, match="budget"):
        trace.assert_latency_p99(budget_us=0.001)  # the helper really compares
    # The step compresses the oil columns before the valve answers: the piston gives way by
    # more than the static deflection F/k of the closed valve's oil spring and by about
    # twice it (a lightly damped spring's step response, 73 um here with the valve held
    # shut; the spool the controller dithers meanwhile adds a few um), then the integral
    # action brings it back; at rest the chambers carry the load, F/A.
    t, x = trace.t, trace.tracked
    before, after = (t > 0.6) & (t < 1.0), (t > 1.0) & (t < 1.2)
    static_m = LOAD_STEP_N / _oil_spring(params, 0.1)
    dip = float(np.median(x[before]) - x[after].min())
    print(f"load step: dip {dip * 1e6:.1f} um, static deflection {static_m * 1e6:.1f} um")
    assert static_m <= dip <= 2.5 * static_m
    load = params.A * (trace.signal("p1") - trace.signal("p2"))  # [N]
    rise = np.median(load[t > 1.8]) - np.median(load[before])
    print(f"load carried by the chambers rose by {rise:.1f} N")
    assert rise == pytest.approx(LOAD_STEP_N, rel=0.03)


def test_overshoot_check_judges_the_tracked_signal():
    plant, controller = build_plant_node(), build_controller_node(reference="step:0.1")
    drive_nodes({"plant": plant, "controller": controller}, CanLink(1_000_000, seed=0), 0.5)
    running = np.full(len(plant.trace), int(PlantState.RUNNING))
    trace = Trace(plant.trace, "PistonPosition", running, np.asarray(plant.latencies), plant.ticks, 0)
    x = plant.trace["PistonPosition"]
    past = (x.max() - 0.09) / (0.09 - x[0])  # settled at 0.1 m: 11 % of a step to 0.09 m
    assert trace.tracked_unit == "m" and past == pytest.approx(0.11, abs=0.01)
    assert trace.overshoot(0.09) == pytest.approx(past, rel=1e-9)
    trace.assert_overshoot_below(0.09, 1.01 * past)
    with pytest.raises(AssertionError, match="overshoot 11"):
        trace.assert_overshoot_below(0.09, 0.99 * past)
    trace.assert_overshoot_below(0.1, 0.01)


def test_plant_without_controller_stays_closed(hil_plant):
    trace = hil_plant.run(0.3)
    trace.assert_never_running()
    assert abs(trace.tracked).max() == 0.0 and trace.tracked_unit == "m"


def test_controller_loss_reaches_fail_safe_within_budget():
    with PlantUnderTest(channel="hil-ecu-2", timeout_cycles=3) as hil:
        stop = threading.Event()
        ecu = _controller_in_thread("hil-ecu-2", 0.6, stop)
        trace = hil.run(1.2)
        ecu.join()
    trace.assert_safe_within(after_s=0.6, cycles=3 + 5)  # watchdog + scheduling slack of a shared host


def test_unknown_parameter_is_refused_before_the_run(hil_plant):
    with pytest.raises(ValueError, match="unknown plant parameter"):
        hil_plant.at(0.1, load=3.0)
