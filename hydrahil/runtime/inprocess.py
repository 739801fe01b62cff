"""Nodes in one process, each in its own thread, on an in-process python-can bus."""
from __future__ import annotations

import itertools
import os
import sys
import threading
from collections.abc import Callable, Mapping

import can

from hydrahil.bus.node import TickedNode
from hydrahil.bus.transport import open_bus
from hydrahil.jit import resolve_kernels
from hydrahil.runtime.realtime import SHARED_SPIN_S, TickStats, run_realtime

_channels = itertools.count()
#: Interpreter switch interval while both nodes run [s] (Python's default: 5 ms).
SWITCH_INTERVAL_S = 20e-6


def run_pair(plant_node: TickedNode, controller_node: TickedNode, duration: float | None, interface: str = "virtual",
             channel: str | None = None, logger: can.Listener | None = None,
             stop: threading.Event | None = None) -> tuple[TickStats, TickStats]:
    """Run plant and controller nodes side by side for ``duration`` [s] (None: until ``stop``).

    Returns ``(plant_stats, controller_stats)``; see :func:`run_nodes`.
    """
    stats = run_nodes({"controller": controller_node, "plant": plant_node}, duration, interface, channel,
                      logger, stop, logged="plant")
    return stats["plant"], stats["controller"]


def run_nodes(nodes: Mapping[str, TickedNode], duration: float | None, interface: str = "virtual", channel: str | None = None,
              logger: can.Listener | None = None, stop: threading.Event | None = None, logged: str | None = None,
              open_one: Callable[[], can.BusABC] | None = None) -> dict[str, TickStats]:
    """Run ``nodes`` (name -> node) side by side, one thread and bus each, for ``duration`` [s].

    Threads share the interpreter lock, so none spins before its deadlines (a
    spinning thread would hold the lock for the whole switch interval); each blocks in
    ``recv`` until the deadline instead. A frame wakes the receiving thread, which then
    waits for the lock until the sender blocks or the switch interval ends: the
    interval is cut to 20 us for the run. ``logger`` records the frames the node
    ``logged`` (default: the last) sends and receives. ``open_one()`` opens each node's
    bus (default: ``interface`` on ``channel``); ``duration`` None runs until ``stop``.
    Returns tick statistics by name.
    """
    channel = channel or f"hydrahil-{os.getpid()}-{next(_channels)}"
    stop = stop or threading.Event()
    logged = logged or list(nodes)[-1]
    results, errors = {}, []
    open_one = open_one or (lambda: open_bus(interface, channel))
    resolve_kernels()  # before any thread's clock starts: a load in one thread would stall the others
    buses = {name: open_one() for name in nodes}
    previous_interval = sys.getswitchinterval()
    sys.setswitchinterval(SWITCH_INTERVAL_S)

    def target(name, node, log):
        try:
            results[name] = run_realtime(node, buses[name], duration, stop, spin_s=SHARED_SPIN_S, logger=log)
        except BaseException as exc:  # surfaced in the caller's thread
            errors.append(exc)
            stop.set()

    threads = [threading.Thread(target=target, args=(name, node, logger if name == logged else None), name=name)
               for name, node in nodes.items()]
    try:
        for thread in threads:
            thread.start()
        for thread in threads:
            while thread.is_alive():
                thread.join(timeout=0.1)
    except KeyboardInterrupt:
        stop.set()
        for thread in threads:
            thread.join()
    finally:
        sys.setswitchinterval(previous_interval)
        for bus in buses.values():
            bus.shutdown()
    if errors:
        raise errors[0]
    return results
