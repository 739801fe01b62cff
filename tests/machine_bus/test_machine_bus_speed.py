"""Lockstep speed-ups keep the emulated machine's run bit for bit: the hydraulics integrating their
held ticks in one call give the same frames and states as integrating at every tick."""
import can
import pytest

from bench.excavator import START, script
from hydrahil.bus.link import CanLink
from hydrahil.machine.emulator import build_machine_emulator
from hydrahil.machine.emulator_commander import SectionCommander
from hydrahil.runtime.lockstep import drive_nodes


def _frames_and_state(defer, faults=(), pump_limits=None, seconds=2.5):
    emulator = build_machine_emulator("excavator", faults=faults, positions=START)
    emulator.hydraulics.defer = defer
    commander = SectionCommander(script(seconds), pump_limits=pump_limits, keep=False)
    frames = []

    class Recorder(can.Listener):
        def on_message_received(self, msg):
            frames.append((msg.timestamp, msg.arbitration_id, bytes(msg.data)))

    drive_nodes({**emulator.nodes, "controller": commander}, CanLink(250_000), seconds, logger=Recorder())
    plant = emulator.plant
    return frames, list(plant.state), plant.t, plant.substeps_used, emulator.summary()


@pytest.mark.parametrize(("faults", "pump_limits"), [((), None), (("leaking-compensator:boom",), (180.0, 60.0))])
def test_held_ticks_integrated_at_once_give_the_frames_and_states_of_every_tick(faults, pump_limits):
    deferred = _frames_and_state(True, faults, pump_limits)
    ticked = _frames_and_state(False, faults, pump_limits)
    assert len(deferred[0]) > 1000
    assert deferred[0] == ticked[0]              # every frame, its time and its bytes
    assert deferred[1:] == ticked[1:]            # the plant's state, time, substeps and every summary
