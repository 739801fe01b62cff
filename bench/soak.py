"""Long run of the closed loop at 1 kHz, sampling resident memory and cumulative misses.

``virtual``: both nodes in this process (:func:`~hydrahil.runtime.inprocess.run_pair`).
``udp_multicast``: ``hydrahil controller`` as a process and the plant in a child
process (``python -m bench.soak``) built and run as ``hydrahil plant`` does, which
prints one JSON line per sample, then its summary. Nodes keep their CLI defaults
(trace recorded, collector frozen), so memory growth is what a deployment would see.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time

from hydrahil.metrics.report import controller_summary, plant_summary

PAGE_KEY = "VmRSS:"


def rss_mb(pid: int | str = "self") -> float:
    """Resident set size of process ``pid`` [MiB] from ``/proc/<pid>/status`` (nan when gone)."""
    try:
        with open(f"/proc/{pid}/status") as status:
            for line in status:
                if line.startswith(PAGE_KEY):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def _sampler(nodes: dict, interval: float, stop: threading.Event, emit) -> threading.Thread:
    """A thread calling ``emit(sample)`` at start, every ``interval`` seconds and once ``stop`` is set."""
    t0 = time.monotonic()

    def sample():
        record = {"t_s": time.monotonic() - t0, "rss_mb": rss_mb()}
        for name, node in nodes.items():
            record[f"{name}_misses"] = node.overruns
            record[f"{name}_cycles"] = node.ticks
        emit(record)

    def loop():
        sample()
        while not stop.wait(interval):
            sample()
        sample()

    thread = threading.Thread(target=loop, name="soak-sampler", daemon=True)
    thread.start()
    return thread


def _series(samples: list[dict]) -> dict:
    keys = sorted({k for s in samples for k in s})
    return {k: [s.get(k) for s in samples] for k in keys}


def _growth_mb_per_min(series: dict, key: str) -> float:
    t, rss = series.get("t_s") or [], series.get(key) or []
    if len(t) < 2 or rss[0] is None or rss[-1] is None:
        return float("nan")
    return (rss[-1] - rss[0]) / (t[-1] - t[0]) * 60.0


def soak_virtual(templates, duration: float, interval: float, progress=None) -> dict:
    """Both nodes in this process for ``duration`` [s], sampled every ``interval`` [s]."""
    from hydrahil.runtime.host import prepare_realtime, release_realtime
    from hydrahil.runtime.inprocess import run_pair

    plant, controller = templates.pair()
    samples, stop = [], threading.Event()

    def emit(sample):
        samples.append(sample)
        if progress:
            progress(sample)

    tuning = prepare_realtime()
    sampler = _sampler({"plant": plant, "controller": controller}, interval, stop, emit)
    try:
        plant_stats, controller_stats = run_pair(plant, controller, duration)
    finally:
        stop.set()
        sampler.join()
        release_realtime(tuning)
    p, c = plant_summary(plant, plant_stats), controller_summary(controller, controller_stats)
    series = _series(samples)
    return {"bus": "virtual", "duration_s": duration, "interval_s": interval, "series": series,
            "rss_growth_mb_per_min": _growth_mb_per_min(series, "rss_mb"),
            "plant_misses": p["overruns"] + p["skipped"], "plant_cycles": p["cycles"],
            "plant_deadlines": p["cycles"] + p["skipped"],
            "controller_misses": c["overruns"] + c["skipped"], "controller_cycles": c["cycles"],
            "plant_round_trip_us": p["plant_round_trip_us"], "lost_at_plant": p["lost"], "lost_at_controller": c["lost"]}


def soak_udp(netns: str, channel: str, duration: float, interval: float, progress=None) -> dict:
    """Controller and plant processes in ``netns`` for ``duration`` [s], sampled every ``interval`` [s]."""
    from bench.processes import Processes, last_json

    bus = ["-i", "udp_multicast", "-c", channel]
    samples = []
    with Processes(netns) as procs:
        controller = procs.start_controller(channel)
        plant = procs.start([sys.executable, "-m", "bench.soak", *bus, "--duration", str(duration),
                             "--interval", str(interval)])
        summary = None
        for line in plant.stdout:
            record = json.loads(line)
            if "summary" in record:
                summary = record["summary"]
                continue
            record["controller_rss_mb"] = rss_mb(controller.pid)
            samples.append(record)
            if progress:
                progress(record)
        plant.wait(timeout=30)
        if summary is None:
            raise RuntimeError(f"soak plant exited with {plant.returncode}: {plant.stderr.read()[-2000:]}")
        controller.send_signal(signal.SIGTERM)
        c = last_json(controller, "hydrahil controller", timeout=30)
    series = _series(samples)
    return {"bus": "udp_multicast", "duration_s": duration, "interval_s": interval, "series": series,
            "rss_growth_mb_per_min": _growth_mb_per_min(series, "rss_mb"),
            "controller_rss_growth_mb_per_min": _growth_mb_per_min(series, "controller_rss_mb"),
            "plant_misses": summary["overruns"] + summary["skipped"], "plant_cycles": summary["cycles"],
            "plant_deadlines": summary["cycles"] + summary["skipped"],
            "controller_misses": c["overruns"] + c["skipped"], "controller_cycles": c["cycles"],
            "plant_round_trip_us": summary["plant_round_trip_us"], "lost_at_plant": summary["lost"], "lost_at_controller": c["lost"]}


def main() -> int:
    """The plant side of :func:`soak_udp`: ``hydrahil plant`` defaults plus a sampler thread."""
    from hydrahil.commands.common import stop_on_signals
    from hydrahil.run_spec import BusSpec, RunSpec

    parser = argparse.ArgumentParser(description="plant node of the soak, sampled")
    parser.add_argument("-i", "--interface", default="udp_multicast")
    parser.add_argument("-c", "--channel", default="239.74.163.2")
    parser.add_argument("--duration", type=float, required=True)
    parser.add_argument("--interval", type=float, default=10.0)
    args = parser.parse_args()
    spec = RunSpec(timeout_cycles=200, record=False, duration_s=args.duration,  # as the plant CLI
                   bus=BusSpec(args.interface, args.channel))
    node = spec.plant_node()
    bus = spec.bus.open()

    def emit(sample):
        print(json.dumps(sample), flush=True)

    try:
        with stop_on_signals() as stop:
            host = spec.host.prepare()
            sampler_stop = threading.Event()
            sampler = _sampler({"plant": node}, args.interval, sampler_stop, emit)
            stats = spec.run_realtime(node, bus, stop)
            sampler_stop.set()
            sampler.join()
    finally:
        bus.shutdown()
    host.pop("previous")
    emit({"summary": {**plant_summary(node, stats), "host": host}})
    return 0


if __name__ == "__main__":
    sys.exit(main())
