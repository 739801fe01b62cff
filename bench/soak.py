"""Long run of the closed loop at 1 kHz, sampling resident memory and cumulative misses.

    python -m bench.soak [--minutes M] [--rt-priority N] [--interval S] [--json FILE]

``virtual``: both nodes in this process (:func:`~hydrahil.runtime.inprocess.run_pair`).
``udp_multicast``: ``hydrahil controller`` as a process and the plant in a child
process (``python -m bench.soak --plant``) built and run as ``hydrahil plant`` does, which
prints one JSON line per sample, then its summary. Nodes keep their CLI defaults
(no trace, collector frozen), so memory growth is what a deployment would see.

Run as a command (root, for the network namespace), it is the deadline soak: plant,
controller and a raw python-can echo pair (``bench/echo_peer.py`` answering
``bench.echo_client`` every 1 ms) as four processes together on one ``udp_multicast``
channel, for ``--minutes`` (default 10) under ``SCHED_FIFO`` at ``--rt-priority``
(default 10; every process through its own ``--rt-priority``, taken once it is set up, so
that no process's start-up runs at the priority of nodes already running) and then
again in default scheduling (``--rt-priority 0``: default scheduling only). Printed per
variant: the plant's tick lateness p50/p99/max [us], overruns (ticks started more than
half a period late), skipped ticks (whole periods lost), the controller's misses and the
echo's round trip p50/p99 [us] and lost frames (the echo shows whether the spin before
each deadline starves the other processes on a small host), and the floor the host sets:
the misses of a bare cyclic sleeper (:mod:`bench.cyclic_probe`, no bus, no work) at the
same policy in the same run, and the steal time the kernel accounted meanwhile [ms] (CPU
time the hypervisor gave to others: no priority inside a guest wins it back).
"""
from __future__ import annotations

import argparse
import json
import math
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from hydrahil.metrics.report import controller_summary, plant_summary
from hydrahil.metrics.streaming import duration_percentiles_us

PAGE_KEY = "VmRSS:"
DEFAULT_PRIORITY = 10  # SCHED_FIFO priority of the deadline soak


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


def soak_udp(netns: str, channel: str, duration: float, interval: float, progress=None,
             priority: int | None = None, echo: bool = False) -> dict:
    """Controller and plant processes in ``netns`` for ``duration`` [s], sampled every ``interval`` [s].

    ``priority``: ``SCHED_FIFO`` priority of every process (None: default scheduling);
    ``echo``: a raw echo pair on the same channel all the while (one frame every 1 ms), and a
    bare cyclic sleeper at the same policy (:mod:`bench.cyclic_probe`), the host's floor.
    """
    from bench.namespace import REPO
    from bench.processes import Processes, host_flags, last_json
    from bench.reaction import ECHO_ID

    bus = ["-i", "udp_multicast", "-c", channel]
    samples = []
    with Processes(netns) as procs:
        if echo:
            peer = procs.start([sys.executable, str(REPO / "bench" / "echo_peer.py"), *bus, "--id", hex(ECHO_ID),
                                "--duration", str(duration + 120), *host_flags(priority)])
            if peer.stdout.readline().strip() != "ready":
                raise RuntimeError(f"echo peer did not start: {peer.communicate(timeout=5)[1][-2000:]}")
        controller = procs.start_controller(channel, priority)
        if echo:
            client = procs.start([sys.executable, "-m", "bench.echo_client", *bus, "--id", hex(ECHO_ID),
                                  "--count", str(int(duration * 1000)), "--period-ms", "1", *host_flags(priority)])
        if echo:
            floor = procs.start([sys.executable, "-m", "bench.cyclic_probe", "--seconds", str(duration),
                                 *host_flags(priority)])
        plant = procs.start([sys.executable, "-m", "bench.soak", "--plant", *bus, "--duration", str(duration),
                             "--interval", str(interval), *host_flags(priority)])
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
        echo_figures = probe = None
        if echo:
            probe = last_json(floor, "cyclic probe", timeout=60)
            e = last_json(client, "echo client", timeout=60 + duration / 4)  # a lost frame costs 0.1 s
            echo_figures = {**percentiles_us_of(e["round_trips_s"]), "lost": e["lost"]}
            peer.send_signal(signal.SIGTERM)
            peer.communicate(timeout=10)
    series = _series(samples)
    return {"bus": "udp_multicast", "duration_s": duration, "interval_s": interval, "series": series,
            "fifo_priority": priority, "plant_host": summary.get("host"),
            "rss_growth_mb_per_min": _growth_mb_per_min(series, "rss_mb"),
            "controller_rss_growth_mb_per_min": _growth_mb_per_min(series, "controller_rss_mb"),
            "plant_misses": summary["overruns"] + summary["skipped"], "plant_cycles": summary["cycles"],
            "plant_deadlines": summary["cycles"] + summary["skipped"],
            "plant_overruns": summary["overruns"], "plant_skipped": summary["skipped"],
            "plant_tick_late_us": summary["tick_late_us"],
            "controller_misses": c["overruns"] + c["skipped"], "controller_cycles": c["cycles"],
            "controller_tick_late_p99_us": c["tick_late_p99_us"], "echo_round_trip_us": echo_figures,
            "host_floor": probe,
            "plant_round_trip_us": summary["plant_round_trip_us"], "lost_at_plant": summary["lost"],
            "lost_at_controller": c["lost"]}


def percentiles_us_of(samples_s) -> dict:
    """p50, p99 and max [us] of durations [s]."""
    figures = duration_percentiles_us(samples_s, points=(50, 99))
    return {"p50": figures["p50"], "p99": figures["p99"], "max": figures["max"]}


def deadline_line(label: str, f: dict) -> str:
    """One line of figures of a :func:`soak_udp` run with the echo."""
    late, e, floor = f["plant_tick_late_us"], f["echo_round_trip_us"] or {}, f.get("host_floor") or {}
    return (f"{label:<8} plant {f['plant_deadlines']} deadlines: tick late p50 {late['p50']:.1f} p99 {late['p99']:.1f} "
            f"max {late['max']:.0f} us, overruns {f['plant_overruns']}, skipped {f['plant_skipped']} | controller "
            f"misses {f['controller_misses']} of {f['controller_cycles']} | echo p50 {e.get('p50', math.nan):.1f} "
            f"p99 {e.get('p99', math.nan):.1f} us, lost {e.get('lost')} | bare sleeper misses "
            f"{floor.get('misses')} of {floor.get('deadlines')} (p99 {floor.get('late_p99_us', math.nan):.1f} us), "
            f"steal {floor.get('steal_ms', math.nan):.0f} ms | "
            f"RSS growth plant {f['rss_growth_mb_per_min']:.3f} controller "
            f"{f['controller_rss_growth_mb_per_min']:.3f} MiB/min")


def run_plant(args) -> int:
    """The plant side of :func:`soak_udp`: ``hydrahil plant`` defaults plus a sampler thread."""
    from hydrahil.commands.common import stop_on_signals
    from hydrahil.run_spec import BusSpec, HostSpec, RunSpec

    spec = RunSpec(timeout_cycles=200, record=False, duration_s=args.duration,  # as the plant CLI
                   bus=BusSpec(args.interface, args.channel), host=HostSpec(rt_priority=args.rt_priority))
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
    emit({"summary": {**plant_summary(node, stats), "tick_late_us": percentiles_us_of(stats.lateness),
                      "host": host}})
    return 0


MAX_MINUTES = 7 * 24 * 60.0  # the nodes' longest run (RunSpec's duration_s)


class Stopped(Exception):
    """SIGTERM reached the deadline soak: its processes are stopped and its namespace deleted."""


def _stopped(signum, frame):
    raise Stopped(f"stopped by signal {signal.Signals(signum).name}")


def _positive(text: str, limit: float = math.inf):
    """An argparse type: a finite float > 0 (and <= ``limit``)."""
    def parse(value: str) -> float:
        try:
            number = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {value!r}") from None
        if not (math.isfinite(number) and 0 < number <= limit):
            raise argparse.ArgumentTypeError(f"must be > 0{'' if math.isinf(limit) else f' and <= {limit:g}'}"
                                             f" {text}, got {value!r}")
        return number
    return parse


def _priority(value: str) -> int:
    try:
        number = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {value!r}") from None
    if not 0 <= number <= 99:
        raise argparse.ArgumentTypeError(f"must be 0 (default scheduling only) or 1..99, got {value!r}")
    return number


def _multicast(value: str) -> str:
    import ipaddress

    try:
        address = ipaddress.ip_address(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an IP address: {value!r} (e.g. 239.74.163.2)") from None
    if not address.is_multicast:
        raise argparse.ArgumentTypeError(f"not a multicast group: {value!r} (e.g. 239.74.163.2)")
    return value


def _json_target(path: Path) -> str | None:
    """Why ``path`` cannot be written, or None."""
    import os

    if path.is_dir():
        return f"{path} is a folder"
    folder = path.parent
    if not folder.is_dir():
        return f"folder {folder} does not exist"
    if not os.access(folder, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
        return f"{path} is not writable"
    return None


def parse_args(argv=None) -> argparse.Namespace:
    from bench.reaction import CHANNEL

    parser = argparse.ArgumentParser(prog="python -m bench.soak", description=(
        "Deadline soak (as root: runs in a private network namespace): hydrahil plant, hydrahil "
        "controller and a raw python-can echo pair (one frame every 1 ms) as four processes on one "
        "udp_multicast channel, beside a bare cyclic sleeper (bench.cyclic_probe, the host's floor), "
        "first under SCHED_FIFO, then in default scheduling. Prints one line per variant: plant tick "
        "lateness p50/p99/max, overruns (ticks more than half a period late), skipped ticks, "
        "controller misses, echo round trip p50/p99 and lost frames, the sleeper's misses and the host's "
        "steal time, and the resident memory growth of plant and controller."))
    parser.add_argument("--minutes", type=_positive("min", MAX_MINUTES), default=10.0, metavar="M",
                        help="length of each variant [min] (default: 10)")
    parser.add_argument("--rt-priority", type=_priority, default=None, metavar="N",
                        help=f"SCHED_FIFO priority of every process, 0: default scheduling only "
                             f"(default: {DEFAULT_PRIORITY})")
    parser.add_argument("--fifo-only", action="store_true", help="run the SCHED_FIFO variant only")
    parser.add_argument("--interval", type=_positive("s"), default=10.0, metavar="S",
                        help="memory sampling interval [s] (default: 10)")
    parser.add_argument("--json", type=Path, default=None, metavar="FILE",
                        help="also write the figures to FILE (after each variant)")
    parser.add_argument("-c", "--channel", type=_multicast, default=CHANNEL, metavar="GROUP",
                        help=f"udp_multicast group, inside the namespace (default: {CHANNEL})")
    # the plant child of soak_udp: python -m bench.soak --plant [-i IF] [-c GROUP] --duration S ...
    parser.add_argument("--plant", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("-i", "--interface", default="udp_multicast", help=argparse.SUPPRESS)
    parser.add_argument("--duration", type=_positive("s", MAX_MINUTES * 60.0), default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.plant:
        if args.duration is None:
            parser.error("--plant needs --duration")
        if args.rt_priority == 0:
            args.rt_priority = None
        return args
    if args.rt_priority is None:
        args.rt_priority = DEFAULT_PRIORITY
    if args.fifo_only and args.rt_priority == 0:
        parser.error("--fifo-only needs a SCHED_FIFO priority (--rt-priority 1..99)")
    if args.duration is not None or args.interface != "udp_multicast":
        parser.error("--duration and --interface belong to the plant child (--plant) only")
    if args.json is not None and (reason := _json_target(args.json)) is not None:
        parser.error(f"argument --json: {reason}")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.plant:
        return run_plant(args)  # FIFO only when given, as the plant CLI
    from bench.machine import fifo_permitted
    from bench.namespace import helpers, unavailable
    from bench.progress import note

    reason = unavailable()
    if reason is not None:
        print(f"error: no network namespace: {reason}", file=sys.stderr)
        return 1
    variants: dict[str, int | None] = {}
    if args.rt_priority > 0:
        fifo_ok, verdict = fifo_permitted(args.rt_priority)
        if fifo_ok:
            variants["fifo"] = args.rt_priority
        elif args.fifo_only:
            print(f"error: SCHED_FIFO not permitted: {verdict}", file=sys.stderr)
            return 1
        else:
            print(f"warning: SCHED_FIFO variant not run: {verdict}", file=sys.stderr)
    if not args.fifo_only:
        variants["default"] = None
    duration = args.minutes * 60.0
    results: dict = {}
    previous = signal.signal(signal.SIGTERM, _stopped)  # so that the with blocks clean up
    try:
        with helpers().network_namespace("soak") as netns:
            for label, priority in variants.items():
                note(f"soak {label}: plant, controller and echo for {args.minutes:g} min")
                results[label] = f = soak_udp(netns, args.channel, duration, args.interval, priority=priority,
                                              echo=True)
                print(deadline_line(label, f), flush=True)
                if args.json is not None:
                    args.json.write_text(json.dumps(results, indent=1, default=str))
    except (Stopped, KeyboardInterrupt) as exc:
        print(f"error: {str(exc) or 'interrupted'}; soak processes stopped, namespace deleted", file=sys.stderr)
        return 130
    except (RuntimeError, OSError, subprocess.SubprocessError) as exc:
        print(f"error: soak failed: {exc}", file=sys.stderr)
        return 1
    finally:
        signal.signal(signal.SIGTERM, previous)
    return 0


if __name__ == "__main__":
    sys.exit(main())
