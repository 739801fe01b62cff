"""A node that makes its ticks itself (``tick_schedule`` returning True) sees, whenever it is looked
at, the ticks the driver would have made by then: the same times, the same order among the other
nodes' ticks and the arrivals."""
import pytest

from hydrahil.bus.link import CanLink
from hydrahil.runtime.lockstep import drive_nodes


class Counter:
    """Ticks every ``period_s``; lazily when ``lazy`` (its ticks are then made when it is read)."""

    def __init__(self, period_s, lazy):
        self.period_s, self.phase_s, self.lazy = period_s, None, lazy
        self.times = []
        self._ticks_run = None

    def tick_schedule(self, phase_s, period_s, ticks_run=None):
        self._schedule = (phase_s, period_s, ticks_run)
        return self.lazy

    def start(self, now, send, clock=None):
        self._ticks_run = self._schedule[2] if self.lazy else None

    def on_tick(self, now):
        self.times.append(now)

    def read(self):
        if self._ticks_run is not None:
            phase, period, _ = self._schedule
            for n in range(len(self.times), self._ticks_run()):
                self.times.append(phase + n * period)
        return list(self.times)

    def on_frame(self, msg, now):
        pass

    def stop(self, now):
        self.read()


class Reader:
    """Reads the counter at each of its ticks."""

    def __init__(self, counter, period_s):
        self.counter, self.period_s, self.phase_s = counter, period_s, None
        self.seen = []

    def start(self, now, send, clock=None):
        pass

    def on_tick(self, now):
        self.seen.append((now, len(self.counter.read())))

    def on_frame(self, msg, now):
        pass

    def stop(self, now):
        pass


def _run(lazy, counter_first):
    counter = Counter(1e-3, lazy)
    reader = Reader(counter, 4e-3)   # ticks at times the counter ticks too
    nodes = {"counter": counter, "reader": reader} if counter_first else {"reader": reader, "counter": counter}
    stats = drive_nodes(nodes, CanLink(250_000), 0.1)
    return reader.seen, counter.times, stats["counter"].ticks


@pytest.mark.parametrize("counter_first", [True, False])
def test_lazy_ticks_are_those_the_driver_makes_at_the_same_times_and_in_the_same_order(counter_first):
    lazy, called = _run(True, counter_first), _run(False, counter_first)
    assert lazy == called
    seen = called[0]
    assert seen[0] == (4e-3, 4 if counter_first else 3)   # a tie: the node listed first ticks first
    assert called[2] == len(called[1]) == 100
