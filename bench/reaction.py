"""Controller reaction timed off the bus, against a raw python-can echo pair timed the same way.

    python -m bench.reaction [--bus udp_multicast|virtual|both] [--seconds S] [--runs N] [--no-rates]

A sniffer (:mod:`bench.sniffer`, its own process on ``udp_multicast``; a third bus on
the in-process ``virtual`` channel) stamps every frame as the bus delivers it. The
controller's reaction is the time from the last frame of a complete sensor set to the
command frame that follows it; the echo's is the time from a frame of
``bench/echo_peer.py``'s ID to its answer, the peer being a python-can program that only
receives and sends. Both are measured by the same sniffer in the same run, the echo
first (one frame every 1 ms, like a sensor set), then ``hydrahil controller`` and
``hydrahil plant``. Printed: medians and p99 of both, their ratios, the per-cycle cost of
each controller stage (:mod:`bench.stages`), and the controller at 2 kHz and 5 kHz
(misses and reaction, default scheduling and SCHED_FIFO where permitted).
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import tempfile
import time
from pathlib import Path

from bench.namespace import REPO, helpers
from bench.processes import HYDRAHIL, PATIENT_CYCLES, STARTUP_S, Processes, host_flags, last_json
from bench.progress import note
from hydrahil.bus.transport import open_bus
from hydrahil.drives import get_drive
from hydrahil.metrics.latency import echo_round_trips, echoing, percentiles_us
from hydrahil.nodes.factory import load_matrix

ECHO_ID = 0x7F0        # the echo paced at 1 ms
HOT_ECHO_ID = 0x7E0    # the echo sent back to back
CHANNEL = "239.74.163.2"
MODEL = "valve-cylinder"
RATES_HZ = (2000, 5000)
POINTS = (50, 99)


def message_ids(model: str = MODEL) -> tuple[frozenset, frozenset]:
    """Frame IDs of the drive's sensor messages and of its command messages."""
    drive = get_drive(model)
    codec = load_matrix(drive)
    return (frozenset(codec.by_name[n].frame_id for n in drive.sensor_messages),
            frozenset(codec.by_name[n].frame_id for n in drive.command_messages))


def controller_reactions(times, ids, sensor_ids: frozenset, command_ids: frozenset) -> list[float]:
    """Reaction times [s]: last frame of a complete sensor set -> the next command frame.

    A set is complete once a frame of every sensor ID arrived since the last command
    that answered one; commands with no complete set before them (zero commands, a
    cycle-triggered controller between sets) are not reactions.
    """
    out: list[float] = []
    seen: set[int] = set()
    complete_at = None
    for t, frame_id in zip(times, ids, strict=False):
        if frame_id in sensor_ids:
            seen.add(frame_id)
            if len(seen) == len(sensor_ids):
                complete_at = t
        elif frame_id in command_ids and complete_at is not None:
            out.append(t - complete_at)
            complete_at = None
            seen.clear()
    return out


def echo_reactions(times, ids, echo_id: int = ECHO_ID) -> list[float]:
    """Times [s] from each frame ``echo_id`` to the next answer ``echo_id + 1``."""
    out: list[float] = []
    asked = None
    for t, frame_id in zip(times, ids, strict=False):
        if frame_id == echo_id:
            asked = t
        elif frame_id == echo_id + 1 and asked is not None:
            out.append(t - asked)
            asked = None
    return out


def compare(reaction_s: list[float], echo_s: list[float], hot_echo_s: list[float]) -> dict:
    """Percentiles [us] of the reaction and both echoes, and the ratios reaction / echo at p50 and p99.

    ``echo``: one frame every 1 ms (the peer waits idle between frames, as the
    controller does between sensor sets); ``hot_echo``: back to back.
    """
    reaction = percentiles_us(reaction_s, POINTS)
    figures: dict = {"reaction_us": reaction}
    for name, samples in (("echo", echo_s), ("hot_echo", hot_echo_s)):
        echo = figures[f"{name}_us"] = percentiles_us(samples, POINTS)
        for p in ("p50", "p99"):
            figures[f"ratio_{name}_{p}"] = reaction[p] / echo[p] if reaction["n"] and echo["n"] else float("nan")
    return figures


class Sniffer:
    """The sniffer process in ``procs``; :meth:`frames` stops it and returns ``(times, ids)``."""

    def __init__(self, procs: Processes, channel: str):
        self.out = Path(tempfile.mkstemp(prefix="hydrahil-sniff-", suffix=".json")[1])
        self.proc = procs.start([sys.executable, "-m", "bench.sniffer", "-c", channel, "--out", str(self.out)])
        if self.proc.stdout.readline().strip() != "ready":
            raise RuntimeError(f"sniffer did not start: {self.proc.communicate(timeout=5)[1][-2000:]}")

    def frames(self) -> tuple[list[float], list[int]]:
        self.proc.send_signal(signal.SIGTERM)
        self.proc.communicate(timeout=30)
        data = json.loads(self.out.read_text())
        self.out.unlink()
        return data["t"], data["id"]


def _udp_echo(procs: Processes, channel: str, count: int, priority: int | None, frame_id: int,
              paced: bool) -> None:
    bus = ["-i", "udp_multicast", "-c", channel]
    peer = procs.start([sys.executable, str(REPO / "bench" / "echo_peer.py"), *bus, "--id", hex(frame_id),
                        *host_flags(priority)])
    if peer.stdout.readline().strip() != "ready":
        raise RuntimeError(f"echo peer did not start: {peer.communicate(timeout=5)[1][-2000:]}")
    client = procs.start([sys.executable, "-m", "bench.echo_client", *bus, "--id", hex(frame_id),
                          "--count", str(count), *(["--period-ms", "1"] if paced else []), *host_flags(priority)])
    last_json(client, "echo client", timeout=60 + count * 0.01)
    peer.send_signal(signal.SIGTERM)
    peer.communicate(timeout=10)


def run_udp(netns: str, duration: float, echo_count: int, priority: int | None = None,
            channel: str = CHANNEL) -> dict:
    """Echo pair, then ``hydrahil controller`` and ``hydrahil plant``, all timed by one sniffer process."""
    sensor_ids, command_ids = message_ids()
    bus = ["-i", "udp_multicast", "-c", channel]
    with Processes(netns) as procs:
        sniffer = Sniffer(procs, channel)
        _udp_echo(procs, channel, echo_count, priority, ECHO_ID, paced=True)
        _udp_echo(procs, channel, echo_count, priority, HOT_ECHO_ID, paced=False)
        controller = procs.start_controller(channel, priority)
        plant = procs.start([*HYDRAHIL, "plant", *bus, "--json", "--duration", str(duration),
                             "--timeout-cycles", str(PATIENT_CYCLES), *host_flags(priority)])
        p = last_json(plant, "hydrahil plant", timeout=duration + STARTUP_S)
        controller.send_signal(signal.SIGTERM)
        c = last_json(controller, "hydrahil controller", timeout=30)
        times, ids = sniffer.frames()
    figures = compare(controller_reactions(times, ids, sensor_ids, command_ids), echo_reactions(times, ids),
                      echo_reactions(times, ids, HOT_ECHO_ID))
    figures["controller_reaction_us_own_clock"] = c.get("controller_reaction_us")
    figures["plant_round_trip_us"] = p.get("plant_round_trip_us")
    figures["controller_misses"] = c["overruns"] + c["skipped"]
    figures["plant_misses"] = p["overruns"] + p["skipped"]
    return figures


def run_rate(netns: str, rate_hz: int, duration: float, priority: int | None = None, channel: str = CHANNEL) -> dict:
    """The controller at ``rate_hz`` (trigger ``cycle``) against ``hydrahil plant``: misses and reaction."""
    sensor_ids, command_ids = message_ids()
    bus = ["-i", "udp_multicast", "-c", channel]
    with Processes(netns) as procs:
        sniffer = Sniffer(procs, channel)
        controller = procs.start([sys.executable, "-m", "bench.controller_at", *bus, "--cycle-us", f"{1e6 / rate_hz:g}",
                                  *host_flags(priority)])
        status_id = load_matrix(get_drive(MODEL)).by_name[get_drive(MODEL).controller_status].frame_id
        if not helpers().wait_for_frame(netns, status_id, timeout=STARTUP_S, channel=channel):
            raise RuntimeError(f"no frame of the {rate_hz} Hz controller after {STARTUP_S} s")
        plant = procs.start([*HYDRAHIL, "plant", *bus, "--json", "--duration", str(duration),
                             "--timeout-cycles", str(PATIENT_CYCLES), *host_flags(priority)])
        p = last_json(plant, "hydrahil plant", timeout=duration + STARTUP_S)
        controller.send_signal(signal.SIGTERM)
        c = last_json(controller, "bench controller", timeout=30)
        times, ids = sniffer.frames()
    reaction = percentiles_us(controller_reactions(times, ids, sensor_ids, command_ids), POINTS)
    return {"rate_hz": rate_hz, "cycles": c["cycles"], "misses": c["overruns"] + c["skipped"],
            "overruns": c["overruns"], "skipped": c["skipped"], "tick_late_p99_us": c["tick_late_p99_us"],
            "reaction_us": reaction, "plant_misses": p["overruns"] + p["skipped"],
            "fifo": (c.get("host") or {}).get("fifo")}


def run_virtual(templates, duration: float, echo_count: int) -> dict:
    """Echo pair and both nodes on one in-process ``virtual`` channel, with a third bus as sniffer.

    The virtual bus stamps each frame when it is sent (``time.time()``), so the sniffer
    reads the times the bus gave them, not the nodes'.
    """
    from array import array

    from bench.sniffer import drain
    from hydrahil.runtime.inprocess import run_pair

    sensor_ids, command_ids = message_ids()
    channel = f"bench-reaction-{time.monotonic_ns()}"
    sniffer = open_bus("virtual", channel)
    times, ids, first = array("d"), array("l"), array("B")
    try:
        buses = [open_bus("virtual", channel) for _ in range(2)]
        try:
            echo_round_trips(*buses, count=echo_count, frame_id=HOT_ECHO_ID)
            paced_echo(*buses, count=echo_count, frame_id=ECHO_ID)
        finally:
            for b in buses:
                b.shutdown()
        drain(sniffer, times, ids, first, timeout=0)
        echo, hot_echo = echo_reactions(times, ids), echo_reactions(times, ids, HOT_ECHO_ID)
        times, ids = array("d"), array("l")
        plant, controller = templates.pair()
        run_pair(plant, controller, duration, channel=channel)
        drain(sniffer, times, ids, first, timeout=0)
    finally:
        sniffer.shutdown()
    return compare(controller_reactions(times, ids, sensor_ids, command_ids), echo, hot_echo)


def paced_echo(bus_a, bus_b, count: int, frame_id: int, period_s: float = 1e-3) -> None:
    """``count`` frames on ``bus_a``, one every ``period_s``, answered by a thread on ``bus_b``."""
    from bench.echo_client import paced_round_trips

    with echoing(bus_b, frame_id):
        paced_round_trips(bus_a, count, frame_id, period_s)


def _line(label: str, f: dict) -> str:
    r, e, h = f["reaction_us"], f["echo_us"], f["hot_echo_us"]
    return (f"{label:<28} reaction p50 {r['p50']:6.1f} p99 {r['p99']:6.1f} us (n {r['n']}) | "
            f"echo 1 ms p50 {e['p50']:5.1f} p99 {e['p99']:6.1f}: ratio {f['ratio_echo_p50']:.2f} "
            f"{f['ratio_echo_p99']:.2f} | echo back-to-back p50 {h['p50']:5.1f} p99 {h['p99']:6.1f}: "
            f"ratio {f['ratio_hot_echo_p50']:.2f} {f['ratio_hot_echo_p99']:.2f}")


def _rate_line(rate: int, label: str, f: dict) -> str:
    """One line of the controller at ``rate`` [Hz] in variant ``label``.

    ``misses`` are overrun deadlines plus skipped ones; a skipped deadline runs no cycle, so
    the misses can outnumber the cycles run.
    """
    return (f"controller {rate} Hz {label:<8} cycles {f['cycles']} misses {f['misses']} "
            f"(plant {f['plant_misses']})  tick late p99 {f['tick_late_p99_us']:.0f} us  "
            f"reaction p50 {f['reaction_us']['p50']:.1f} p99 {f['reaction_us']['p99']:.1f} us")


def main(argv=None) -> int:
    from bench.machine import fifo_permitted
    from bench.namespace import unavailable
    from bench.nodes import NodeTemplates
    from bench.stages import format_stages, stage_costs

    parser = argparse.ArgumentParser(prog="python -m bench.reaction", description=__doc__.splitlines()[0])
    parser.add_argument("--bus", choices=("udp_multicast", "virtual", "both"), default="both")
    parser.add_argument("--seconds", type=float, default=5.0, help="plant run of each phase [s] (default: 5)")
    parser.add_argument("--runs", type=int, default=1, help="repetitions of each phase (default: 1)")
    parser.add_argument("--rt-priority", type=int, default=10, help="SCHED_FIFO priority, 0: none (default: 10)")
    parser.add_argument("--no-rates", dest="rates", action="store_false", help="skip the 2 kHz and 5 kHz phases")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures to this file")
    args = parser.parse_args(argv)
    echo_count = int(1000 * args.seconds)
    results: dict = {"stages": stage_costs()}
    print(format_stages(results["stages"]), flush=True)
    fifo_ok, verdict = fifo_permitted(args.rt_priority)
    variants = {"default": None, **({"fifo": args.rt_priority} if fifo_ok else {})}
    if not fifo_ok:
        note(f"SCHED_FIFO variant not run: {verdict}")
    if args.bus in ("virtual", "both"):
        templates = NodeTemplates()
        for run in range(args.runs):
            note(f"virtual run {run + 1}: echo, then the nodes for {args.seconds:g} s")
            f = run_virtual(templates, args.seconds, echo_count)
            results.setdefault("virtual", []).append(f)
            print(_line(f"virtual, run {run + 1}", f), flush=True)
    if args.bus in ("udp_multicast", "both"):
        reason = unavailable()
        if reason is not None:
            note(f"udp_multicast skipped: {reason}")
        else:
            with helpers().network_namespace("bench") as netns:
                for run in range(args.runs):
                    for label, priority in variants.items():
                        note(f"udp_multicast run {run + 1}, {label}: echo, then the nodes for {args.seconds:g} s")
                        f = run_udp(netns, args.seconds, echo_count, priority)
                        results.setdefault(f"udp_{label}", []).append(f)
                        print(_line(f"udp_multicast {label}, run {run + 1}", f), flush=True)
                if args.rates:
                    for label, priority in variants.items():
                        for rate in RATES_HZ:
                            note(f"controller at {rate} Hz, {label}, {args.seconds:g} s")
                            f = run_rate(netns, rate, args.seconds, priority)
                            results.setdefault("rates", []).append({"variant": label, **f})
                            print(_rate_line(rate, label, f), flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
