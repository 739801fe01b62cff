"""The emulated machine's lockstep digging cycle, frame by frame, as it was before its speed-ups.

The digests are those of the frames (arrival time, identifier, bytes) and of the plant's final
state and time of a 2.5 s run, taken before the hydraulics integrated their coming ticks ahead
and made their ticks themselves, and before the driver and link were sped up: any change of a
frame's time or byte fails here.
"""
import hashlib

import can
import pytest

from bench.excavator import START, script
from hydrahil.bus.link import CanLink
from hydrahil.machine.emulator import build_machine_emulator
from hydrahil.machine.emulator_commander import SectionCommander
from hydrahil.runtime.lockstep import drive_nodes

RUNS = [((), None, 1601, "f413280b6ee30ac38d68162fce0bfbc3401487d1ac8510cd890342c64bb4d795"),
        (("leaking-compensator:boom",), (180.0, 60.0), 1626,
         "ff68a5c1f8ae9561f3e0a888e27c064099ba664a6cc3a5e0fc75ff704c6f0d58")]


@pytest.mark.parametrize(("faults", "pump_limits", "count", "digest"), RUNS)
def test_the_digging_cycle_sends_the_frames_it_sent_before_the_speed_ups(faults, pump_limits, count, digest):
    seconds = 2.5
    emulator = build_machine_emulator("excavator", faults=faults, positions=START)
    commander = SectionCommander(script(seconds), pump_limits=pump_limits, keep=False)
    frames = []

    class Recorder(can.Listener):
        def on_message_received(self, msg):
            frames.append((msg.timestamp, msg.arbitration_id, bytes(msg.data)))

    stats = drive_nodes({**emulator.nodes, "controller": commander}, CanLink(250_000), seconds, logger=Recorder())
    hydraulics = emulator.hydraulics
    assert stats["hydraulics"].ticks == hydraulics.ticks == 2500   # made by the node itself, as the driver would
    assert hydraulics.ahead is not None and hydraulics.ahead.used == hydraulics.ticks
    assert len(frames) == count
    run = repr((frames, list(emulator.plant.state), emulator.plant.t))
    assert hashlib.sha256(run.encode()).hexdigest() == digest
