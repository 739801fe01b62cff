"""Frames queued on the bus before a node starts are recorded, counted and never judged.

A node opens its bus, designs its law and loads its kernels before its first deadline;
a partner that is already sending fills the receive buffer meanwhile (udp_multicast
holds 256 datagrams, then drops the newest). Judged in a burst at the first tick, that
backlog and the first frame after the overflow read as an alive-counter jump: the plant
rejected the real controller's commands as ``wrong_sequence``.
"""
import threading
import time

import can

from hydrahil.nodes.factory import build_controller_node, build_plant_node
from hydrahil.runtime.realtime import run_realtime

CHANNEL = "hil-start-flush"
QUEUED, OVERFLOWED, LIVE = 12, 6, 40


class Recorder(can.Listener):
    def __init__(self):
        self.frames: list[can.Message] = []

    def on_message_received(self, msg):
        self.frames.append(msg)


def test_commands_queued_before_the_start_are_recorded_but_not_judged():
    command = build_controller_node().command_codecs[0]
    values = {name: 0.0 for name in command.signal_names}

    def command_frame() -> can.Message:
        return can.Message(arbitration_id=command.frame_id, is_extended_id=command.is_extended_id,
                           data=command.encode(values))

    plant, recorder = build_plant_node(record=False), Recorder()
    with can.Bus(interface="virtual", channel=CHANNEL) as plant_bus, \
            can.Bus(interface="virtual", channel=CHANNEL) as ecu:
        for _ in range(QUEUED):
            ecu.send(command_frame())        # waiting in the plant's receive queue
        for _ in range(OVERFLOWED):
            command_frame()                  # counted by the sender, lost to a full buffer
        stats = {}
        thread = threading.Thread(target=lambda: stats.update(
            run=run_realtime(plant, plant_bus, 0.15, spin_s=0.0, logger=recorder)))
        thread.start()
        assert ecu.recv(timeout=10.0) is not None, "the plant never started"  # its first frame
        for _ in range(LIVE):
            ecu.send(command_frame())
            time.sleep(1e-3)
        thread.join()

    assert stats["run"].queued_at_start == QUEUED
    queued = [m for m in recorder.frames[:QUEUED] if m.arbitration_id == command.frame_id]
    assert len(queued) == QUEUED                        # recorded, nothing lost
    assert dict(plant.inbox.rejected) == dict.fromkeys(plant.inbox.rejected, 0)
    assert plant.inbox.passed["initial"] == 1           # the first live command
    assert plant.inbox.accepted >= LIVE // 2
