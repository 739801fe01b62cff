"""Tick lateness, deadline misses and CPU cost of the plant loop alone at several rates.

The plant node runs under :func:`~hydrahil.runtime.realtime.run_realtime` on a python-can
``virtual`` bus of its own (its frames go nowhere), receiving while it waits and
spinning the last ``spin_s`` before each deadline. A miss is an overrun (a tick later
than half a period) or a skipped tick. CPU time is thread time: of the node's own
work (``on_tick`` and ``on_frame``) and of the whole loop (spin included).
"""
from __future__ import annotations

import time

from bench.nodes import plant_at
from hydrahil.bus.transport import open_bus
from hydrahil.metrics.latency import percentiles_us
from hydrahil.runtime.host import prepare_realtime, release_realtime
from hydrahil.runtime.realtime import SPIN_S, run_realtime

RATES_HZ = (1000, 2000, 5000)


def spin_for(period_s: float) -> float:
    """Spin before each deadline [s]: the CLI's :data:`~hydrahil.runtime.realtime.SPIN_S`, at most a quarter period."""
    return min(SPIN_S, period_s / 4)


def _timed(method, total: list):
    clock = time.thread_time

    def wrapper(*args):
        t = clock()
        method(*args)
        total[0] += clock() - t
    return wrapper


def plant_loop(rate_hz: float, duration: float, fifo_priority: int | None = None,
               timer_slack_ns: int | None = None) -> dict:
    """Run the plant alone at ``rate_hz`` for ``duration`` [s]; its timing figures.

    The host is tuned by :func:`~hydrahil.runtime.host.prepare_realtime` (collector
    frozen, plus ``fifo_priority`` and ``timer_slack_ns`` when given) for the run only.

    Returns lateness percentiles [us], ``misses`` (overruns + skipped), CPU per cycle
    [us] and ``realtime_factor`` (period over the node's CPU per cycle), plus the raw
    lateness [s] under ``samples``.
    """
    period = 1.0 / rate_hz
    spin = spin_for(period)
    node = plant_at(period)
    work = [0.0]
    node.on_tick = _timed(node.on_tick, work)
    node.on_frame = _timed(node.on_frame, work)
    bus = open_bus("virtual", f"bench-jitter-{time.monotonic_ns()}")
    tuning = prepare_realtime(gc_freeze=True, fifo_priority=fifo_priority, timer_slack_ns=timer_slack_ns)
    try:
        cpu0 = time.thread_time()
        stats = run_realtime(node, bus, duration, spin_s=spin)
        loop_cpu = time.thread_time() - cpu0
    finally:
        release_realtime(tuning)
        bus.shutdown()
    late = percentiles_us(stats.lateness, points=(50, 99, 99.9))
    ticks = max(stats.ticks, 1)
    work_per_cycle = work[0] / ticks
    return {"rate_hz": rate_hz, "period_us": period * 1e6, "spin_us": spin * 1e6, "duration_s": duration,
            "deadlines": stats.ticks + stats.skipped, "cycles": stats.ticks,
            "overruns": stats.overruns, "skipped": stats.skipped, "misses": stats.overruns + stats.skipped,
            "late_p50_us": late["p50"], "late_p99_us": late["p99"], "late_p99.9_us": late["p99.9"],
            "late_max_us": late["max"], "work_cpu_per_cycle_us": work_per_cycle * 1e6,
            "loop_cpu_per_cycle_us": loop_cpu / ticks * 1e6,
            "realtime_factor": period / work_per_cycle if work_per_cycle > 0 else float("nan"),
            "host": {k: v for k, v in tuning.items() if k != "previous"},
            "samples": {"lateness_s": list(stats.lateness)}}
