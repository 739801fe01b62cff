"""hydrahil.testing used as a user would: a controller under test on the same bus."""
import threading

import pytest

from hydrahil.bus.transport import open_bus
from hydrahil.nodes.factory import build_controller_node
from hydrahil.nodes.plant_node import PlantState
from hydrahil.runtime.realtime import run_realtime
from hydrahil.testing import PlantUnderTest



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


def test_user_ecu_settles_and_rides_a_load_step():
    with PlantUnderTest(channel="hil-ecu-1") as hil:
        stop = threading.Event()
        ecu = _controller_in_thread("hil-ecu-1", 2.0, stop)
        hil.at(1.0, F0=100.0)
        trace = hil.run(2.0)
        ecu.join()
    trace.assert_settles(0.1, within_s=1.0, band=0.05)
    assert trace.first_time_in(PlantState.RUNNING) is not None
    assert trace.latency_us()["n"] > 100
    with pytest.raises(AssertionError, match="budget"):
        trace.assert_latency_p99(budget_us=0.001)  # the helper really compares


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
