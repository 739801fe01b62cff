"""Virtual-time driver: the same nodes and frames, a modelled link, no wall clock.

Nodes tick on their own periods (with optional clock drift and phase); frames go
through a :class:`~hydrahil.bus.link.CanLink` that times them on the wire, arbitrates
by ID and delivers them with the modelled latency, jitter, drops and corruption. Every
arrival is handled before a tick due at the same instant, and nodes due together tick
in the order given, so a run is a pure function of its inputs and seed.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from hydrahil.bus.node import TickedNode
from hydrahil.runtime.realtime import TickStats

LOG_NODE = "bus-log"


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

    def delay_source(self):
        """A callable returning the delay of the next sent frame [s]."""
        if not self.delay_samples_s:
            return lambda: self.compute_delay_s
        samples = np.asarray(self.delay_samples_s, dtype=float)
        draws = np.random.default_rng(self.seed)
        return lambda: float(samples[draws.integers(len(samples))])


class _VirtualClock:
    """Shared simulated time [s]."""

    __slots__ = ("now",)

    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def drive_nodes(nodes: Mapping[str, TickedNode], link, duration: float, timing: dict | None = None, logger=None,
                progress=None) -> dict[str, TickStats]:
    """Run ``nodes`` (name -> node) on ``link`` for ``duration`` simulated seconds.

    ``logger`` (a python-can listener) records every frame as it arrives on the bus.
    ``progress(t)`` is called about every simulated second. Returns tick statistics per
    node (no overruns in virtual time).
    """
    timing = timing or {}
    clock = _VirtualClock()
    periods, phases, next_tick, ticks = {}, {}, {}, {}
    stats = {name: TickStats() for name in nodes}
    for name in nodes:
        link.add_node(name)
    if logger is not None:
        link.add_node(LOG_NODE)
    for name, node in nodes.items():
        node_timing = timing.get(name, NodeTiming())
        periods[name] = node.period_s * (1.0 + node_timing.drift_ppm * 1e-6)
        phase = node_timing.phase_s if node_timing.phase_s is not None else node.phase_s
        phases[name] = periods[name] if phase is None else phase
        next_tick[name] = phases[name]
        ticks[name] = 0
        if node_timing.delay_samples_s:
            delay = node_timing.delay_source()

            def send(msg, _name=name, _delay=delay):
                link.submit(_name, msg, clock.now + _delay())
        else:
            def send(msg, _name=name, _delay=node_timing.compute_delay_s):
                link.submit(_name, msg, clock.now + _delay)

        node.start(0.0, send, clock)
    handlers = {name: node.on_frame for name, node in nodes.items()}
    if logger is not None:
        handlers[LOG_NODE] = lambda msg, now: logger.on_message_received(msg)
    order = [(name, nodes[name], stats[name]) for name in nodes]
    next_progress = 1.0
    end = duration + 1e-12
    inf = math.inf
    while True:
        t_tick = min(next_tick.values())
        link.deliver_through(t_tick if t_tick < end else end, handlers, clock)
        if t_tick > end:
            break
        clock.now = t_tick
        for name, node, node_stats in order:
            if next_tick[name] == t_tick:
                node_stats.record(0.0, inf)
                node.on_tick(t_tick)
                ticks[name] += 1
                next_tick[name] = phases[name] + ticks[name] * periods[name]
        if progress is not None and t_tick >= next_progress:
            progress(t_tick)
            next_progress += 1.0
    clock.now = duration
    for node in nodes.values():
        node.stop(duration)
    return stats
