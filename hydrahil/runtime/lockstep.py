"""Virtual-time driver: the same nodes and frames, a modelled link, no wall clock.

Nodes tick on their own periods (with optional clock drift and phase); frames go
through a :class:`~hydrahil.bus.link.CanLink` that times them on the wire, arbitrates
by ID and delivers them with the modelled latency, jitter, drops and corruption. Every
arrival is handled before a tick due at the same instant, and nodes due together tick
in the order given, so a run is a pure function of its inputs and seed.
"""
from __future__ import annotations

import functools
import heapq
import math
from array import array
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import can
import numpy as np

from hydrahil.bus.link import CanLink
from hydrahil.bus.node import Send, TickedNode
from hydrahil.runtime.realtime import TickStats

LOG_NODE = "bus-log"
#: :attr:`_VirtualClock.stage` while frames arrive, and once the run is through.
ARRIVING, OVER = -1, 1 << 30


@dataclass(frozen=True)
class NodeTiming:
    """Timing of one node in virtual time.

    Attributes
    ----------
    drift_ppm : float
        Clock error of the node [ppm]: its period is ``period * (1 + drift_ppm * 1e-6)``.
    compute_delay_s : float
        Time from a node's decision to its frame entering the transmit queue [s].
    phase_s : float
        Time of the node's first tick after start [s] (default: the node's ``phase_s``
        or, when that is None, one period).
    delay_samples_s : sequence of float, optional
        Measured delays [s]; when given, each frame the node sends waits one of them
        (drawn with ``seed``) instead of ``compute_delay_s``: how a recorded run's
        latencies drive a lockstep run.
    seed : int
        Seed of the draws from ``delay_samples_s``.
    """

    drift_ppm: float = 0.0
    compute_delay_s: float = 0.0
    phase_s: float | None = None
    delay_samples_s: tuple | None = None
    seed: int = 0

    def delay_source(self) -> Callable[[], float]:
        """A callable returning the delay of the next sent frame [s]."""
        if not self.delay_samples_s:
            return lambda: self.compute_delay_s
        samples = np.asarray(self.delay_samples_s, dtype=float)
        draws = np.random.default_rng(self.seed)
        return lambda: float(samples[draws.integers(len(samples))])


class _VirtualClock:
    """Shared simulated time [s].

    ``virtual``: nothing waits on the wall clock, so a node may leave work no one reads
    until the next event (the machine's hydraulics integrate their held ticks then).
    ``stage``: the index of the node ticking now, :data:`ARRIVING` while frames arrive,
    :data:`OVER` once the run is through.
    """

    __slots__ = ("now", "stage")
    virtual = True

    def __init__(self) -> None:
        self.now = 0.0
        self.stage = ARRIVING

    def __call__(self) -> float:
        return self.now


def drive_nodes(nodes: Mapping[str, TickedNode], link: CanLink, duration: float,
                timing: Mapping[str, NodeTiming] | None = None, logger: can.Listener | None = None,
                progress: Callable[[float], None] | None = None) -> dict[str, TickStats]:
    """Run ``nodes`` (name -> node) on ``link`` for ``duration`` simulated seconds.

    ``logger`` (a python-can listener) records every frame as it arrives on the bus. A node
    with an ``accepts_frame(can_id, extended, remote)`` method is handed only the frames it
    accepts (:meth:`CanLink.add_node`); with a ``watch_filter(changed)`` method too, its answers are kept
    per identifier until it calls ``changed()``. A node with a ``tick_schedule(phase_s, period_s, ticks_run)``
    method is told, before its start, that it ticks at ``phase_s + n * period_s`` [s], n = 0, 1, ...;
    when it returns True its ticks only take the time (nothing else happens in them), and instead
    of calling them the driver leaves the node to make them itself when it is next looked at:
    ``ticks_run()`` is how many of them the driver would have made by then (the same times, and
    the same order among the other nodes' ticks and the arrivals).
    ``progress(t)`` is called about every simulated second. Returns tick statistics per
    node (no overruns in virtual time).
    """
    timing = timing or {}
    clock = _VirtualClock()
    names = list(nodes)
    periods: list[float] = []
    phases: list[float] = []
    lazy: list[Callable[[], int] | None] = []   # ticks_run of the nodes that make their ticks themselves
    for name in names:
        watch_filter = getattr(nodes[name], "watch_filter", None)
        link.add_node(name, accepts=getattr(nodes[name], "accepts_frame", None), accepts_kept=watch_filter is not None)
        if watch_filter is not None:
            watch_filter(functools.partial(link.filter_changed, name))
    if logger is not None:
        link.add_node(LOG_NODE)
    for name in names:
        node = nodes[name]
        node_timing = timing.get(name, NodeTiming())
        period = node.period_s * (1.0 + node_timing.drift_ppm * 1e-6)
        phase = node_timing.phase_s if node_timing.phase_s is not None else node.phase_s
        periods.append(period)
        phases.append(period if phase is None else phase)
        schedule = getattr(node, "tick_schedule", None)
        ticks_run = _ticks_run(phases[-1], period, len(lazy), clock, duration + 1e-12)
        lazy.append(ticks_run if schedule is not None and schedule(phases[-1], period, ticks_run) else None)
        node.start(0.0, _sender(link, name, node_timing, clock), clock)
    handlers = {name: node.on_frame for name, node in nodes.items()}
    if logger is not None:
        handlers[LOG_NODE] = lambda msg, now: logger.on_message_received(msg)
    ticks = _tick_loop([nodes[name].on_tick for name in names], periods, phases, link, handlers, clock,
                       duration + 1e-12, progress, [made is not None for made in lazy])
    clock.now, clock.stage = duration, OVER
    for k, made in enumerate(lazy):
        if made is not None:
            ticks[k] = made()
    for node in nodes.values():
        node.stop(duration)
    stats = {}
    for name, count in zip(names, ticks, strict=True):
        # every tick in virtual time is on time: lateness 0, no overrun
        stats[name] = TickStats(ticks=count, lateness=array("d", bytes(8 * count)))
    return stats


def _sender(link: CanLink, name: str, node_timing: NodeTiming, clock: _VirtualClock) -> Send:
    """The ``send(msg)`` of node ``name``: submit to ``link`` after the node's compute delay."""
    submit = link.submit
    if node_timing.delay_samples_s:
        delay = node_timing.delay_source()

        def send(msg: can.Message) -> None:
            submit(name, msg, clock.now + delay())
    else:
        compute_delay = node_timing.compute_delay_s

        def send(msg: can.Message) -> None:
            submit(name, msg, clock.now + compute_delay)
    return send


def _ticks_run(phase: float, period: float, k: int, clock: _VirtualClock, end: float) -> Callable[[], int]:
    """``ticks_run()``: how many ticks of node ``k`` (at ``phase + n * period`` [s]) :func:`_tick_loop`
    has made by the clock's time and stage (all through ``end`` [s] once the run is over)."""
    run = 0

    def ticks_run() -> int:
        nonlocal run
        now, stage = clock.now, clock.stage
        if stage == OVER:
            now = end
        while True:
            t = phase + run * period   # the loop's time of tick ``run``
            if t < now or (t == now and stage > k):
                run += 1
            else:
                return run
    return ticks_run


def _tick_loop(on_tick: list[Callable[[float], None]], periods: list[float], phases: list[float], link: CanLink,
               handlers: Mapping[str, Callable[[can.Message, float], object]], clock: _VirtualClock, end: float,
               progress: Callable[[float], None] | None, lazy: list[bool]) -> list[int]:
    """Deliver the link's arrivals and tick the nodes due, in time order, through ``end`` [s].

    Node k ticks at ``phases[k] + n * periods[k]`` [s], n = 0, 1, ...; nodes due together
    tick in list order, after every arrival up to that instant. A ``lazy`` node's ticks are
    left to it (:func:`_ticks_run`). Returns the ticks per node (0 for the lazy ones).
    """
    ticks = [0] * len(on_tick)
    due = [(phase, k) for k, phase in enumerate(phases) if not lazy[k]]   # heap of (next tick [s], node)
    heapq.heapify(due)
    pop, push = heapq.heappop, heapq.heappush
    deliver_through = link.deliver_through
    next_progress = 1.0
    ticking: list[int] = []
    while True:
        t_tick = due[0][0] if due else math.inf
        clock.stage = ARRIVING
        deliver_through(t_tick if t_tick < end else end, handlers, clock)
        if t_tick > end:
            return ticks
        clock.now = t_tick
        while due and due[0][0] == t_tick:
            ticking.append(pop(due)[1])
        for k in ticking:   # in list order: the heap orders equal times by node
            clock.stage = k
            on_tick[k](t_tick)
            count = ticks[k] = ticks[k] + 1
            push(due, (phases[k] + count * periods[k], k))
        ticking.clear()
        if progress is not None and t_tick >= next_progress:
            progress(t_tick)
            next_progress += 1.0
