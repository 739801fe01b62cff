"""Plant and controller nodes: watchdogs, fail-safe, E2E rejection, recovery, back to back."""
import can
import numpy as np
import pytest
from nodes_harness import Wire, connect, run_ticks

from hydrahil.controllers.base import ControlLaw
from hydrahil.drives import VALVE_CYLINDER
from hydrahil.nodes.controller_node import ControllerNode, ControllerState
from hydrahil.nodes.factory import build_plant_node, load_matrix
from hydrahil.nodes.plant_node import PlantState
from hydrahil.runtime.inprocess import run_pair


class ProportionalLaw(ControlLaw):
    """Test law: ValveCommand [%] = gain * (r - x)."""

    name = "p-test"

    def __init__(self, cycle_s=1e-3, gain=300.0):
        super().__init__(cycle_s)
        self.gain = gain

    def step(self, signals, reference):
        return {"ValveCommand": self.gain * (reference - signals["PistonPosition"])}


def make_pair(timeout_cycles=3, stale_cycles=3, trigger="event"):
    plant = build_plant_node(timeout_cycles=timeout_cycles)
    controller = ControllerNode(VALVE_CYLINDER, load_matrix(VALVE_CYLINDER), ProportionalLaw(),
                                lambda t: 0.1, trigger=trigger, stale_cycles=stale_cycles)
    return plant, controller


def decode_status(frames, codec, name):
    mc = codec.by_name[name]
    return [mc.decode(f.data) for f in frames if f.arbitration_id == mc.frame_id]


class TappedWire(Wire):
    """A wire that also keeps every frame sent through it (``deliver`` empties ``frames``)."""

    def __init__(self):
        super().__init__()
        self.sent = []

    def send(self, msg):
        self.sent.append(msg)
        super().send(msg)


def connect_tapped(plant, controller):
    pw, cw = TappedWire(), TappedWire()
    plant.start(0.0, pw.send)
    controller.start(0.0, cw.send)
    return pw, cw


@pytest.mark.parametrize("trigger", ["event", "cycle"])
def test_lockstep_pair_tracks_the_step(trigger):
    plant, controller = make_pair(trigger=trigger)
    pw, cw = connect(plant, controller)
    run_ticks(plant, controller, pw, cw, 600)
    assert plant.state is PlantState.RUNNING
    assert plant.plant.state[0] == pytest.approx(0.1, abs=2e-3)
    assert controller.steps >= 590
    assert sum(plant.inbox.rejected.values()) == 0


def test_plant_fails_safe_after_n_command_cycles_and_recovers():
    plant, controller = make_pair(timeout_cycles=3)
    pw, cw = connect_tapped(plant, controller)
    t = run_ticks(plant, controller, pw, cw, 50)
    assert plant.state is PlantState.RUNNING and plant.plant.xv_cmd != 0.0
    reaction = None
    for i in range(1, 10):
        t = run_ticks(plant, controller, pw, cw, 1, t0=t, drop_commands=True)
        if plant.state is PlantState.FAIL_SAFE:
            reaction = i
            break
    # round 1 still applies the command that arrived in the last good round; rounds 2, 3, 4
    # are the three plant cycles without a new valid command: fail-safe at the third
    assert reaction == 3 + 1
    assert plant.plant.xv_cmd == 0.0 and plant.faults["FaultCommandTimeout"] == 1
    pw.sent.clear()
    t = run_ticks(plant, controller, pw, cw, 20, t0=t, drop_commands=True)
    status = decode_status(pw.sent, plant.codec, "PlantStatus")
    assert len(status) == 2  # 10 ms status cycle
    assert all(s["PlantState"] == int(PlantState.FAIL_SAFE) and s["FaultCommandTimeout"] == 1 for s in status)
    pw.sent.clear()
    t = run_ticks(plant, controller, pw, cw, 2, t0=t)
    assert plant.state is PlantState.RUNNING and plant.faults["FaultCommandTimeout"] == 0
    assert plant.fail_safe_entries == 1
    t = run_ticks(plant, controller, pw, cw, 10, t0=t)
    status = decode_status(pw.sent, plant.codec, "PlantStatus")
    assert status[-1]["PlantState"] == int(PlantState.RUNNING) and status[-1]["FaultCommandTimeout"] == 0


def test_fault_bit_is_published_in_the_status_frame():
    plant, controller = make_pair()
    pw, cw = connect(plant, controller)
    t = run_ticks(plant, controller, pw, cw, 20)
    seen = []
    for _ in range(30):
        t += 1e-3
        plant.on_tick(t)
        seen += decode_status(pw.frames, plant.codec, "PlantStatus")
        pw.frames.clear()
    assert seen and seen[-1]["FaultCommandTimeout"] == 1 and seen[-1]["PlantState"] == int(PlantState.FAIL_SAFE)


def test_corrupted_commands_are_rejected_counted_and_never_used():
    plant, controller = make_pair()
    pw, cw = connect(plant, controller)
    t = run_ticks(plant, controller, pw, cw, 30)

    def flip(msg):
        data = bytearray(msg.data)
        if msg.arbitration_id == plant.codec.by_name["ValveCommandFrame"].frame_id:
            data[3] ^= 0x40  # a large change of the command, CRC left as sent
        return can.Message(arbitration_id=msg.arbitration_id, data=data, is_extended_id=False)

    t = run_ticks(plant, controller, pw, cw, 1, t0=t, mangle_commands=flip)
    held = plant.plant.xv_cmd  # the last valid command, applied at this tick
    run_ticks(plant, controller, pw, cw, 2, t0=t, mangle_commands=flip)
    assert plant.inbox.rejected["crc"] == 3
    assert plant.plant.xv_cmd == held  # still held: no corrupted frame was used
    assert plant._status_values()["RejectedCrc"] == 3


def test_controller_goes_stale_sends_zero_and_recovers():
    plant, controller = make_pair(stale_cycles=3)
    pw, cw = connect_tapped(plant, controller)
    t = run_ticks(plant, controller, pw, cw, 30)
    assert controller.state is ControllerState.RUNNING
    command = plant.codec.by_name["ValveCommandFrame"]
    assert command.decode(cw.sent[-1].data)["ValveCommand"] != 0.0  # tracking: a command on the way
    cw.sent.clear()
    t = run_ticks(plant, controller, pw, cw, 5, t0=t, drop_sensors=True)
    assert controller.state is ControllerState.STALE and controller.stale_entries == 1
    zero_sent = [command.decode(m.data)["ValveCommand"] for m in cw.sent if m.arbitration_id == command.frame_id]
    # no sensor set for ticks 1..5: 3 sensor cycles after the last set (tick 3) it is stale and
    # sends the zero command every tick; before, the event trigger sends nothing without a set
    assert zero_sent == [0.0, 0.0, 0.0]
    run_ticks(plant, controller, pw, cw, 1, t0=t, drop_sensors=True)
    assert plant.plant.xv_cmd == 0.0  # the plant received and applied the zero command
    cw.sent.clear()
    run_ticks(plant, controller, pw, cw, 12, t0=t + 1e-3)
    assert controller.state is ControllerState.RUNNING
    heartbeat = decode_status(cw.sent, controller.codec, "ControllerStatus")
    assert heartbeat and heartbeat[-1]["ControllerState"] == int(ControllerState.RUNNING)
    assert heartbeat[-1]["StaleSensors"] == 0


def test_heartbeat_reports_stale_sensors():
    plant, controller = make_pair(stale_cycles=3)
    pw, cw = connect_tapped(plant, controller)
    t = run_ticks(plant, controller, pw, cw, 30)
    cw.sent.clear()
    run_ticks(plant, controller, pw, cw, 20, t0=t, drop_sensors=True)
    heartbeat = decode_status(cw.sent, controller.codec, "ControllerStatus")
    assert len(heartbeat) == 2
    assert heartbeat[-1]["ControllerState"] == int(ControllerState.STALE) and heartbeat[-1]["StaleSensors"] == 1


def test_back_to_back_real_time_on_virtual_bus():
    plant, controller = make_pair()
    plant_stats, _controller_stats = run_pair(plant, controller, duration=1.0)
    # every deadline of the second is either ticked or counted as skipped (noisy host)
    assert plant_stats.ticks + plant_stats.skipped == pytest.approx(1000, abs=2)
    assert controller.steps > plant_stats.ticks / 2
    assert sum(plant.inbox.rejected.values()) == 0 and sum(controller.inbox.rejected.values()) == 0
    assert plant.plant.state[0] == pytest.approx(0.1, abs=2e-3)
    assert len(plant.latencies) > plant_stats.ticks / 2


def test_commands_answered_while_the_plant_sends_are_held_from_the_next_tick():
    """Snapshot semantics: a controller that answers the sensor frames before the plant's tick
    returns (in-process nodes) changes nothing: the command taken at t_k is the newest received
    before t_k, and the frames and the trace are those of a controller answering after the tick."""
    after = make_pair()
    pw, cw = connect_tapped(*after)
    run_ticks(*after, pw, cw, 30)

    plant, controller = make_pair()
    plant_sent, controller_sent = [], []
    t = 0.0

    def controller_send(msg):
        controller_sent.append(msg)
        plant.on_frame(msg, t + 3e-4)

    def plant_send(msg):
        plant_sent.append(msg)
        controller.on_frame(msg, t + 1e-4)  # answered at once, the command reaching the plant mid-tick

    plant.start(0.0, plant_send)
    controller.start(0.0, controller_send)
    for _ in range(30):
        t += 1e-3  # as run_ticks steps it
        plant.on_tick(t)
        controller.on_tick(t + 2e-4)

    def frames(sent):
        return [(m.arbitration_id, bytes(m.data)) for m in sent]

    assert frames(plant_sent) == frames(pw.sent) and frames(controller_sent) == frames(cw.sent)
    np.testing.assert_array_equal(plant.trace.to_numpy(), after[0].trace.to_numpy())
    held = plant.trace[plant.trace.names("input")[0]]
    assert len(set(held)) > 5  # the command moves every tick: the comparison bites
