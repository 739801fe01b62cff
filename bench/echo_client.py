"""Client of the latency floor: round trips of frames answered by ``bench/echo_peer.py``.

    python -m bench.echo_client -i udp_multicast -c 239.74.163.2 --count 2000 [--period-ms 1] [--rt-priority N]

prints one JSON object: ``round_trips_s`` (list, s) and ``lost`` (frames never answered).
With ``--period-ms`` the frames leave on a fixed period (like a sensor set) instead of
back to back, so that the peer wakes from an idle wait for each as a node does.
``--rt-priority N`` switches it to ``SCHED_FIFO`` once the bus is open (its start-up runs
in default scheduling and never holds a CPU from real-time nodes already running).
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import can

from hydrahil.metrics.latency import round_trips
from hydrahil.runtime.host import APPLIED, prepare_realtime


def paced_round_trips(bus: can.BusABC, count: int, frame_id: int, period_s: float) -> tuple[list[float], int]:
    """:func:`~hydrahil.metrics.latency.round_trips` one frame every ``period_s`` [s]."""
    times: list[float] = []
    lost = 0
    start = time.perf_counter()
    for i in range(count):
        wait = start + i * period_s - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        one, missed = round_trips(bus, 1, frame_id, timeout=max(period_s, 0.1))
        times += one
        lost += missed
    return times, lost


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-i", "--interface", default="udp_multicast")
    parser.add_argument("-c", "--channel", default="239.74.163.2")
    parser.add_argument("--id", type=lambda s: int(s, 0), default=0x7F0)
    parser.add_argument("--count", type=int, default=2000)
    parser.add_argument("--period-ms", type=float, default=None)
    parser.add_argument("--rt-priority", type=int, default=None, metavar="N",
                        help="SCHED_FIFO priority once the bus is open (default: default scheduling)")
    args = parser.parse_args()
    with can.Bus(interface=args.interface, channel=args.channel) as bus:
        if args.rt_priority is not None:
            fifo = prepare_realtime(gc_freeze=False, fifo_priority=args.rt_priority)["fifo"]
            if fifo != APPLIED:
                print(f"error: SCHED_FIFO at {args.rt_priority}: {fifo}", file=sys.stderr)
                return 2
        if args.period_ms is None:
            times, lost = round_trips(bus, args.count, args.id)
        else:
            times, lost = paced_round_trips(bus, args.count, args.id, args.period_ms * 1e-3)
    print(json.dumps({"round_trips_s": times, "lost": lost}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
