"""Bare cyclic sleeper: the host's own scheduling latency, the floor of a deadline soak.

Wakes at absolute deadlines every ``--period-ms`` (sleeping in between, no bus, no work),
as ``cyclictest`` does, and prints one JSON object: the deadlines, how late each wake-up
was (p50, p99, max [us]) and the misses (wake-ups more than half a period late, or whole
periods lost), with the steal time the kernel accounted meanwhile [ms]. A miss here is
the host's: nothing of hydrahil runs in this process. ``--rt-priority N`` measures what
a ``SCHED_FIFO`` node can expect: the probe switches to it after its imports, as a node
does after its set-up, so its start-up never holds a CPU from real-time nodes running.

    python -m bench.cyclic_probe --seconds 60 [--period-ms 1] [--rt-priority N]
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time

from hydrahil.metrics.streaming import duration_percentiles_us
from hydrahil.runtime.host import APPLIED, prepare_realtime, real_time_policy


def steal_ms() -> float:
    """Steal time of all CPUs so far [ms] (``/proc/stat``; nan where it is not readable)."""
    try:
        with open("/proc/stat") as stat:
            fields = stat.readline().split()
        return int(fields[8]) * 1000.0 / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def probe(seconds: float, period_s: float, stop=lambda: False) -> dict:
    """Sleep to every deadline for ``seconds`` [s]; the figures :mod:`bench.cyclic_probe` prints."""
    clock = time.perf_counter
    lateness: list[float] = []
    misses = skipped = 0
    steal0 = steal_ms()
    start = clock()
    k = 1
    while not stop():
        deadline = start + k * period_s
        if deadline > start + seconds:
            break
        wait = deadline - clock()
        if wait > 0:
            time.sleep(wait)
        late = clock() - deadline
        if late > period_s:
            lost = int(late // period_s)
            skipped += lost
            k += lost
            late -= lost * period_s
        if late > period_s / 2:
            misses += 1
        lateness.append(late)
        k += 1
    figures = duration_percentiles_us(lateness, points=(50, 99))
    return {"deadlines": len(lateness) + skipped, "late_p50_us": figures["p50"], "late_p99_us": figures["p99"],
            "late_max_us": figures["max"], "overruns": misses, "skipped": skipped, "misses": misses + skipped,
            "steal_ms": steal_ms() - steal0, "period_s": period_s, "real_time": real_time_policy()}


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m bench.cyclic_probe", description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, metavar="S", help="length of the run (default 60)")
    parser.add_argument("--period-ms", type=float, default=1.0, metavar="MS", help="deadline period (default 1)")
    parser.add_argument("--rt-priority", type=int, default=None, metavar="N",
                        help="SCHED_FIFO priority (default: default scheduling)")
    args = parser.parse_args(argv)
    if not args.seconds > 0:
        parser.error(f"--seconds: must be > 0, got {args.seconds}")
    if not 0.1 <= args.period_ms <= 1000:
        parser.error(f"--period-ms: must be 0.1..1000, got {args.period_ms}")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    stopped = [False]
    signal.signal(signal.SIGTERM, lambda *_: stopped.__setitem__(0, True))
    if args.rt_priority is not None:
        fifo = prepare_realtime(gc_freeze=False, fifo_priority=args.rt_priority)["fifo"]
        if fifo != APPLIED:
            print(f"error: SCHED_FIFO at {args.rt_priority}: {fifo}", file=sys.stderr)
            return 2
    print(json.dumps(probe(args.seconds, args.period_ms * 1e-3, lambda: stopped[0])), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
