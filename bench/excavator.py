"""``python -m bench.excavator [--seconds S] [--realtime S] [--whole [--runs N] [--rt-priority N]] [--json FILE]``:
where the lockstep time of the emulated excavator goes, and how late its ticks are on the wall clock.

The emulated machine (:func:`hydrahil.machine.emulator.build_machine_emulator`: hydraulics
at 1 ms, four valve sections, pump controller, four position sensors, pressure sensors)
runs in lockstep on a modelled 250 kbit/s link beside a scripted section commander (a
digging-like cycle of the four sections). Every node's ``on_tick`` and ``on_frame`` is
timed; what is left of the wall time is the driver and the link (arbitration, frame
timing, delivery). The parts are wall microseconds per simulated millisecond, one run (on a
loaded host they include the waits for a core); the total is also given in the process's
CPU time, and each part in proportion to it. The hydraulics' share is their integration wherever it runs: in lockstep the
hydraulics make their 1 ms ticks and integrate them when a device next reads the plant, from the ticks integrated
ahead in one compiled call (about 5 us of compiled arithmetic per tick: two RK4 substeps); the ticks per simulated
second of each part and the hydraulics' compiled calls are printed too.

With ``--realtime S`` the same pair runs on the wall clock over python-can ``virtual``
(each on its own thread, :func:`~hydrahil.runtime.realtime.run_realtime`): the emulator's
1 ms ticks' lateness (p50, p99, max) and overruns.

With ``--whole`` the whole machine (joysticks, machine controller) in lockstep, in real time
in one process, and as two processes (``plant --machine``, ``controller --machine``) on
``udp_multicast`` ``--runs`` times (default 3) under each policy, alternating, each beside a
raw echo pair measured just before and a bare cyclic sleeper running all the while: the
medians and the ratios of the machine's tick lateness p99 to theirs, under the default
policy and with every process under ``SCHED_FIFO`` at ``--rt-priority`` (default 10).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from bench.machine import machine_info
from hydrahil.bus.link import CanLink
from hydrahil.bus.transport import open_bus
from hydrahil.machine.emulator import build_machine_emulator
from hydrahil.machine.emulator_commander import SectionCommander
from hydrahil.metrics.latency import percentiles_us
from hydrahil.runtime.lockstep import drive_nodes
from hydrahil.runtime.realtime import run_realtime

#: (from [s], section, signed flow [%]) of one 4 s cycle: dig, lift and swing, dump, swing back.
CYCLE = ((0.0, 1, 80.0), (0.0, 2, 60.0), (0.0, 0, -20.0), (1.0, 0, 70.0), (1.0, 1, 0.0), (1.0, 2, 0.0),
         (1.0, 3, 50.0), (2.0, 0, 0.0), (2.0, 3, 0.0), (2.0, 2, -80.0), (2.0, 1, -60.0), (3.0, 3, -50.0),
         (3.0, 2, 0.0), (3.0, 1, 0.0), (3.0, 0, -40.0))
CYCLE_S = 4.0
START = {"boom": 0.6, "arm": 0.5, "bucket": 0.4}


def script(seconds: float) -> list[tuple[float, int, float]]:
    """The cycle repeated over ``seconds``, from 0.1 s on."""
    steps = []
    start = 0.1
    while start < seconds:
        steps += [(start + t, section, percent) for t, section, percent in CYCLE]
        start += CYCLE_S
    return steps


class Timed:
    """Adds the time spent in a node's ``on_tick`` and ``on_frame`` to ``spent[part]``.

    Time spent inside them in the hydraulics' integration (held ticks integrated, or taken from
    those integrated ahead, when a device reads the plant,
    :class:`~hydrahil.machine.emulator_hydraulics.HydraulicsNode`)
    goes to ``spent["hydraulics"]`` instead (:func:`time_integration`).
    """

    def __init__(self, node, part: str, spent: dict[str, float]):
        self.node, self.part, self.spent = node, part, spent
        node.on_tick = self._timed(node.on_tick)
        node.on_frame = self._timed(node.on_frame)

    def _timed(self, call: Callable) -> Callable:
        clock, spent, part = time.perf_counter, self.spent, self.part

        def timed(*args):
            nested = spent[NESTED]
            t0 = clock()
            call(*args)
            spent[part] += clock() - t0 - (spent[NESTED] - nested)
        return timed


#: Key of ``spent``: the integration time already counted inside the nodes' calls [s].
NESTED = "nested"


def time_integration(hydraulics, spent: dict[str, float]) -> None:
    """Add the time of ``hydraulics``' :meth:`~HydraulicsNode.integrate_held` calls (the held ticks,
    from those integrated ahead or anew) to ``spent["hydraulics"]``."""
    call, clock = hydraulics.integrate_held, time.perf_counter

    def timed():
        t0 = clock()
        call()
        elapsed = clock() - t0
        spent["hydraulics"] += elapsed
        spent[NESTED] += elapsed
    hydraulics.integrate_held = timed


def part_of(name: str) -> str:
    """The part a node of the emulator belongs to."""
    if name == "hydraulics":
        return "hydraulics"
    return "valves" if name.startswith("valve") else "sensors and pump"


def measure(seconds: float, seed: int = 0) -> dict:
    """One lockstep run of ``seconds`` simulated: microseconds per simulated ms per part, frames, real-time factor."""
    emulator = build_machine_emulator("excavator", seed=seed, positions=START)
    commander = SectionCommander(script(seconds), keep=False)
    spent = {"hydraulics": 0.0, "valves": 0.0, "sensors and pump": 0.0, "commander": 0.0, NESTED: 0.0}
    time_integration(emulator.hydraulics, spent)
    for name, node in emulator.nodes.items():
        Timed(node, part_of(name), spent)
    Timed(commander, "commander", spent)
    link = CanLink(250_000)
    t0, cpu0 = time.perf_counter(), time.process_time()
    stats = drive_nodes({**emulator.nodes, "controller": commander}, link, seconds)
    wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    per_ms = 1e6 / (seconds * 1e3)
    parts = {part: s * per_ms for part, s in spent.items() if part != NESTED}
    parts["driver and link"] = wall * per_ms - sum(parts.values())
    frames = sum(link.sent.values())
    ahead = emulator.hydraulics.ahead
    ticks_per_s: dict[str, float] = {}
    for name, stat in stats.items():
        part = "commander" if name == "controller" else part_of(name)
        ticks_per_s[part] = ticks_per_s.get(part, 0.0) + stat.ticks / seconds
    integration = {"ticks": emulator.hydraulics.ticks, "kernel_calls": ahead.calls if ahead else None,
                   "ticks_integrated": ahead.computed if ahead else None}
    return {"simulated_s": seconds, "wall_s": wall, "real_time_factor": seconds / wall, "cpu_s": cpu,
            "cpu_real_time_factor": seconds / cpu, "cpu_us_per_simulated_ms": cpu * per_ms,
            "us_per_simulated_ms": parts, "total_us_per_simulated_ms": wall * per_ms,
            "frames": frames, "frames_per_s": frames / seconds, "bus_busy": link.busy_time_s / seconds,
            "hydraulics_integration": integration, "ticks_per_s": ticks_per_s, "boom_position_m": emulator.plant.sensors()["BoomPosition"]}


def measure_untimed(seconds: float, seed: int = 0) -> dict:
    """The run of :func:`measure` without its per-part timers (which cost time of their own): wall and
    CPU microseconds per simulated ms, and the real-time factors."""
    emulator = build_machine_emulator("excavator", seed=seed, positions=START)
    commander = SectionCommander(script(seconds), keep=False)
    t0, cpu0 = time.perf_counter(), time.process_time()
    drive_nodes({**emulator.nodes, "controller": commander}, CanLink(250_000), seconds)
    wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    per_ms = 1e6 / (seconds * 1e3)
    return {"us_per_simulated_ms": wall * per_ms, "cpu_us_per_simulated_ms": cpu * per_ms,
            "real_time_factor": seconds / wall, "cpu_real_time_factor": seconds / cpu}


def measure_realtime(seconds: float, seed: int = 0) -> dict:
    """The emulator and the commander on the wall clock for ``seconds``: the emulator's tick lateness [us]."""
    emulator = build_machine_emulator("excavator", seed=seed, positions=START)
    commander = SectionCommander(script(seconds), keep=False)
    channel = f"bench-excavator-{os.getpid()}"
    buses = [open_bus("virtual", channel), open_bus("virtual", channel)]
    group = emulator.group()
    results: dict = {}
    threads = [threading.Thread(target=lambda: results.__setitem__("emulator", run_realtime(group, buses[0], seconds))),
               threading.Thread(target=lambda: results.__setitem__("commander", run_realtime(commander, buses[1],
                                                                                             seconds)))]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    for bus in buses:
        bus.shutdown()
    stats = results["emulator"]
    late = np.asarray(stats.lateness, dtype=float) * 1e6
    return {"seconds": seconds, "ticks": stats.ticks, "overruns": stats.overruns, "skipped": stats.skipped,
            "lateness_us": {"p50": float(np.percentile(late, 50)), "p99": float(np.percentile(late, 99)),
                            "max": float(late.max())},
            "claimed": all(d.claim.state == "claimed" for d in emulator.devices.values())}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.excavator", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated time [s] (default 10)")
    parser.add_argument("--realtime", type=float, default=0.0, metavar="S",
                        help="also run S seconds on the wall clock (python-can virtual) and report tick lateness")
    parser.add_argument("--json", type=Path, help="also write the figures to this file")
    parser.add_argument("--whole", action="store_true",
                        help="the whole machine instead: the closed-loop digging cycle with joysticks and the "
                             "machine controller in lockstep, then in real time beside a raw echo pair")
    parser.add_argument("--runs", type=int, default=3,
                        help="with --whole: runs of the two-process real-time part, reported with medians (default 3)")
    parser.add_argument("--rt-priority", type=int, default=RT_PRIORITY, metavar="N",
                        help="with --whole: SCHED_FIFO priority of every process in the two-process part's "
                             f"second pass (default {RT_PRIORITY}; the first runs under the default policy)")
    args = parser.parse_args(argv)
    if args.whole:
        if args.runs < 1:
            print("error: --runs must be >= 1", file=sys.stderr)
            return 2
        return main_whole(args.json, args.runs, args.rt_priority)
    if not args.seconds > 0:
        print("error: --seconds must be > 0", file=sys.stderr)
        return 2
    build_machine_emulator("excavator").plant.advance(1e-3)   # compiled kernels loaded before timing
    result = measure(args.seconds)
    print(f"excavator emulator, lockstep at 250 kbit/s: {result['simulated_s']:.1f} s simulated in "
          f"{result['wall_s']:.2f} s wall ({result['real_time_factor']:.1f}x real time), "
          f"{result['frames_per_s']:.0f} frames/s, bus busy {100 * result['bus_busy']:.1f} %")
    share = result["cpu_s"] / result["wall_s"]   # the parts' wall time in CPU time, in proportion
    for part, us in result["us_per_simulated_ms"].items():
        print(f"  {part:<18} {us:7.1f} us per simulated ms (~{us * share:.1f} us CPU)")
    print(f"  {'total':<18} {result['total_us_per_simulated_ms']:7.1f} us per simulated ms "
          f"(CPU {result['cpu_us_per_simulated_ms']:.1f} us: {result['cpu_real_time_factor']:.1f}x real time)")
    print("  ticks per simulated s: " + ", ".join(f"{part} {n:.0f}" for part, n in result["ticks_per_s"].items()))
    untimed = result["untimed"] = measure_untimed(args.seconds)
    print(f"  without the per-part timers: {untimed['us_per_simulated_ms']:.1f} us per simulated ms "
          f"(CPU {untimed['cpu_us_per_simulated_ms']:.1f} us: {untimed['cpu_real_time_factor']:.1f}x real time)")
    integration = result["hydraulics_integration"]
    if integration["kernel_calls"]:
        print(f"  hydraulics: {integration['ticks']} ticks of 1 ms (made by the node when read), "
              f"{integration['ticks_integrated']} integrated ahead in {integration['kernel_calls']} compiled calls "
              f"(the rest dropped at command changes)")
    figures = {"lockstep": result}
    if args.realtime > 0:
        live = figures["realtime"] = measure_realtime(args.realtime)
        late = live["lateness_us"]
        print(f"real time, python-can virtual, {live['seconds']:.1f} s: {live['ticks']} ticks of 1 ms, lateness "
              f"p50 {late['p50']:.0f} us, p99 {late['p99']:.0f} us, max {late['max']:.0f} us, "
              f"{live['overruns']} overruns, {live['skipped']} skipped")
    if args.json:
        args.json.write_text(json.dumps({**figures, "machine": machine_info()}, indent=2))
    return 0




def measure_whole_lockstep(seed: int = 0) -> dict:
    """The closed-loop digging cycle of the whole excavator (every device, two joysticks, the machine
    controller, the fault schedule's sampler) in lockstep on the modelled 250 kbit/s link: real-time
    factor, microseconds per simulated ms per part, one run."""
    from hydrahil.machine.demo import build_machine_demo, run_machine_lockstep

    demo = build_machine_demo("excavator", "closed-loop", seed=seed)
    spent = {"hydraulics": 0.0, "valves": 0.0, "sensors and pump": 0.0, "joysticks": 0.0, "controller": 0.0,
             "plant sampler": 0.0, NESTED: 0.0}
    time_integration(demo.emulator.hydraulics, spent)
    for name, node in demo.emulator.nodes.items():
        Timed(node, part_of(name), spent)
    for joystick in demo.joysticks.values():
        Timed(joystick, "joysticks", spent)
    Timed(demo.controller, "controller", spent)
    Timed(demo.schedule, "plant sampler", spent)
    run_machine_lockstep(demo, seed)
    per_ms = 1e6 / (demo.duration_s * 1e3)
    parts = {part: t * per_ms for part, t in spent.items() if part != NESTED}
    parts["driver and link"] = demo.wall_s * per_ms - sum(parts.values())
    assert demo.link is not None, "a lockstep run has its link"
    return {"simulated_s": demo.duration_s, "wall_s": demo.wall_s, "real_time_factor": demo.duration_s / demo.wall_s,
            "us_per_simulated_ms": parts, "frames": demo.record.frames,
            "bus_busy": demo.link.busy_time_s / demo.duration_s}


def measure_whole_realtime(echo_count: int = 2000) -> dict:
    """The same cycle in real time on python-can's in-process bus (the machine as one node at 1 ms
    ticks, joysticks and controller in threads of their own): the machine's tick lateness beside a raw
    python-can echo pair on the virtual bus, measured in the same process just before, and a bare
    cyclic sleeper (:mod:`bench.cyclic_probe`, a process of its own) running all the while [us]."""
    import subprocess

    from bench.namespace import REPO, child_env
    from bench.processes import last_json
    from hydrahil.bus.transport import open_bus
    from hydrahil.machine.demo import build_machine_demo, run_machine_realtime
    from hydrahil.metrics.latency import echo_round_trips

    channel = f"bench-excavator-echo-{time.monotonic_ns()}"
    buses = [open_bus("virtual", channel) for _ in range(2)]
    try:
        echo = echo_round_trips(buses[0], buses[1], count=echo_count)
    finally:
        for bus in buses:
            bus.shutdown()
    demo = build_machine_demo("excavator", "closed-loop")
    sleeper = subprocess.Popen([sys.executable, "-m", "bench.cyclic_probe", "--seconds", str(demo.duration_s)],
                               cwd=REPO, env=child_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        run_machine_realtime(demo)
        floor = last_json(sleeper, "cyclic probe", timeout=30)
    finally:
        if sleeper.poll() is None:
            sleeper.kill()
            sleeper.wait()
    machine = demo.stats["machine"]
    lateness = percentiles_us(np.asarray(machine.lateness))
    echo_us = percentiles_us(echo)
    sleeper_us = {"p50": floor["late_p50_us"], "p99": floor["late_p99_us"], "max": floor["late_max_us"]}
    return {"seconds": demo.duration_s, "machine_ticks": machine.ticks, "machine_overruns": machine.overruns,
            "machine_skipped": machine.skipped, "tick_lateness_us": lateness, "echo_round_trip_us": echo_us,
            "sleeper_lateness_us": sleeper_us, "lateness_p99_to_echo_p99": lateness["p99"] / echo_us["p99"],
            "lateness_p99_to_sleeper_p99": lateness["p99"] / sleeper_us["p99"]}


def measure_two_processes(seconds: float, echo_count: int = 2000, fifo_priority: int | None = None) -> dict:
    """``hydrahil plant --machine excavator`` and ``hydrahil controller --machine excavator`` as two
    processes on ``udp_multicast`` in a private network namespace, as an emulator and the ECU under test
    run: the machine's 1 ms tick lateness [us] beside a raw python-can echo between two processes of
    the same namespace, measured just before, and a bare cyclic sleeper (:mod:`bench.cyclic_probe`)
    at 1 ms running all the while. ``fifo_priority``: every process under ``SCHED_FIFO`` at it."""
    from bench.latency import udp_echo
    from bench.namespace import helpers, unavailable
    from bench.processes import HYDRAHIL, STARTUP_S, Processes, host_flags, last_json

    reason = unavailable()
    if reason:
        return {"skipped": reason}
    netns_helpers = helpers()
    channel = netns_helpers.CHANNEL
    bus = ["-i", "udp_multicast", "-c", channel]
    host = host_flags(fifo_priority)
    with netns_helpers.network_namespace("excavator") as netns:
        echo = percentiles_us(udp_echo(netns, channel, echo_count, fifo_priority))
        with Processes(netns) as procs:
            controller = procs.start([*HYDRAHIL, "controller", "--machine", "excavator", *bus, "--json", *host])
            plant = procs.start([*HYDRAHIL, "plant", "--machine", "excavator", *bus, "--json", "--quiet",
                                 "--duration", str(seconds), *host])
            sleeper = procs.start([sys.executable, "-m", "bench.cyclic_probe", "--seconds", str(seconds), *host])
            machine = last_json(plant, "hydrahil plant --machine", timeout=seconds + STARTUP_S)
            floor = last_json(sleeper, "cyclic probe", timeout=30)
            controller.send_signal(signal.SIGTERM)
            ecu = last_json(controller, "hydrahil controller --machine", timeout=30)
    timing = machine["timing"]
    late = timing["lateness_us"]
    sleeper_us = {"p50": floor["late_p50_us"], "p99": floor["late_p99_us"], "max": floor["late_max_us"]}
    return {"seconds": seconds, "fifo_priority": fifo_priority, "machine_ticks": timing["ticks"],
            "machine_overruns": timing["overruns"], "machine_skipped": timing["skipped"], "tick_lateness_us": late,
            "echo_round_trip_us": echo, "sleeper_lateness_us": sleeper_us, "sleeper_misses": floor["misses"],
            "steal_ms": floor["steal_ms"], "lateness_p99_to_echo_p99": late["p99"] / echo["p99"],
            "lateness_p99_to_sleeper_p99": late["p99"] / sleeper_us["p99"], "plant_fifo": machine["host"]["fifo"],
            "controller": ecu,
            "load_average": os.getloadavg()}


#: ``SCHED_FIFO`` priority of the second pass of ``--whole``'s two-process part.
RT_PRIORITY = 10
#: Figures of :func:`measure_two_processes` whose median over the runs :func:`two_process_medians` gives.
MEDIAN_FIGURES = {"lateness p50": ("tick_lateness_us", "p50"), "lateness p99": ("tick_lateness_us", "p99"),
                  "echo p99": ("echo_round_trip_us", "p99"), "sleeper p99": ("sleeper_lateness_us", "p99"),
                  "lateness p99 / echo p99": ("lateness_p99_to_echo_p99", None),
                  "lateness p99 / sleeper p99": ("lateness_p99_to_sleeper_p99", None)}


def two_process_medians(runs: list[dict]) -> dict:
    """The median of each of :data:`MEDIAN_FIGURES` over ``runs`` (those not skipped)."""
    done = [run for run in runs if "skipped" not in run]
    if not done:
        return {}
    return {name: float(np.median([run[key] if sub is None else run[key][sub] for run in done]))
            for name, (key, sub) in MEDIAN_FIGURES.items()}


def print_two_processes(runs: list[dict], medians: dict, seconds: float, fifo_priority: int | None) -> None:
    """One line per run and one of the medians."""
    policy = "default scheduling" if fifo_priority is None else f"SCHED_FIFO {fifo_priority}"
    refused = [run["plant_fifo"] for run in runs if fifo_priority is not None and run.get("plant_fifo") != "applied"]
    if refused:
        print(f"warning: SCHED_FIFO {fifo_priority} not applied to the plant ({refused[0]})", file=sys.stderr)
    for run in runs:
        if "skipped" in run:
            print(f"emulator and controller as two processes: skipped ({run['skipped']})")
            continue
        late, echo, floor = run["tick_lateness_us"], run["echo_round_trip_us"], run["sleeper_lateness_us"]
        print(f"plant --machine and controller --machine as two processes on udp_multicast, {seconds:g} s, "
              f"{policy}: tick lateness p50 {late['p50']:.0f} us, p99 {late['p99']:.0f} us, overruns "
              f"{run['machine_overruns']}, skipped {run['machine_skipped']} of {run['machine_ticks']}; raw echo "
              f"p99 {echo['p99']:.0f} us; bare sleeper p99 {floor['p99']:.0f} us; load "
              f"{run['load_average'][0]:.2f}")
    if medians:
        print(f"  median of {len(runs)} ({policy}): " + ", ".join(
            f"{name} {value:.2f}" if "/" in name else f"{name} {value:.0f} us" for name, value in medians.items()))


def main_whole(json_path: Path | None, runs: int = 3, fifo_priority: int = RT_PRIORITY,
               seconds: float = 15.0) -> int:
    """Print (and write) the whole machine's lockstep and real-time figures; the two-process run
    ``runs`` times under each policy, alternating (default scheduling, ``SCHED_FIFO`` at ``fifo_priority``)."""
    from hydrahil.machine.controller_reference import profile_reference

    profile_reference("excavator")   # the reference and the compiled kernels before any timing
    lockstep = measure_whole_lockstep()
    print(f"whole excavator, closed loop, lockstep at 250 kbit/s: {lockstep['simulated_s']:.1f} s simulated in "
          f"{lockstep['wall_s']:.2f} s wall ({lockstep['real_time_factor']:.1f}x real time), "
          f"bus busy {100 * lockstep['bus_busy']:.1f} %")
    for part, us in lockstep["us_per_simulated_ms"].items():
        print(f"  {part:<18} {us:7.1f} us per simulated ms")
    realtime = measure_whole_realtime()
    late, echo = realtime["tick_lateness_us"], realtime["echo_round_trip_us"]
    print(f"whole excavator in real time, 1 ms plant ticks: tick lateness p50 {late['p50']:.0f} us, "
          f"p99 {late['p99']:.0f} us, overruns {realtime['machine_overruns']}, skipped {realtime['machine_skipped']}; "
          f"raw echo p50 {echo['p50']:.0f} us, p99 {echo['p99']:.0f} us; bare sleeper p99 "
          f"{realtime['sleeper_lateness_us']['p99']:.0f} us")
    policies: dict[str, int | None] = {"default": None, "sched_fifo": fifo_priority}
    processes: dict[str, list[dict]] = {policy: [] for policy in policies}
    for _ in range(runs):
        for policy, priority in policies.items():
            processes[policy].append(measure_two_processes(seconds, fifo_priority=priority))
    medians = {policy: two_process_medians(done) for policy, done in processes.items()}
    for policy, priority in policies.items():
        print_two_processes(processes[policy], medians[policy], seconds, priority)
    if json_path:
        json_path.write_text(json.dumps({"whole_lockstep": lockstep, "whole_realtime": realtime,
                                         "two_processes": processes, "two_process_medians": medians,
                                         "machine": machine_info()}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
