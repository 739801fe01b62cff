"""NodeGroup: members on their own clocks, frames among them, the bus's echo of its own frames dropped."""
import can
import pytest

from hydrahil.bus.node import TickedNode
from hydrahil.machine.emulator_group import NodeGroup


class Member(TickedNode):
    def __init__(self, name, period_s, phase_s=None):
        self.name, self.period_s, self.phase_s = name, period_s, phase_s
        self.ticks, self.heard = [], []

    def start(self, now, send, clock=None):
        self.send = send

    def on_frame(self, msg, now):
        self.heard.append(msg.arbitration_id)

    def on_tick(self, now):
        self.ticks.append(now)
        self.send(can.Message(arbitration_id=0x100 + len(self.name), data=bytes([len(self.ticks)])))

    def stop(self, now):
        pass


def test_members_tick_on_their_own_clocks_and_hear_each_other_once_even_over_an_echoing_bus():
    fast, slow = Member("a", 0.001), Member("bb", 0.0101, phase_s=0.004)
    group = NodeGroup({"fast": fast, "slow": slow})
    on_bus = []
    group.start(0.0, on_bus.append)
    for k in range(1, 31):
        now = 0.001 * k
        group.on_tick(now)
        while on_bus:                                    # the bus gives every frame back to its sender
            group.on_frame(on_bus.pop(0), now)
    assert len(fast.ticks) == 30 and slow.ticks == pytest.approx([0.004, 0.0141, 0.0242])
    assert slow.heard.count(0x101) == 30 and fast.heard.count(0x102) == 3     # each frame once
    assert 0x101 not in fast.heard and group.echoes_dropped == 33
    group.on_frame(can.Message(arbitration_id=0x101, data=bytes([1])), 0.05)  # not an echo: a frame of another node
    assert fast.heard[-1] == 0x101 and slow.heard[-1] == 0x101


def test_hydraulics_late_on_the_wall_clock_catch_up_in_steps_and_count_what_they_lose():
    from hydrahil.machine.emulator import build_machine_emulator
    from hydrahil.machine.emulator_hydraulics import MAX_CATCH_UP_S
    hydraulics = build_machine_emulator("excavator").hydraulics
    hydraulics.start(0.0, lambda msg: None)
    for now in (0.001, 0.002, 0.150, 0.151, 0.151 + MAX_CATCH_UP_S + 0.5):    # two stalls: 148 ms, 1.5 s
        hydraulics.on_tick(now)
    assert hydraulics.catch_ups == 2 and hydraulics.time_lost_s == pytest.approx(0.5)
    assert hydraulics.plant.t == pytest.approx(0.151 + MAX_CATCH_UP_S)
