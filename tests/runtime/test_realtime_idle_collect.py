"""With the collector disabled, the real-time driver collects cyclic garbage in idle time, never in a tick."""
import gc
import time

import can

from hydrahil.bus.node import TickedNode
from hydrahil.runtime.realtime import run_realtime


class Cycle:
    def __init__(self):
        self.me = self


class GarbageNode(TickedNode):
    """Leaves 500 reference cycles a tick; notes whether a collection ran inside a tick."""

    period_s, phase_s, frame_due, overruns = 0.002, None, None, 0

    def __init__(self):
        self.in_tick = False
        self.collections_in_tick = 0

    def start(self, now, send, clock=None):
        pass

    def on_frame(self, msg, now):
        pass

    def on_tick(self, now):
        self.in_tick = True
        for _ in range(500):
            Cycle()
        self.in_tick = False

    def stop(self, now):
        pass


def collections_during(run) -> tuple[int, int]:
    """Collections and ``Cycle`` objects still alive after ``run()``, collector disabled meanwhile."""
    gc.collect()
    started = []

    def note(phase, info):
        if phase == "start":
            started.append(info["generation"])

    gc.callbacks.append(note)
    gc.disable()
    try:
        run()
        alive = sum(type(o) is Cycle for o in gc.get_objects())   # type(): no proxy is dereferenced
    finally:
        gc.enable()
        gc.callbacks.remove(note)
        gc.collect()
    return len(started), alive


def test_a_node_alone_gets_its_cycles_collected_between_ticks(tmp_path):
    node = GarbageNode()

    def run():
        with can.Bus(interface="virtual", channel=f"idle-collect-{time.monotonic_ns()}") as bus:
            def check(phase, info):
                if phase == "start" and node.in_tick:
                    node.collections_in_tick += 1
            gc.callbacks.append(check)
            try:
                stats = run_realtime(node, bus, 0.4)
            finally:
                gc.callbacks.remove(check)
            assert stats.ticks >= 50
    collections, alive = collections_during(run)
    assert collections >= 25 and node.collections_in_tick == 0
    assert alive < 2000                                  # of the 25000 and more cycles left over the run


def test_a_node_sharing_its_process_leaves_the_collector_alone():
    node = GarbageNode()

    def run():
        with can.Bus(interface="virtual", channel=f"idle-collect-{time.monotonic_ns()}") as bus:
            run_realtime(node, bus, 0.1, spin_s=0.0)
    collections, alive = collections_during(run)
    assert collections == 0 and alive > 10000
