"""Echo peer of the latency floor: answers every frame ``ID`` with frame ``ID + 1`` at once.

Uses python-can only, like any python-can program on the bus. Prints ``ready`` once the
bus is open and runs until SIGTERM/SIGINT or ``--duration`` seconds. ``--rt-priority N``
switches it to ``SCHED_FIFO`` once the bus is open: its start-up (imports, the socket)
runs in default scheduling and never holds a CPU from real-time nodes already running.

    python bench/echo_peer.py -i udp_multicast -c 239.74.163.2 --id 0x7F0 [--rt-priority N]
"""
import argparse
import os
import signal
import sys
import time

import can


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-i", "--interface", default="udp_multicast")
    parser.add_argument("-c", "--channel", default="239.74.163.2")
    parser.add_argument("--id", type=lambda s: int(s, 0), default=0x7F0, help="frame ID to answer")
    parser.add_argument("--duration", type=float, default=120.0, help="longest run [s]")
    parser.add_argument("--rt-priority", type=int, default=None, metavar="N",
                        help="SCHED_FIFO priority once the bus is open (default: default scheduling)")
    args = parser.parse_args()
    running = [True]
    signal.signal(signal.SIGTERM, lambda *_: running.__setitem__(0, False))
    bus = can.Bus(interface=args.interface, channel=args.channel)
    if args.rt_priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.rt_priority))
        except (OSError, ValueError) as exc:
            bus.shutdown()
            print(f"error: SCHED_FIFO at {args.rt_priority}: {exc}", file=sys.stderr)
            return 2
    answered = 0
    print("ready", flush=True)
    end = time.monotonic() + args.duration
    try:
        while running[0] and time.monotonic() < end:
            msg = bus.recv(timeout=0.1)
            if msg is not None and msg.arbitration_id == args.id:
                bus.send(can.Message(arbitration_id=args.id + 1, data=msg.data, is_extended_id=False))
                answered += 1
    except KeyboardInterrupt:
        pass
    finally:
        bus.shutdown()
    print(f"answered {answered}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
