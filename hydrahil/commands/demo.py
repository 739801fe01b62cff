"""``hydrahil demo``: the whole loop in one process, no vcan and no root."""
from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from hydrahil.bus.busload import bus_load
from hydrahil.bus.j1939 import ClaimingNode
from hydrahil.bus.transport import open_bus
from hydrahil.commands import SUMMARIES, common
from hydrahil.commands.fault_options import add_fault_arguments
from hydrahil.commands.stimulus_options import add_replay_arguments, add_stimulus_arguments, replay_node
from hydrahil.errors import ConfigError
from hydrahil.lockstep_run import LockstepRun, build_lockstep
from hydrahil.metrics.latency import echo_round_trips, percentiles_us
from hydrahil.metrics.report import (
    controller_summary,
    device_summary,
    plant_summary,
    unbound_signals,
    unprotected_messages,
)
from hydrahil.nodes.controller_node import ControllerNode
from hydrahil.nodes.plant_node import PlantNode
from hydrahil.run_spec import CLOCKS, RANGES, LinkSpec, RunSpec, spec_default
from hydrahil.runtime.inprocess import run_nodes, run_pair
from hydrahil.runtime.realtime import TickStats
from hydrahil.stimulus import stimulus_summary

if TYPE_CHECKING:   # the plot's modules load when a plot is drawn
    from hydrahil.metrics.plots import PlottedControllerNode, PlottedPlantNode
    from hydrahil.restbus.build import RestBus
    from hydrahil.stimulus.replay import ReplayNode

DESCRIPTION = """Run plant emulator and controller as two nodes in one process and report
ITSE, overshoot, settling time, bus load and the plant's round trip (sensor frame sent
to command received, on the plant's clock). With
--clock realtime (default) the nodes run in real time on python-can's in-process
'virtual' bus, next to a raw python-can echo on the same bus as the latency floor.
With --clock virtual they run in lockstep on a modelled CAN link (bit rate, stuff bits,
arbitration, latency, jitter, drops, corruption; seeded), as fast as the CPU allows.
Writes a PNG of position, pressures and spool: the whole run beside a zoom on the transient.
With --device cia408 the valve-cylinder runs as a CiA 408 valve and a CiA 406 encoder
driven by hydrahil's CANopen master (--device cia402: the pump-cylinder's CiA 402 drive);
with --clock virtual the run is deterministic and its ITSE is printed beside that of the
native matrix and of the ideal sampled-data loop."""

BITRATE_FOR_LOAD = 1_000_000


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("demo", help=SUMMARIES["demo"],
                                   description=DESCRIPTION)
    common.add_model_arguments(parser, device=True)
    common.add_fmu_arguments(parser)
    common.add_run_arguments(parser, spec_default("duration_s"), traced=True)
    common.add_law_arguments(parser)
    parser.add_argument("--plot", type=common.output_file, default="hydrahil-demo.png", metavar="FILE",
                        help="PNG of the run (default: %(default)s; 'none' to skip)")
    parser.add_argument("--report", default=None, metavar="DIR",
                        help="also write DIR/index.html: the summary table, the plot (embedded PNG) and "
                             "the bus statistics of the run, one page a browser opens without network "
                             "(DIR/run.png beside it)")
    parser.add_argument("--param", action="append", metavar="NAME=VALUE", help="plant parameter override (SI)")
    parser.add_argument("--echo-count", type=common.in_range("echo_count"), default=spec_default("echo_count"),
                        metavar="N", help=f"round trips of the raw python-can echo baseline, "
                                          f"{RANGES['echo_count'].text()} (default: %(default)s)")
    parser.add_argument("--clock", choices=CLOCKS, default=spec_default("clock"),
                        help="wall clock on the virtual bus, or lockstep on a modelled link")
    add_link_arguments(parser)
    add_fault_arguments(parser)
    add_stimulus_arguments(parser)
    add_replay_arguments(parser)
    common.add_rest_bus_arguments(parser)
    common.add_device_arguments(parser, "both")
    common.add_stream_arguments(parser)
    add_machine_arguments(parser)
    parser.set_defaults(run=run)


def add_machine_arguments(parser: argparse.ArgumentParser) -> None:
    """``--machine PRESET``, ``--mode``, ``--lockstep``: the whole machine on one J1939 bus."""
    group = parser.add_argument_group("a whole machine (--machine)")
    group.add_argument("--machine", default=None, metavar="PRESET", choices=("excavator", "tractor"),
                       help="run the emulated machine (every valve section, pump, sensors), two joysticks with "
                            "the preset's cycle and the machine controller on a 250 kbit/s J1939 bus "
                            "(excavator or tractor); the summary gives per function the tracking error, the "
                            "time its section was flow limited and ITSE over CAN / ITSE of the ideal loop. "
                            "--fault then takes KIND:FUNCTION[@START_S[-END_S]] (stuck-spool, lost-command, "
                            "leaking-compensator) or pump-at-limit[@START_S[-END_S]]; --plot draws the cycle")
    group.add_argument("--mode", choices=("closed-loop", "operator"), default="closed-loop",
                       help="with --machine: the controller follows the cycle's positions (closed-loop, default) "
                            "or maps the joysticks to the sections (operator)")
    group.add_argument("--lockstep", action="store_true",
                       help="with --machine: lockstep on the modelled link (as --clock virtual)")


def add_link_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the modelled CAN link (lockstep runs)."""
    group = parser.add_argument_group("modelled link (--clock virtual)")
    group.add_argument("--seed", type=common.in_range("seed"), default=spec_default("seed", LinkSpec),
                       help=f"seed of jitter, drops and corruption, {RANGES['seed'].text()} (default: %(default)s)")
    group.add_argument("--link-bitrate", type=common.in_range("bitrate"), default=spec_default("bitrate", LinkSpec),
                       metavar="BIT/S",
                       help=f"bit rate of the modelled bus, {RANGES['bitrate'].text()} (default: %(default)s)")
    common.add_link_model_arguments(group)
    group.add_argument("--latency-from", default=None, metavar="LOG",
                       help="recording of a real-time run: its measured sensor-to-command latencies "
                            "delay the controller's frames on an otherwise ideal link, and the two "
                            "runs' ITSE are compared")


def run(args: argparse.Namespace) -> int:
    if args.machine is not None:
        return run_machine(args)
    if args.report is not None:
        check_report_folder(args.report)
    spec = common.run_spec(args)
    if args.stream and (spec.canopen or spec.clock == "virtual"):
        raise ConfigError("--stream shows a wall-clock run of the native matrix: give --clock realtime "
                          "and no --device")
    if spec.canopen:
        if args.replay is not None:
            raise ConfigError("--replay runs beside the native matrix; give no --device")
        from hydrahil.commands import canopen_run
        summary, plant, controller = canopen_run.run_demo(spec)
        return finish(summary, plant, controller, args)
    rest = spec.rest_bus_nodes()
    if rest is not None:
        print(f"demo: {rest.describe()}", file=sys.stderr)
    replay = replay_node(args, spec)
    if spec.clock == "virtual":
        summary, lockstep = run_virtual(spec, rest, replay)
        return finish(summary, lockstep.plant, lockstep.controller, args, rest)
    if spec.topology is not None and spec.faults:
        raise ConfigError("faults act on a one-node plant; give a binding without [[device]]")
    devices = spec.device_nodes()
    plant, controller = next(iter(devices.values())), spec.controller_node()
    with common.live_stream(args, {"controller": controller, **devices, **common.rest_bus_members(rest)}):
        summary = run_wall_clock(spec, plant, controller, devices, rest, replay)
    return finish(summary, plant, controller, args, rest)


def run_machine(args: argparse.Namespace) -> int:
    """``demo --machine``: the run, its summary, its figure; 1 with an ``error:`` line when it did not do its job."""
    from hydrahil.machine.demo_run import machine_demo_outcome, run_machine_demo

    lockstep = args.lockstep or args.clock == "virtual"
    duration = None if args.duration == spec_default("duration_s") else args.duration
    plot = None if args.plot.lower() == "none" else Path(args.plot)
    summary = run_machine_demo(args.machine, args.mode, lockstep, args.fault, args.seed, duration, plot)
    common.emit_summary(summary, args.json, "demo --machine")
    code, error = machine_demo_outcome(summary)
    if error is not None:
        print(f"error: {error}", file=sys.stderr)
    return code


def check_report_folder(text: str) -> None:
    """Refuse the folder of ``--report`` before any run when it is a file or cannot be made (its
    parent missing or not writable)."""
    path = Path(text).expanduser()
    if path.exists() and not path.is_dir():
        raise ConfigError(f"--report {text} is a file; give a folder for the report")
    if not path.exists() and not path.parent.is_dir():
        raise ConfigError(f"--report {text}: folder {path.parent} does not exist; create it or give another")
    if not os.access(path if path.exists() else path.parent, os.W_OK):
        raise ConfigError(f"--report {text} is not writable; give another folder")


def finish(summary: dict, plant: PlottedPlantNode, controller: PlottedControllerNode, args: argparse.Namespace,
           rest: RestBus | None = None) -> int:
    """Plot the run (unless ``--plot none``), write its page (``--report``) and print the summary;
    ``plant`` and ``controller`` are the nodes the plot reads (a plant node or a CANopen device's
    engine, a controller node or a master), ``rest`` the rest bus beside them (its frames per node
    in the summary)."""
    code = common.rest_bus_outcome(rest, summary)
    if args.plot.lower() != "none":
        from hydrahil.metrics.plots import plot_any_run
        plot_any_run(plant, controller, Path(args.plot))
        summary["plot"] = args.plot
    summary.update(common.fmu_summary(getattr(plant, "plant", None)))
    if args.report is not None:
        summary["report"] = str(write_run_report(Path(args.report), summary, plant, controller, args))
    common.emit_summary(summary, args.json, "demo")
    return code or (1 if summary.get("fmu", {}).get("failed") else 0)


def write_run_report(folder: Path, summary: dict, plant: PlottedPlantNode, controller: PlottedControllerNode,
                     args: argparse.Namespace) -> Path:
    """``folder/index.html`` of the run (:mod:`hydrahil.metrics.html_report`), its plot as
    ``folder/run.png`` beside it; the page's path."""
    from hydrahil.metrics.html_report import bus_statistics, write_report
    from hydrahil.metrics.plots import plot_any_run

    folder.mkdir(parents=True, exist_ok=True)
    png = plot_any_run(plant, controller, folder / "run.png").read_bytes()
    codec = getattr(plant, "codec", None)
    bitrate = (args.link_bitrate if args.clock == "virtual" else None) or BITRATE_FOR_LOAD
    bus = bus_statistics(codec, bitrate, {"plant": plant, "controller": controller}, summary) if codec else None
    title = f"hydrahil demo: {summary.get('model', '')} / {summary.get('law', '')} ({args.clock} clock)"
    return write_report(folder, title, summary, {"position, pressures and spool (whole run and transient)": png}, bus)


def run_virtual(spec: RunSpec, rest: RestBus | None = None, replay: ReplayNode | None = None) -> tuple[dict, LockstepRun]:
    """Lockstep run of ``spec``'s nodes on the modelled link (:func:`~hydrahil.lockstep_run.run_lockstep`,
    on the nodes: the summary reads their timing), the rest bus ``rest`` and the replay ``replay``
    beside them; the demo's summary and the run."""
    run_spec, timing, recorded = spec, None, None
    if spec.latency_from:
        run_spec, timing, recorded = recorded_timing(spec)
    lockstep = build_lockstep(run_spec)   # on the nodes: the summary reads their timing
    if rest is not None:
        from hydrahil.restbus.setup import run_nodes_of
        lockstep.beside = run_nodes_of(rest)
    if replay is not None:
        lockstep.beside["replay"] = replay
    common.load_kernels("demo")
    run = lockstep.run(timing=timing, progress=common.progress_callback())
    devices, link, duration = run.devices, run.link, spec.duration_s
    assert duration is not None, "RunSpec refuses a virtual clock without a duration"
    summary = demo_summary(run.plant, run.stats[next(iter(devices))], run.controller, run.stats["controller"], [],
                           duration, spec.link.bitrate or BITRATE_FOR_LOAD)
    if len(devices) > 1:
        summary["devices"] = device_summary(devices, run.stats)
    if recorded is not None:
        summary.update(recorded)
        summary["itse_lockstep_to_recorded"] = summary["itse"] / recorded["itse_recorded"]
    summary.update(bus=f"modelled {spec.link.bitrate} bit/s, seed {spec.link.seed}",
                   lockstep_realtime_factor=duration / run.wall_s,
                   bus_load_measured=link.busy_time_s / duration,
                   frames_dropped=link.dropped, frames_corrupted=link.corrupted, frames_refused=link.tx_overflow)
    if run.faults is not None:
        summary.update(run.faults.summary(link))
    summary.update(stimulus_summary(run.plant), **(replay.summary() if replay is not None else {}))
    return summary, run


def run_wall_clock(spec: RunSpec, plant: PlantNode | ClaimingNode, controller: ControllerNode | ClaimingNode,
                   devices: dict | None = None, rest: RestBus | None = None,
                   replay: ReplayNode | None = None) -> dict:
    """Real-time run of the nodes next to a raw python-can echo; the demo's summary.

    ``devices``: the drive's nodes by name (default: ``plant`` alone), ``plant`` the first;
    ``rest``: a rest bus whose nodes run beside them; ``replay``: a recording replayed beside them.
    """
    echo_channel = f"hydrahil-echo-{time.monotonic_ns()}"
    echo_buses = [open_bus("virtual", echo_channel) for _ in range(2)]
    try:
        echo = echo_round_trips(echo_buses[0], echo_buses[1], count=spec.echo_count)
    finally:
        for bus in echo_buses:
            bus.shutdown()
    faults = spec.fault_session(plant, controller)
    common.load_kernels("demo")
    traced = {"controller": controller, **(devices or {"plant": plant})}
    with spec.frame_logger(traced) as logger, common.stop_on_signals() as stop:
        if (devices is None or len(devices) == 1) and rest is None and replay is None:
            plant_stats, controller_stats = run_pair(plant, controller, spec.duration_s, logger=logger, stop=stop)
        else:
            from hydrahil.restbus.setup import run_nodes_of
            devices = devices or {"plant": plant}
            beside = {} if rest is None else run_nodes_of(rest, one_thread=True)
            beside.update({} if replay is None else {"replay": replay})
            stats = run_nodes({"controller": controller, **devices, **beside}, spec.duration_s, logger=logger,
                              stop=stop, logged=next(iter(devices)))
            plant_stats, controller_stats = stats[next(iter(devices))], stats["controller"]
    assert spec.duration_s is not None, "the demo's --duration always gives one"
    summary = demo_summary(plant, plant_stats, controller, controller_stats, echo, spec.duration_s)
    if devices is not None and len(devices) > 1:
        summary["devices"] = device_summary(devices, stats)
    if faults is not None:
        faults.finish(plant.clock())
        summary.update(faults.summary())
    summary.update(stimulus_summary(plant), **(replay.summary() if replay is not None else {}))
    return summary


def recorded_timing(spec: RunSpec) -> tuple[RunSpec, dict, dict]:
    """``spec`` on an ideal link, the controller's delays drawn from a recording's reaction times,
    and the recording's figures."""
    from hydrahil.commands.analyze import analyze
    from hydrahil.metrics.recording import controller_reactions, read_recording
    from hydrahil.runtime.lockstep import NodeTiming

    assert spec.latency_from is not None, "called for a run with --latency-from only"
    drive, codec = spec.drive, spec.codec
    reference = spec.reference or drive.default_reference
    recorded = analyze(spec.latency_from, drive, codec, reference if isinstance(reference, str) else reference.text)
    samples = controller_reactions(read_recording(spec.latency_from, codec), drive.sensor_messages,
                                   drive.command_messages)
    if samples.size == 0:
        raise ConfigError(f"{spec.latency_from}: no sensor-to-command pairs to take latencies from")
    timing = {"controller": NodeTiming(delay_samples_s=tuple(samples), seed=spec.link.seed)}
    reaction = percentiles_us(samples)
    figures = {"recorded_log": spec.latency_from, "itse_recorded": recorded["itse"],
               "recorded_controller_reaction_p50_us": reaction["p50"],
               "recorded_controller_reaction_p99_us": reaction["p99"]}
    return replace(spec, link=LinkSpec(bitrate=None, seed=spec.link.seed)), timing, figures


def bitrate_name(bitrate: float) -> str:
    """A bit rate [bit/s] as a summary key names it: ``1mbit``, ``250kbit``, ``83.3kbit``."""
    if bitrate >= 1e6 and bitrate % 1e6 == 0:
        return f"{bitrate / 1e6:g}mbit"
    return f"{bitrate / 1e3:.4g}kbit"


def fail_safe_before_law(plant: PlantNode | ClaimingNode, controller: ControllerNode | ClaimingNode) -> int:
    """Fail-safe entries of the plant before the controller's first law step (its reference's
    start): the start-up, when the controller still sends its zero command; a gap there is the
    host's start-up, not the loop's. Both nodes read one clock (one process)."""
    start = getattr(controller, "t_ref0", None)
    entered = getattr(plant, "fail_safe_at", [])
    return len(entered) if start is None else sum(t < start for t in entered)


def demo_summary(plant: PlantNode | ClaimingNode, plant_stats: TickStats, controller: ControllerNode | ClaimingNode,
                 controller_stats: TickStats, echo: list[float], duration: float,
                 bitrate: float = BITRATE_FOR_LOAD) -> dict:
    """The demo's flat summary: tracking, timing, bus load at ``bitrate`` [bit/s] (the modelled
    link's; 1 Mbit/s for the in-process bus, which has none), latency against the echo floor
    (the echo keys only where an echo ran: a real-time run)."""
    c = controller_summary(controller, controller_stats, horizon_s=duration)
    p = plant_summary(plant, plant_stats)
    round_trip = p["plant_round_trip_us"]
    _, worst_load = bus_load(plant.codec, bitrate)
    measured_bits = plant.bits_sent + controller.bits_sent
    rate = bitrate_name(bitrate)
    echo_figures = {}
    if echo:
        echo_stats = percentiles_us(echo)
        echo_figures = {"echo_p50_us": echo_stats["p50"], "echo_p99_us": echo_stats["p99"],
                        "plant_round_trip_to_echo_p50": round_trip["p50"] / echo_stats["p50"],
                        "plant_round_trip_to_echo_p99": round_trip["p99"] / echo_stats["p99"]}
    return {
        "model": p["model"], "law": c["law"], "reference": c["reference"], "trigger": c["trigger"],
        "bus": "virtual", "duration_s": duration,
        "itse": c["itse"], "mse_mm2": c["mse_mm2"], "overshoot_pct": c["overshoot_pct"],
        "settling_time_s": c["settling_time_s"], "final_error_m": c["final_error"],
        "max_error": c["max_error"], "rms_error": c["rms_error"], "bound_violations": c["bound_violations"],
        "plant_cycles": p["cycles"], "plant_overruns": p["overruns"] + p["skipped"],
        "controller_cycles": c["cycles"], "law_steps": c["law_steps"],
        "controller_overruns": c["overruns"] + c["skipped"],
        "rejected_at_plant": p["rejected_total"], "rejected_at_controller": c["rejected_total"],
        "lost_at_plant": p["lost"], "lost_at_controller": c["lost"],
        "fail_safe_entries": p["fail_safe_entries"],
        "fail_safe_entries_before_first_law_step": fail_safe_before_law(plant, controller),
        "stale_entries": c["stale_entries"],
        "pairing_age_spread_us": c["pairing_age_spread_us"], "stale_pairings": c["stale_pairings"],
        "pairings_held": c["pairings_held"], "pairings_forced": c["pairings_forced"],
        "steps_with_missed_frames": c["steps_with_missed_frames"],
        "plant_state": p["state"], "fault": p["fault"],
        f"bus_load_{rate}_worst_case": worst_load,
        f"bus_load_{rate}_measured": measured_bits / duration / bitrate,
        "plant_round_trip_p50_us": round_trip["p50"], "plant_round_trip_p99_us": round_trip["p99"],
        "plant_round_trip_max_us": round_trip["max"], **echo_figures,
        "sensor_saturations": p["sensor_saturations"], "command_saturations": c["command_saturations"],
        "commands_guarded_at_plant": p["commands_guarded"],
        "unprotected_messages": unprotected_messages(plant, controller), **unbound_signals(plant),
    }
