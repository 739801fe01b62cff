"""Nothing lost, and back again: recordings of faulted runs, peers that restart, frozen senders."""
import can
import pytest
from faults_harness import run_faulted
from nodes_harness import Wire

from hydrahil.nodes.controller_node import ControllerState
from hydrahil.nodes.factory import build_controller_node, build_plant_node
from hydrahil.nodes.plant_node import PlantState

MANY_FAULTS = ("drop:0.05:0.02:sender=controller", "duplicate:0.1:0.01", "bad-crc:0.12:0.01:sender=controller",
               "delay:0.15:0.02:ms=4", "flood:0.2:0.01", "bus-off:0.23:0.01:sender=controller",
               "wrong-dlc:0.25:0.01", "delay:0.28:inf:sender=controller,ms=3")


@pytest.mark.parametrize("suffix", [".log", ".blf"])
def test_recording_of_a_faulted_run_holds_every_frame_put_on_the_bus(tmp_path, suffix):
    path = tmp_path / f"faulted{suffix}"
    logger = can.Logger(str(path))
    try:
        session, link, _ = run_faulted(*MANY_FAULTS, duration=0.3, logger=logger, drop=0.01, corrupt=0.01)
    finally:
        logger.stop()
    with can.LogReader(str(path)) as reader:
        on_file = sum(1 for _ in reader)
    counts = session.frame_accounting(link)
    assert counts["balanced"], counts
    assert on_file == counts["recorded"] == counts["carried"] - link.dropped
    assert counts["withheld"] > 0 and counts["added"] > 0 and counts["queue_overflow"] > 0 and link.dropped > 0
    assert not session.monitor.failures() and not session.monitor.violations


def test_a_controller_that_disappears_leaves_the_plant_safe_for_good():
    session, _, _ = run_faulted("drop:0.1:inf:sender=controller", duration=0.3)
    assert session.plant.state is PlantState.FAIL_SAFE and session.plant.fail_safe_entries == 1
    assert session.plant.plant.xv_cmd == 0.0


def test_a_frozen_counter_never_passes_after_the_timeout():
    session, _, _ = run_faulted("freeze-counter:0.1:0.1:sender=controller", duration=0.3)
    plant = session.plant
    assert plant.fail_safe_entries == 1  # a frozen frame accepted after the timeout would re-enter
    assert plant.inbox.rejected["counter"] >= 99


def _round(plant, controller, pw, cw, t, controller_alive=True):
    """One lockstep round by hand: plant tick, sensors out, controller tick, commands back."""
    plant.on_tick(t)
    pw.deliver(*([controller] if controller_alive else []), now=t + 1e-4)
    if controller_alive:
        controller.on_tick(t + 2e-4)
    return cw.deliver(plant, now=t + 3e-4)


@pytest.mark.parametrize("collides", [True, False])
def test_a_restarted_controller_is_heard_again_after_a_gap(collides):
    plant = build_plant_node(record=False)
    first = build_controller_node(reference="step:0.05", record=False)
    pw, cw = Wire(), Wire()
    plant.start(0.0, pw.send)
    first.start(0.0, cw.send)
    t, last_counter = 0.0, None
    # run until the last command's counter equals the restarted controller's first (1), or not
    while t < 0.05 or (last_counter == 1) != collides:
        t += 1e-3
        sent = _round(plant, first, pw, cw, t)
        last_counter = next((m.data[2] for m in reversed(sent) if m.arbitration_id == 128), last_counter)  # profile 5
    assert plant.state is PlantState.RUNNING
    for _ in range(20):  # the controller process is gone
        t += 1e-3
        _round(plant, first, pw, cw, t, controller_alive=False)
    assert plant.state is PlantState.FAIL_SAFE
    lost_before = plant.inbox.lost
    restarted = build_controller_node(reference="step:0.05", record=False)  # counters start over
    cw = Wire()
    restarted.start(t, cw.send)
    rounds = 0
    while plant.state is not PlantState.RUNNING:
        t += 1e-3
        rounds += 1
        _round(plant, restarted, pw, cw, t)
        assert rounds < 5
    # first command frame: counter 1. Repeating the last one heard, it is taken for a
    # frozen sender and rejected; the next is accepted. Either way no loss is counted.
    assert rounds == (3 if collides else 2)
    assert plant.inbox.rejected["counter"] == int(collides)
    assert plant.inbox.lost == lost_before


def test_a_restarted_plant_is_heard_by_the_controller_again():
    controller = build_controller_node(reference="step:0.05", record=False)
    plant = build_plant_node(record=False)
    pw, cw = Wire(), Wire()
    plant.start(0.0, pw.send)
    controller.start(0.0, cw.send)
    t = 0.0
    for _ in range(50):
        t += 1e-3
        _round(plant, controller, pw, cw, t)
    for _ in range(10):  # the emulator is gone: no sensor frames
        t += 1e-3
        controller.on_tick(t + 2e-4)
        cw.frames.clear()
    assert controller.state is ControllerState.STALE
    lost_before = controller.inbox.lost
    plant = build_plant_node(record=False)
    pw = Wire()
    plant.start(t, pw.send)
    for _ in range(2):
        t += 1e-3
        _round(plant, controller, pw, cw, t)
    assert controller.state is ControllerState.RUNNING and controller.inbox.lost == lost_before
