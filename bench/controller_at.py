"""A controller node at any cycle, as ``hydrahil controller`` runs it (bench use only).

    python -m bench.controller_at -c 239.74.163.2 --cycle-us 200 [--rt-priority 10] [--duration S]

``hydrahil controller --cycle-ms`` stops at 0.5 ms; this one builds the node with the
same factory for any cycle (trigger ``cycle``, no trace), tunes the host like the CLI
(frozen collector, SCHED_FIFO when asked) and prints the controller summary as one JSON
line at SIGTERM/SIGINT or after ``--duration``.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import threading

from hydrahil.bus.transport import open_bus
from hydrahil.metrics.report import controller_summary
from hydrahil.nodes.factory import build_controller_node
from hydrahil.runtime.host import prepare_realtime
from hydrahil.runtime.realtime import run_realtime


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-i", "--interface", default="udp_multicast")
    parser.add_argument("-c", "--channel", default="239.74.163.2")
    parser.add_argument("--cycle-us", type=float, required=True)
    parser.add_argument("--trigger", default="cycle", choices=("cycle", "event"))
    parser.add_argument("--rt-priority", type=int, default=None)
    parser.add_argument("--stale-cycles", type=int, default=1000)
    parser.add_argument("--duration", type=float, default=None)
    args = parser.parse_args()
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    node = build_controller_node(cycle_s=args.cycle_us * 1e-6, trigger=args.trigger,
                                 stale_cycles=args.stale_cycles, reference="step:0.1", record=False)
    bus = open_bus(args.interface, args.channel)
    try:
        host = prepare_realtime(gc_freeze=True, fifo_priority=args.rt_priority)
        host.pop("previous")
        stats = run_realtime(node, bus, args.duration, stop)
    finally:
        bus.shutdown()
    print(json.dumps({**controller_summary(node, stats), "host": host}, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
