"""Lockstep speed-ups keep the emulated machine's run bit for bit: the hydraulics integrating their
held ticks in one call, and the link handing each node only the frames it accepts, give the same
frames and states as integrating at every tick and handing every node every frame."""
import can
import pytest

from bench.excavator import START, script
from hydrahil.bus.link import CanLink
from hydrahil.machine.emulator import build_machine_emulator
from hydrahil.machine.emulator_commander import SectionCommander
from hydrahil.runtime.lockstep import drive_nodes


def _frames_and_state(fast, faults=(), pump_limits=None, seconds=2.5):
    emulator = build_machine_emulator("excavator", faults=faults, positions=START)
    commander = SectionCommander(script(seconds), pump_limits=pump_limits, keep=False)
    if not fast:
        emulator.hydraulics.defer = False
        for node in [*emulator.nodes.values(), commander]:
            node.accepts_frame = None   # every frame to every node
    frames = []

    class Recorder(can.Listener):
        def on_message_received(self, msg):
            frames.append((msg.timestamp, msg.arbitration_id, bytes(msg.data)))

    drive_nodes({**emulator.nodes, "controller": commander}, CanLink(250_000), seconds, logger=Recorder())
    plant = emulator.plant
    return frames, list(plant.state), plant.t, plant.substeps_used, emulator.summary()


@pytest.mark.parametrize(("faults", "pump_limits"), [((), None), (("leaking-compensator:boom",), (180.0, 60.0))])
def test_held_ticks_at_once_and_frames_to_whom_they_concern_give_the_run_of_every_tick_and_frame(faults,
                                                                                                   pump_limits):
    fast = _frames_and_state(True, faults, pump_limits)
    plain = _frames_and_state(False, faults, pump_limits)
    assert len(fast[0]) > 1000
    assert fast[0] == plain[0]              # every frame, its time and its bytes
    assert fast[1:] == plain[1:]            # the plant's state, time, substeps and every summary
