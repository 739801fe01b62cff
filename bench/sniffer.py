"""A bus sniffer process: the receive time the bus gives every frame, nothing else.

    python -m bench.sniffer -i udp_multicast -c 239.74.163.2 --out frames.json

Prints ``ready`` once the bus is open; on SIGTERM/SIGINT writes ``{"t": [...], "id":
[...], "b0": [...]}`` to ``--out``: the timestamp python-can gives each received frame
(on ``udp_multicast`` the kernel's ``SO_TIMESTAMPNS`` of the datagram) [s], its ID and
its first data byte. The frames' own clocks (their ``timestamp`` as sent) are ignored.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
from array import array

import can


def drain(bus: can.BusABC, times: array, ids: array, first: array, running=lambda: True,
          timeout: float = 0.05) -> None:
    """Append the receive time, ID and first data byte of each frame on ``bus`` until
    ``running()`` is false (a ``recv`` returning None ends a pass with ``timeout`` 0)."""
    while running():
        msg = bus.recv(timeout=timeout)
        if msg is None:
            if timeout == 0:
                return
            continue
        times.append(msg.timestamp)
        ids.append(msg.arbitration_id)
        first.append(msg.data[0] if msg.dlc else 0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-i", "--interface", default="udp_multicast")
    parser.add_argument("-c", "--channel", default="239.74.163.2")
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    running = [True]
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: running.__setitem__(0, False))
    times, ids, first = array("d"), array("l"), array("B")
    with can.Bus(interface=args.interface, channel=args.channel) as bus:
        print("ready", flush=True)
        drain(bus, times, ids, first, lambda: running[0])
    with open(args.out, "w") as out:
        json.dump({"t": list(times), "id": list(ids), "b0": list(first)}, out)
    print(f"frames {len(times)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
