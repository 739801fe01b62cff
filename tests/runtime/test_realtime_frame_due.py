"""The real-time driver polls for a frame the node says is due, and blocks otherwise."""
import time

import pytest

from hydrahil.bus.node import TickedNode
from hydrahil.runtime.realtime import run_realtime

PERIOD_S, SPIN_S, DUE_AFTER_S = 0.2, 0.02, 0.1


class RecordingBus:
    """Never has a frame; records when ``recv`` was called and with which timeout."""

    def __init__(self):
        self.calls = []

    def recv(self, timeout=None):
        self.calls.append((time.perf_counter(), timeout))
        if timeout:
            time.sleep(timeout)
        return None


class Node(TickedNode):
    period_s = PERIOD_S
    overruns = 0

    def __init__(self, expects_frame: bool):
        self.expects_frame = expects_frame
        self.frame_due = None
        self.t0 = None

    def start(self, now, send, clock=None):
        self.t0 = now
        if self.expects_frame:
            self.frame_due = now + DUE_AFTER_S

    def on_frame(self, msg, now):
        raise AssertionError("no frame was sent")

    def on_tick(self, now):
        pass

    def stop(self, now):
        pass

    def on_send_error(self, exc):
        pass


def _running(bus, node):
    """The ``recv`` calls from the start on (before it, the queued frames are flushed)."""
    return [(t, timeout) for t, timeout in bus.calls if t >= node.t0]


def _polls_before_the_last_spin(bus, node):
    last_spin = node.t0 + PERIOD_S - SPIN_S
    return [t - node.t0 for t, timeout in _running(bus, node) if timeout == 0.0 and t < last_spin]


def test_frame_due_is_polled_for_from_spin_before_it():
    bus, node = RecordingBus(), Node(expects_frame=True)
    run_realtime(node, bus, PERIOD_S, spin_s=SPIN_S)
    first_t, first_timeout = _running(bus, node)[0]
    assert first_t + first_timeout == pytest.approx(node.t0 + DUE_AFTER_S - SPIN_S, abs=1e-3)  # woken for it
    polls = _polls_before_the_last_spin(bus, node)
    assert polls, "no poll while the frame was due"
    assert min(polls) >= DUE_AFTER_S - SPIN_S


def test_without_a_due_frame_the_driver_blocks_until_its_spin():
    bus, node = RecordingBus(), Node(expects_frame=False)
    run_realtime(node, bus, PERIOD_S, spin_s=SPIN_S)
    assert _polls_before_the_last_spin(bus, node) == []
    first_t, first_timeout = _running(bus, node)[0]
    assert first_t + first_timeout == pytest.approx(node.t0 + PERIOD_S - SPIN_S, abs=1e-3)


@pytest.mark.parametrize("real_time", [True, False])
def test_a_real_time_thread_yields_the_cpu_after_every_poll_of_its_spin(monkeypatch, real_time):
    from hydrahil.runtime import realtime

    yields = []
    monkeypatch.setattr(realtime, "real_time_policy", lambda: real_time)
    monkeypatch.setattr(realtime.os, "sched_yield", lambda: yields.append(time.perf_counter()))
    bus, node = RecordingBus(), Node(expects_frame=True)
    run_realtime(node, bus, PERIOD_S, spin_s=SPIN_S)
    polls = sum(1 for _, timeout in _running(bus, node) if timeout == 0.0)
    assert polls > 10
    # every poll of the spin and of the due frame is followed by a yield, but the drain
    # right after the deadline (one poll, no frame) is not; and nothing else yields
    assert len(yields) == (polls - 1 if real_time else 0)
