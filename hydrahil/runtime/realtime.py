"""Wall-clock driver of a node: absolute deadlines, receive while waiting, spin the rest.

Between two deadlines the driver blocks in ``bus.recv`` so frames reach the node as
they arrive; the last ``spin_s`` before a deadline are spun, since sleeping overshoots
by tens of microseconds to milliseconds on a loaded host. Deadlines never drift: the
k-th tick is due at ``start + k * period``. A tick that starts later than its deadline
plus ``overrun_tolerance_s`` is an overrun; ticks missed entirely are skipped and
counted, never run late in a burst.

Frames that queued in the receive buffer while the node was being set up (its bus
opened, its law designed, its kernels loaded) are taken off the bus just before the
first deadline: recorded when a logger is given, counted (``queued_at_start``), never
handed to the node. A node judges only what it heard while running, as a device does
that flushes its receive FIFO when it starts; judged in a burst at the first tick,
the backlog (cut short where the buffer overflowed) read as an alive-counter jump.

A node that knows when its next frame is due (``frame_due``: a time on the driver's
clock [s], or None) is polled, not woken, from ``spin_s`` before that time until the
frame came or ``spin_s`` after it: a thread woken from an idle wait by a datagram
starts its work tens of microseconds late, and on a cold core.

A node alone in its process whose cyclic garbage collector is disabled (frozen by
:func:`~hydrahil.runtime.host.prepare_realtime`) has it collected in idle time instead: a
young generation past its threshold is collected while at least :data:`IDLE_COLLECT_S` are
left before the spin, never inside a tick, so that a long run's cycles are still freed.

A thread under a real-time policy (SCHED_FIFO, SCHED_RR) yields the CPU after every
poll of its spin: other real-time threads of its priority (the other node, an echo, a
logger) run in between instead of waiting for the spin to end, which on a host with
few cores would delay them by up to the whole spin.
"""
from __future__ import annotations

import gc
import os
import threading
import time
from array import array
from collections.abc import Callable
from dataclasses import dataclass, field

import can

from hydrahil.bus.node import DurationStore, TickedNode
from hydrahil.errors import BusError
from hydrahil.jit import resolve_kernels
from hydrahil.runtime.host import real_time_policy

#: Frames taken without waiting before each tick (bounds the time a flood can steal).
MAX_DRAIN = 1000
#: Longest time spent taking the frames queued before the start off the bus [s] (a
#: babbling node must not hold the start back).
START_FLUSH_S = 0.05
#: Busy-wait before each deadline of a node alone in its process [s].
SPIN_S = 200e-6
#: Busy-wait of a node whose process runs other threads too [s]: none, since a spinning
#: thread holds the interpreter lock for the whole switch interval.
SHARED_SPIN_S = 0.0
#: Least time left before the spin for a collection in idle time [s].
IDLE_COLLECT_S = 400e-6


@dataclass
class TickStats:
    """Timing of the ticks of one run [s]; ``lateness`` every tick's, or counted in bins."""

    ticks: int = 0
    overruns: int = 0
    skipped: int = 0
    queued_at_start: int = 0
    lateness: DurationStore = field(default_factory=lambda: array("d"))  # array: 8 bytes a tick

    def record(self, late: float, tolerance: float) -> None:
        self.ticks += 1
        self.lateness.append(late)
        if late > tolerance:
            self.overruns += 1


def run_realtime(node: TickedNode, bus: can.BusABC, duration: float | None, stop: threading.Event | None = None,
                 spin_s: float = SPIN_S, overrun_tolerance_s: float | None = None,
                 logger: can.Listener | None = None, progress: Callable[[float], None] | None = None) -> TickStats:
    """Run ``node`` on ``bus`` for ``duration`` seconds (None: until ``stop`` is set).

    ``node`` (a :class:`~hydrahil.bus.node.TickedNode`) sends through the ``send``
    callable given to ``start``; its ``duration_store()`` makes the store of the ticks'
    lateness, and its ``phase_s`` (None: one period), the time of its first tick after
    start [s].
    ``logger`` (a python-can listener such as ``can.Logger``) records every frame
    received and sent; sent frames are stamped with ``time.time()``, the time base
    python-can gives received frames, so recordings have one time axis.
    """
    stop = stop or threading.Event()
    period = node.period_s
    tolerance = period / 2 if overrun_tolerance_s is None else overrun_tolerance_s
    clock = time.perf_counter
    stats = TickStats(lateness=node.duration_store())  # a node may count lateness instead of keeping it

    def send(msg: can.Message) -> None:
        msg.timestamp = time.time()  # recordings share python-can's receive time base
        try:
            bus.send(msg)
        except can.CanError as exc:
            node.on_send_error(exc)
            return
        if logger is not None:
            msg.is_rx = False
            logger.on_message_received(msg)

    remote = getattr(node, "takes_remote_frames", False)   # a CANopen slave answers node guarding

    def receive(timeout: float) -> bool:
        msg = _recv(bus, timeout)
        if msg is None:
            return False
        if not msg.is_error_frame and (remote or not msg.is_remote_frame):
            if logger is not None:
                logger.on_message_received(msg)
            node.on_frame(msg, clock())
        return True

    yield_cpu = spin_s > 0 and real_time_policy()
    collect_idle = spin_s > 0 and not gc.isenabled()   # alone in its process, the collector held off

    def poll() -> None:
        receive(0.0)
        if yield_cpu:
            os.sched_yield()  # a spinning real-time thread lets the others of its priority run

    resolve_kernels()  # numba's load (~0.4 s) before the clock starts, never during the run
    stats.queued_at_start = flush_queued(bus, logger, START_FLUSH_S)
    start = clock()
    node.start(start, send, clock)
    k = 1
    end = None if duration is None else start + duration
    phase = node.phase_s
    if phase is not None:
        start += phase - period  # the k-th tick at start + phase + (k - 1) * period
    next_progress = start + 1.0
    while not stop.is_set():
        deadline = start + k * period
        if end is not None and deadline > end + 1e-9:
            break
        wake = deadline - spin_s
        while True:
            now = clock()
            if now >= wake:
                break
            if collect_idle and wake - now > IDLE_COLLECT_S and collect_if_due():
                continue
            due = node.frame_due
            if spin_s > 0 and due is not None and due - spin_s <= now < due + spin_s:
                poll()  # the frame is due: poll for it
            elif spin_s > 0 and due is not None and now < due - spin_s < wake:
                receive(due - spin_s - now)
            else:
                receive(wake - now)
        while clock() < deadline:  # spin, still taking frames so none waits a whole period
            if spin_s > 0:
                poll()
        for _ in range(MAX_DRAIN):  # a tick that overran left no time to wait: drain now
            if not receive(0.0):
                break
        now = clock()
        late = now - deadline
        if late > period:  # whole periods lost: skip them, count them
            missed = int(late // period)
            if end is not None:
                missed = min(missed, max(int((end - deadline) // period), 0))
            stats.skipped += missed
            k += missed
            deadline += missed * period
            if end is not None and deadline > end + 1e-9:
                break
        stats.record(now - deadline, tolerance)
        node.overruns = stats.overruns + stats.skipped
        node.on_tick(deadline)
        k += 1
        if progress is not None and now >= next_progress:
            progress(now - start)
            next_progress += 1.0
    node.stop(clock())
    return stats


def collect_if_due() -> bool:
    """Collect the oldest generation past its threshold, as the enabled collector would; whether one was."""
    counts, thresholds = gc.get_count(), gc.get_threshold()
    if counts[0] < thresholds[0]:
        return False
    generation = 2 if counts[2] >= thresholds[2] else 1 if counts[1] >= thresholds[1] else 0
    gc.collect(generation)
    return True


def flush_queued(bus: can.BusABC, logger: can.Listener | None = None, budget_s: float = START_FLUSH_S) -> int:
    """Take the frames already queued on ``bus`` off it, for at most ``budget_s`` [s].

    Each goes to ``logger`` (a python-can listener), if any; returns how many there were.
    """
    taken = 0
    give_up = time.perf_counter() + budget_s
    while time.perf_counter() < give_up:
        msg = _recv(bus, 0.0)
        if msg is None:
            break
        taken += 1
        if logger is not None:
            logger.on_message_received(msg)
    return taken


def _recv(bus: can.BusABC, timeout: float) -> can.Message | None:
    """``bus.recv(timeout)``; a python-can error as :class:`BusError`."""
    try:
        return bus.recv(timeout=timeout)
    except can.CanError as exc:
        raise BusError(f"receive failed: {exc}") from None
