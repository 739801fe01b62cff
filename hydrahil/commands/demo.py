"""``hydrahil demo``: the whole loop in one process, no vcan and no root."""
from __future__ import annotations

import time
from pathlib import Path

from hydrahil.bus.busload import bus_load
from hydrahil.bus.transport import open_bus
from hydrahil.commands import common
from hydrahil.commands.fault_options import add_fault_arguments, attach_faults
from hydrahil.errors import ConfigError
from hydrahil.commands.controller import add_law_arguments, build_from_args
from hydrahil.metrics.latency import echo_round_trips, percentiles_us
from hydrahil.metrics.report import controller_summary, plant_summary
from hydrahil.nodes.factory import build_plant_node
from hydrahil.runtime.inprocess import run_pair

DESCRIPTION = """Run plant emulator and controller as two nodes in one process and report
ITSE, overshoot, settling time, bus load and the sensor-to-command latency. With
--clock realtime (default) the nodes run in real time on python-can's in-process
'virtual' bus, next to a raw python-can echo on the same bus as the latency floor.
With --clock virtual they run in lockstep on a modelled CAN link (bit rate, stuff bits,
arbitration, latency, jitter, drops, corruption; seeded), as fast as the CPU allows.
Writes a PNG of position, pressures and spool."""

BITRATE_FOR_LOAD = 1_000_000


def add_subparser(subparsers) -> None:
    parser = subparsers.add_parser("demo", help="closed loop on an in-process bus (no vcan, no root)",
                                   description=DESCRIPTION)
    common.add_model_arguments(parser)
    common.add_run_arguments(parser, 10.0)
    add_law_arguments(parser)
    parser.add_argument("--plot", default="hydrahil-demo.png", metavar="FILE",
                        help="PNG of the run (default: %(default)s; 'none' to skip)")
    parser.add_argument("--param", action="append", metavar="NAME=VALUE", help="plant parameter override (SI)")
    parser.add_argument("--echo-count", type=common.positive_int, default=1000, metavar="N",
                        help="round trips of the raw python-can echo baseline (default: 1000)")
    parser.add_argument("--clock", choices=("realtime", "virtual"), default="realtime",
                        help="wall clock on the virtual bus, or lockstep on a modelled link")
    add_link_arguments(parser)
    add_fault_arguments(parser)
    parser.set_defaults(run=run)


def add_link_arguments(parser) -> None:
    """Options of the modelled CAN link (lockstep runs)."""
    group = parser.add_argument_group("modelled link (--clock virtual)")
    group.add_argument("--seed", type=int, default=0, help="seed of jitter, drops and corruption (default: 0)")
    group.add_argument("--link-bitrate", type=int, default=1_000_000, metavar="BIT/S",
                       help="bit rate of the modelled bus, 125000..1000000 (default: %(default)s)")
    group.add_argument("--latency-us", type=float, default=0.0, metavar="US",
                       help="fixed delay from end of frame to arrival (default: 0)")
    group.add_argument("--jitter-us", type=float, default=0.0, metavar="US",
                       help="extra delay per frame, uniform in [0, US] (default: 0)")
    group.add_argument("--drop", type=float, default=0.0, metavar="P", help="frame drop probability")
    group.add_argument("--corrupt", type=float, default=0.0, metavar="P", help="frame corruption probability")
    group.add_argument("--latency-from", default=None, metavar="LOG",
                       help="recording of a real-time run: its measured sensor-to-command latencies "
                            "delay the controller's frames on an otherwise ideal link, and the two "
                            "runs' ITSE are compared")


def make_link(args):
    """The :class:`CanLink` described by :func:`add_link_arguments` flags."""
    from hydrahil.bus.link import CanLink
    return CanLink(args.link_bitrate, seed=args.seed, latency_s=args.latency_us * 1e-6,
                   jitter_s=args.jitter_us * 1e-6, drop=args.drop, corrupt=args.corrupt)


def run(args) -> int:
    controller = build_from_args(args)
    plant = build_plant_node(args.model, args.dbc, params=common.parse_params(args.param))
    if args.clock == "virtual":
        from hydrahil.runtime.lockstep import run_lockstep
        link, timing, recorded = make_link(args), {}, None
        if args.latency_from:
            link, timing, recorded = recorded_timing(args, plant.drive, plant.codec)
        faults = attach_faults(args, plant, controller, bitrate=link.bitrate, lockstep=True)
        with common.frame_logger(args.log) as logger:
            wall = time.perf_counter()
            if faults is None:
                stats = run_lockstep({"plant": plant, "controller": controller}, link, args.duration, timing=timing,
                                     logger=logger, progress=common.progress_callback())
            else:  # records the frames still in flight at the end too
                stats = faults.run_lockstep(link, args.duration, logger=logger, timing=timing,
                                            progress=common.progress_callback())
            wall = time.perf_counter() - wall
        summary = demo_summary(plant, stats["plant"], controller, stats["controller"], [], args.duration)
        if recorded is not None:
            summary.update(recorded_log=args.latency_from, itse_recorded=recorded["itse"],
                           recorded_latency_p50_us=recorded["controller_reaction_us"]["p50"],
                           recorded_latency_p99_us=recorded["controller_reaction_us"]["p99"],
                           itse_lockstep_to_recorded=summary["itse"] / recorded["itse"])
        summary.update(bus=f"modelled {args.link_bitrate} bit/s, seed {args.seed}",
                       lockstep_realtime_factor=args.duration / wall,
                       bus_load_measured=link.busy_time_s / args.duration,
                       frames_dropped=link.dropped, frames_corrupted=link.corrupted)
        if faults is not None:
            summary.update(faults.summary(link))
    else:
        echo_channel = f"hydrahil-echo-{time.monotonic_ns()}"
        echo_buses = [open_bus("virtual", echo_channel) for _ in range(2)]
        try:
            echo = echo_round_trips(*echo_buses, count=args.echo_count)
        finally:
            for bus in echo_buses:
                bus.shutdown()
        faults = attach_faults(args, plant, controller)
        with common.frame_logger(args.log) as logger, common.stop_on_signals() as stop:
            plant_stats, controller_stats = run_pair(plant, controller, args.duration, logger=logger, stop=stop)
        summary = demo_summary(plant, plant_stats, controller, controller_stats, echo, args.duration)
        if faults is not None:
            faults.finish(plant.clock())
            summary.update(faults.summary())
    if args.plot.lower() != "none":
        from hydrahil.metrics.trace_plot import plot_any_run
        plot_any_run(plant, controller, Path(args.plot))
        summary["plot"] = args.plot
    common.emit_summary(summary, args.json, "demo")
    return 0


def recorded_timing(args, drive, codec):
    """Ideal link, controller delays drawn from a recording's latencies, and its analysis."""
    from hydrahil.bus.link import CanLink
    from hydrahil.commands.analyze import analyze
    from hydrahil.metrics.recording import controller_reactions, read_recording
    from hydrahil.runtime.lockstep import NodeTiming

    recorded = analyze(args.latency_from, drive, codec, args.reference)
    samples = controller_reactions(read_recording(args.latency_from, codec), drive.sensor_messages,
                                   drive.command_messages)
    if samples.size == 0:
        raise ConfigError(f"{args.latency_from}: no sensor-to-command pairs to take latencies from")
    timing = {"controller": NodeTiming(delay_samples_s=tuple(samples), seed=args.seed)}
    return CanLink(None, seed=args.seed), timing, recorded


def demo_summary(plant, plant_stats, controller, controller_stats, echo, duration) -> dict:
    """The demo's flat summary: tracking, timing, bus load, latency against the echo floor."""
    c = controller_summary(controller, controller_stats, horizon_s=duration)
    p = plant_summary(plant, plant_stats)
    latency = p["latency_us"]
    echo_stats = percentiles_us(echo)
    _, worst_load = bus_load(plant.codec, BITRATE_FOR_LOAD)
    measured_bits = plant.bits_sent + controller.bits_sent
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
        "fail_safe_entries": p["fail_safe_entries"], "stale_entries": c["stale_entries"],
        "plant_state": p["state"], "fault": p["fault"],
        "bus_load_1mbit_worst_case": worst_load,
        "bus_load_1mbit_measured": measured_bits / duration / BITRATE_FOR_LOAD,
        "latency_p50_us": latency["p50"], "latency_p99_us": latency["p99"], "latency_max_us": latency["max"],
        "echo_p50_us": echo_stats["p50"], "echo_p99_us": echo_stats["p99"],
        "latency_to_echo_p50": latency["p50"] / echo_stats["p50"] if echo else None,
        "latency_to_echo_p99": latency["p99"] / echo_stats["p99"] if echo else None,
        "sensor_saturations": p["sensor_saturations"], "command_saturations": c["command_saturations"],
        "commands_guarded_at_plant": p["commands_guarded"],
    }
