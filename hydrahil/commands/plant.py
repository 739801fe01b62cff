"""``hydrahil plant``: the plant emulator node on a python-can bus."""
from __future__ import annotations

import argparse
import sys
from contextlib import nullcontext
from typing import TYPE_CHECKING

from hydrahil.commands import SUMMARIES, common
from hydrahil.commands.fault_options import add_fault_arguments
from hydrahil.commands.stimulus_options import (
    add_control_argument,
    add_replay_arguments,
    add_stimulus_arguments,
    replay_node,
)
from hydrahil.errors import ConfigError
from hydrahil.metrics.report import device_summary, plant_summary, unprotected_messages
from hydrahil.plants.machine.presets import PRESETS as MACHINE_PRESETS
from hydrahil.run_spec import RANGES, RunSpec, frame_logger, spec_default
from hydrahil.stimulus import stimulus_summary

if TYPE_CHECKING:
    from hydrahil.restbus.build import RestBus

#: The bit rate the ISO 11783-7 matrix of ``--machine`` is laid out for [bit/s].
MACHINE_BITRATE = 250_000

DESCRIPTION = """Emulate a hydraulic drive on a CAN bus. Publishes the sensor messages of
the model's DBC at their GenMsgCycleTime on absolute deadlines, integrates the plant
between frames with the newest valid command held, checks E2E on every command, and
closes the spool (fail-safe, FaultCommandTimeout) when no valid command arrived for
--timeout-cycles command cycles. Stop with SIGINT/SIGTERM or --duration.
With --device cia408 the valve-cylinder runs as CANopen devices instead: a CiA 408
proportional valve at --node-id and a CiA 406 position encoder at --encoder-node-id, each
with boot-up, NMT, SDO server, heartbeat, SYNC and event-timer TPDOs, RPDOs and EMCY, for
any CANopen master (object dictionaries: the EDS files shipped in hydrahil/devices/eds);
--device cia402 does the same for the pump-cylinder's servo drive (CiA 402). With --eds
the device is the one a maker's EDS or DCF file describes (its objects, defaults, limits,
PDOs and identity; what the profile needs and the file lacks is one error)."""


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("plant", help=SUMMARIES["plant"], description=DESCRIPTION)
    common.add_bus_arguments(parser)
    common.add_model_arguments(parser, device=True)
    parser.add_argument("--machine", default=None, metavar="PRESET", choices=sorted(MACHINE_PRESETS),
                        help="emulate a whole machine instead: its hydraulics, one ISO 11783-7 valve section per "
                             "function, the pump controller and the sensors, each a J1939 device on the bus "
                             "(dbc/iso11783_aux_valves.dbc; 250 kbit/s), for an external machine controller; "
                             "--fault KIND:FUNCTION per section (stuck-spool, lost-command, leaking-compensator) "
                             f"or pump-at-limit; presets: {', '.join(sorted(MACHINE_PRESETS))}")
    common.add_fmu_arguments(parser)
    common.add_run_arguments(parser, None)
    parser.add_argument("--timeout-cycles", type=common.in_range("timeout_cycles"),
                        default=spec_default("timeout_cycles"), metavar="N",
                        help=f"command cycles without a valid command before fail-safe, "
                             f"{RANGES['timeout_cycles'].text()} (default: %(default)s)")
    parser.add_argument("--x0", type=float, default=spec_default("x0"), metavar="X",
                        help="initial position in the unit of the model's first tracked signal (m or rad), "
                             "within that signal's DBC range (default: %(default)g)")
    parser.add_argument("--param", action="append", metavar="NAME=VALUE",
                        help="override a plant parameter in SI units, e.g. --param m=13.4 --param tau_v=0.002")
    parser.add_argument("--spin-us", type=common.in_range("spin_s", 1e-6, "us"), default=None,
                        metavar="US", help=f"busy-wait this long before each deadline, "
                                           f"{RANGES['spin_s'].text(1e-6, 'us')} (default: {spec_default('spin_s') * 1e6:g})")
    common.add_rest_bus_arguments(parser)
    common.add_device_arguments(parser, "devices")
    parser.add_argument("--write-eds", default=None, metavar="DIR",
                        help="with --device: write the device's and its encoder's EDS files (as shipped) "
                             "into DIR for a CANopen master's configuration tool, and exit")
    common.add_host_arguments(parser)
    common.add_quiet_argument(parser)
    common.add_stream_arguments(parser)
    add_fault_arguments(parser)
    add_stimulus_arguments(parser)
    add_control_argument(parser)
    add_replay_arguments(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.machine is not None:
        return run_machine(args)
    spec = common.run_spec(args, record=False)
    if spec.stimulus is not None and spec.stimulus.reference is not None:
        print(f"warning: {spec.stimulus.path.name}: [reference] is the controller's; the plant runs none, "
              "so it is not used", file=sys.stderr)
    if args.write_eds is not None and not spec.canopen:
        raise ConfigError("--write-eds writes the EDS files of a CANopen device: give --device cia408 or cia402")
    for flag, given in (("--control", args.control), ("--replay", args.replay)):
        if given is not None and (spec.canopen or spec.topology is not None):
            raise ConfigError(f"{flag} acts beside a one-node plant; give no --device and a binding without [[device]]")
    if spec.canopen and args.stream:
        raise ConfigError("--stream streams the nodes of the native matrix: give no --device")
    if spec.canopen:
        from hydrahil.commands import canopen_run
        if args.write_eds is not None:
            return canopen_run.write_eds(spec, args.write_eds)
        return canopen_run.run_devices(spec, args)
    rest = spec.rest_bus_nodes()
    if spec.topology is not None:
        return run_devices(spec, args, rest)
    node = spec.plant_node()
    replay = replay_node(args, spec)
    faults = spec.fault_session(node)
    status = common.status_line(args, "plant", node, "commands")
    control = None
    if args.control is not None:
        from hydrahil.stimulus.control import ControlServer
        control = ControlServer(args.control, node)
    with control or nullcontext(), common.live_stream(args, {"plant": node, **common.rest_bus_members(rest)}):
        if rest is None and replay is None:
            stats, host = common.run_on_bus(spec, node, status)
        else:
            beside = {} if replay is None else {"replay": replay}
            by_node, host = common.run_beside_rest_bus(spec, {"plant": node, **beside}, rest, status)
            stats = by_node["plant"]
    summary = {**plant_summary(node, stats), "host": host, **stimulus_summary(node),
               **common.fmu_summary(getattr(node, "plant", None)),
               **(control.summary() if control is not None else {}), **(replay.summary() if replay else {})}
    if faults is not None:
        faults.finish(node.clock())
        summary.update(faults.summary())
    code = common.rest_bus_outcome(rest, summary)
    common.emit_summary(summary, args.json, "plant")
    return code or (1 if summary.get("fmu", {}).get("failed") else 0)


def run_devices(spec: RunSpec, args: argparse.Namespace, rest: RestBus | None = None) -> int:
    """Every device node of the binding's topology, each on its own bus, one thread each (and the
    rest bus ``rest``'s nodes beside them)."""
    from hydrahil.runtime.inprocess import run_nodes
    if spec.faults:
        raise ConfigError("faults act on a one-node plant; give a binding without [[device]]")
    nodes = spec.device_nodes()
    status = common.status_line(args, "plant", next(iter(nodes.values())), "commands")
    status.say(f"started, {len(nodes)} devices: {', '.join(nodes)}")
    with common.live_stream(args, {**nodes, **common.rest_bus_members(rest)}):
        if rest is not None:
            stats, host = common.run_beside_rest_bus(spec, nodes, rest, status)
        else:
            with spec.frame_logger(nodes) as logger, common.stop_on_signals() as stop, status:
                with spec.host.applied() as host:
                    stats = run_nodes(nodes, spec.duration_s, logger=logger, stop=stop, logged=next(iter(nodes)),
                                      open_one=spec.bus.open)
    valve, name = next(iter(nodes.values())), next(iter(nodes))
    summary = {**plant_summary(valve, stats[name]), "host": host, "devices": device_summary(nodes, stats),
               "unprotected_messages": unprotected_messages(*nodes.values()),   # every device's messages
               **stimulus_summary(valve)}
    code = common.rest_bus_outcome(rest, summary)
    common.emit_summary(summary, args.json, "plant")
    return code


def run_machine(args: argparse.Namespace) -> int:
    """``--machine PRESET``: the emulated machine alone on the bus of the bus flags; its summary on exit."""
    from hydrahil.machine.emulator import build_machine_emulator
    from hydrahil.machine.emulator_run import run_machine_emulator
    build_machine_emulator(args.machine, faults=args.fault)   # a bad fault is one error before the bus opens
    if args.log is not None and args.log.endswith(".mf4"):
        raise ConfigError("--machine records frames only: give --log a .log, .asc, .blf, .csv or .trc file")
    bus_spec = common.bus_spec(args)
    if bus_spec.bitrate is not None and bus_spec.bitrate != MACHINE_BITRATE:
        print(f"warning: the machine's matrix is laid out for {MACHINE_BITRATE} bit/s; the bus runs at "
              f"{bus_spec.bitrate} bit/s", file=sys.stderr)
    with bus_spec.open() as bus, common.stop_on_signals() as stop, frame_logger(args.log) as logger:
        with common.host_tuning(args) as host:
            summary = run_machine_emulator(args.machine, bus, args.duration, faults=args.fault, stop=stop,
                                           logger=logger)
    summary["host"] = host
    common.emit_summary(summary, args.json, "plant")
    failed = [name for name, device in summary["devices"].items() if device["claim"] != "claimed"]
    if failed:
        print(f"error: {', '.join(failed)} did not claim an address", file=sys.stderr)
        return 1
    return 0
