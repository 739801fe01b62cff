"""The price of ``--stream``: the plant's tick lateness with and without the live stream, same run.

``python -m bench.stream [--duration 5] [--rounds 2] [--rate 50] [--json]`` runs the valve
cylinder's plant and controller on the in-process virtual bus (one thread each, as
``hydrahil demo`` does) for ``--duration`` seconds, without and with a
:class:`~hydrahil.monitor.publisher.LiveStream` of both nodes at ``--rate`` Hz to a
receiver on 127.0.0.1, alternating ``--rounds`` times so that both see the same host.
Prints the plant's tick lateness p50/p99 [us] of each, their ratio (with / without), and
the datagrams sent, received and dropped.
"""
from __future__ import annotations

import argparse
import json
import socket
import threading
from contextlib import nullcontext

import numpy as np

from hydrahil.bus.node import DurationStore
from hydrahil.monitor.publisher import LiveStream
from hydrahil.nodes.factory import build_controller_node, build_plant_node
from hydrahil.runtime.inprocess import run_nodes


class Counter:
    """Datagrams arriving on a local UDP port while a ``with`` block runs."""

    def __init__(self) -> None:
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socket.bind(("127.0.0.1", 0))
        self.socket.settimeout(0.1)
        self.address = self.socket.getsockname()
        self.received = 0
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> Counter:
        self._thread.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self._done.set()
        self._thread.join()
        self.socket.close()

    def _run(self) -> None:
        while not self._done.is_set():
            try:
                self.socket.recv(65536)
                self.received += 1
            except TimeoutError:
                continue


def _lateness_us(store: DurationStore) -> dict:
    return store.percentiles_us((50, 99)) if hasattr(store, "percentiles_us") else \
        {f"p{p}": float(np.percentile(np.asarray(store) * 1e6, p)) for p in (50, 99)}


def one_run(duration_s: float, rate_hz: float | None) -> dict:
    """Plant and controller for ``duration_s`` [s], streamed at ``rate_hz`` (None: not streamed)."""
    plant, controller = build_plant_node(record=False), build_controller_node(record=False)
    nodes = {"controller": controller, "plant": plant}
    with Counter() as counter:
        stream = None if rate_hz is None else LiveStream([counter.address], rate_hz)
        if stream is not None:
            stream.attach(nodes)
        with stream if stream is not None else nullcontext():
            stats = run_nodes(nodes, duration_s, logged="plant")
        threading.Event().wait(0.2)   # the last datagrams on their way
    return {"lateness_us": _lateness_us(stats["plant"].lateness), "plant_skipped": stats["plant"].skipped,
            "sent": 0 if stream is None else stream.sent, "dropped": 0 if stream is None else stream.dropped,
            "received": counter.received}


def measure(duration_s: float, rounds: int, rate_hz: float) -> dict:
    """Alternating runs without and with the stream; the figures of each and their ratio."""
    runs: dict[str, list] = {"without": [], "with": []}
    for _ in range(rounds):
        runs["without"].append(one_run(duration_s, None))
        runs["with"].append(one_run(duration_s, rate_hz))
    result: dict = {"duration_s": duration_s, "rounds": rounds, "rate_hz": rate_hz}
    for name, made in runs.items():
        result[name] = {"plant_late_p50_us": float(np.median([r["lateness_us"]["p50"] for r in made])),
                        "plant_late_p99_us": float(np.median([r["lateness_us"]["p99"] for r in made])),
                        "plant_skipped": sum(r["plant_skipped"] for r in made)}
    result["datagrams"] = {key: sum(r[key] for r in runs["with"]) for key in ("sent", "received", "dropped")}
    result["p50_ratio"] = result["with"]["plant_late_p50_us"] / result["without"]["plant_late_p50_us"]
    result["p99_ratio"] = result["with"]["plant_late_p99_us"] / result["without"]["plant_late_p99_us"]
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.stream", description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=5.0, help="each run [s] (default: %(default)s)")
    parser.add_argument("--rounds", type=int, default=2, help="runs without and with, alternating")
    parser.add_argument("--rate", type=float, default=50.0, help="samples per second and node (default: %(default)s)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    result = measure(args.duration, args.rounds, args.rate)
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    sent = result["datagrams"]
    print(f"stream: plant and controller at {args.rate:g} Hz each, {args.rounds} x {args.duration:g} s each way; "
          f"datagrams sent {sent['sent']}, received {sent['received']}, dropped {sent['dropped']}")
    for name in ("without", "with"):
        run = result[name]
        print(f"  plant {name:<7}  tick late p50 {run['plant_late_p50_us']:7.1f} us  "
              f"p99 {run['plant_late_p99_us']:7.1f} us  skipped {run['plant_skipped']}")
    print(f"  ratio with/without: p50 {result['p50_ratio']:.2f}, p99 {result['p99_ratio']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
