"""Sensor-to-command latency of the nodes against a raw python-can echo on the same bus.

The latency is what the plant node records: from the transmission of its sensor set to
the reception of the next valid command [s]. The floor is the round trip of one frame
through a peer that only receives and sends again, on the same bus, in the same run.

``virtual``: both nodes in one process (:func:`~hydrahil.runtime.inprocess.run_pair`),
the echo through :func:`~hydrahil.metrics.latency.echo_round_trips`.
``udp_multicast``: ``hydrahil controller`` and ``hydrahil plant`` as two processes in a
private network namespace, the echo between ``bench/echo_peer.py`` and
:mod:`bench.echo_client` in the same namespace.
"""
from __future__ import annotations

import signal
import sys
import time

from bench.namespace import REPO
from bench.processes import HYDRAHIL, PATIENT_CYCLES, STARTUP_S, Processes, host_flags, last_json
from bench.progress import note
from hydrahil.bus.transport import open_bus
from hydrahil.metrics.latency import echo_round_trips, percentiles_us
from hydrahil.metrics.report import controller_summary, plant_summary
from hydrahil.runtime.host import prepare_realtime, release_realtime
from hydrahil.runtime.inprocess import run_pair

ECHO_ID = 0x7F0
NODE_KEYS = ("cycles", "overruns", "skipped", "tick_late_p50_us", "tick_late_p99_us", "frames_sent",
             "send_errors", "frames_accepted", "rejected_total", "lost")


def _figures(latency_us: dict, echo_s: list[float]) -> dict:
    echo_us = percentiles_us(echo_s)
    ratio = {f"plant_round_trip_to_echo_{p}": (latency_us[p] / echo_us[p] if echo_us["n"] and latency_us["n"] else float("nan"))
             for p in ("p50", "p99")}
    return {"plant_round_trip_us": latency_us, "echo_us": echo_us, **ratio}


def _node_figures(summary: dict) -> dict:
    figures = {k: summary[k] for k in NODE_KEYS if k in summary}
    figures["misses"] = summary["overruns"] + summary["skipped"]
    figures["deadlines"] = summary["cycles"] + summary["skipped"]
    return figures


def run_virtual(templates, duration: float, echo_count: int, fifo_priority: int | None = None) -> dict:
    """Both nodes and the echo on python-can ``virtual`` in this process.

    Returns the figures and, under ``samples``, the raw latencies and round trips [s].
    """
    plant, controller = templates.pair()
    tuning = prepare_realtime(gc_freeze=True, fifo_priority=fifo_priority)
    try:
        channel = f"bench-echo-{time.monotonic_ns()}"
        buses = [open_bus("virtual", channel) for _ in range(2)]
        try:
            echo = echo_round_trips(*buses, count=echo_count, frame_id=ECHO_ID)
        finally:
            for bus in buses:
                bus.shutdown()
        plant_stats, controller_stats = run_pair(plant, controller, duration)
    finally:
        release_realtime(tuning)
    p = plant_summary(plant, plant_stats)
    c = controller_summary(controller, controller_stats)
    return {**_figures(p["plant_round_trip_us"], echo), "plant": _node_figures(p), "controller": _node_figures(c),
            "host": {k: v for k, v in tuning.items() if k != "previous"},
            "samples": {"plant_round_trip_s": list(plant.latencies), "echo_s": echo}}


def udp_echo(netns: str, channel: str, count: int, fifo_priority: int | None = None) -> list[float]:
    """Round trips [s] between two python-can processes on ``udp_multicast`` in ``netns``."""
    bus = ["-i", "udp_multicast", "-c", channel]
    with Processes(netns) as procs:
        peer = procs.start([sys.executable, str(REPO / "bench" / "echo_peer.py"), *bus, "--id", hex(ECHO_ID),
                            *host_flags(fifo_priority)])
        if peer.stdout.readline().strip() != "ready":
            raise RuntimeError(f"echo peer did not start: {peer.communicate(timeout=5)[1][-2000:]}")
        client = procs.start([sys.executable, "-m", "bench.echo_client", *bus, "--id", hex(ECHO_ID),
                              "--count", str(count), *host_flags(fifo_priority)])
        result = last_json(client, "echo client", timeout=60 + count * 0.01)
        peer.send_signal(signal.SIGTERM)
        peer.communicate(timeout=10)
    if result["lost"]:
        note(f"echo: {result['lost']} of {count} frames not answered")
    return result["round_trips_s"]


def run_udp(netns: str, channel: str, duration: float, echo_count: int, fifo_priority: int | None = None) -> dict:
    """``hydrahil controller`` and ``hydrahil plant`` as processes on ``udp_multicast`` in ``netns``.

    The controller starts first; the plant runs ``duration`` seconds once the
    controller's frames are heard. Raw latencies are not available across processes:
    ``samples`` holds the round trips only.
    """
    echo = udp_echo(netns, channel, echo_count, fifo_priority)
    bus = ["-i", "udp_multicast", "-c", channel]
    with Processes(netns) as procs:
        controller = procs.start_controller(channel, fifo_priority)
        note(f"latency: plant for {duration:g} s")
        plant = procs.start([*HYDRAHIL, "plant", *bus, "--json", "--duration", str(duration),
                             "--timeout-cycles", str(PATIENT_CYCLES), *host_flags(fifo_priority)])
        p = last_json(plant, "hydrahil plant", timeout=duration + STARTUP_S)
        controller.send_signal(signal.SIGTERM)
        c = last_json(controller, "hydrahil controller", timeout=30)
    host = {"plant": p.get("host"), "controller": c.get("host")}
    for side in host.values():
        if side:
            side.pop("previous", None)
    return {**_figures(p["plant_round_trip_us"], echo), "plant": _node_figures(p), "controller": _node_figures(c),
            "host": host, "samples": {"plant_round_trip_s": None, "echo_s": echo}}
