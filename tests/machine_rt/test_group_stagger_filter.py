"""NodeGroup in real time: members moved out of each other's ticks, frames only to members that accept them."""
import math

import pytest

from hydrahil.machine.emulator import build_machine_emulator
from hydrahil.machine.emulator_commander import SectionCommander
from hydrahil.machine.emulator_group import NodeGroup, staggered_phases

TICK = 1e-3


def first_tick(phase):
    return math.ceil(phase / TICK - 1e-9)


def test_members_in_one_tick_are_moved_to_distinct_ticks_inside_their_cycle():
    periods = [TICK] + [0.01] * 10
    phases = [TICK] + [0.0004 + 0.00005 * i for i in range(10)]      # all ten in the first tick
    staggered = staggered_phases(periods, phases, TICK)
    assert staggered[0] == TICK                                       # the every-tick member stays
    assert sorted(first_tick(p) % 10 for p in staggered[1:]) == list(range(10))
    assert all(0.0 < p <= 0.01 + 1e-12 for p in staggered)
    assert all((p - q) / TICK == pytest.approx(round((p - q) / TICK)) for p, q in zip(staggered, phases, strict=True))
    assert staggered == staggered_phases(periods, phases, TICK)       # the same every run


def test_members_in_ticks_of_their_own_keep_their_phases_exactly():
    periods, phases = [0.01, 0.0101, 0.02], [0.004, 0.0025, 0.0155]
    assert staggered_phases(periods, phases, TICK) == phases


def test_slower_members_fill_the_ticks_the_faster_ones_leave():
    periods, phases = [0.01] * 5 + [0.02] * 10, [0.0005] * 15        # 5 + 10 / 2 = 10 per 10 ms: one a tick
    staggered = staggered_phases(periods, phases, TICK)
    load = [0] * 20
    for period, phase in zip(periods, staggered, strict=True):
        for k in range(first_tick(phase), first_tick(phase) + 20, round(period / TICK)):
            load[k % 20] += 1
    assert load == [1] * 20


def test_the_excavators_devices_each_first_tick_in_a_group_tick_of_their_own():
    group = build_machine_emulator("excavator").group()
    group.start(0.0, lambda msg: None)
    devices = [due for name, due in zip(group.members, group._due, strict=True) if name != "hydraulics"]
    assert len({first_tick(due) % 10 for due in devices}) == len(devices) == 10


def run_beside_commander(filter_frames: bool, seconds: float = 3.0) -> list[tuple[float, int, bytes]]:
    """The excavator as a group beside a scripted commander on an ideal bus: every frame sent, timed."""
    group = NodeGroup(build_machine_emulator("excavator").nodes, filter_frames=filter_frames)
    commander = SectionCommander([(0.1, 0, 50.0), (0.1, 1, -40.0), (1.0, 2, 80.0), (2.0, 0, 0.0)], keep=False)
    sent: list[tuple[float, int, bytes]] = []
    to_commander, to_group = [], []

    def from_group(msg):
        sent.append((now, msg.arbitration_id, bytes(msg.data)))
        to_commander.append(msg)

    now = 0.0
    group.start(now, from_group)
    commander.start(now, to_group.append)
    for k in range(1, round(seconds / TICK) + 1):
        now = k * TICK
        group.on_tick(now)
        if k % 10 == 0:
            commander.on_tick(now)
        while to_commander or to_group:
            for msg in to_commander:
                commander.on_frame(msg, now)
            to_commander.clear()
            for msg in to_group[:]:
                to_group.remove(msg)
                group.on_frame(msg, now)
    return sent


def test_the_filter_hands_members_the_frames_they_act_on_and_changes_nothing_they_send():
    filtered, everything = run_beside_commander(True), run_beside_commander(False)
    assert len(filtered) > 1000 and filtered == everything
