"""``hydrahil controller``: a control law as a CAN node."""
from __future__ import annotations

import argparse

from hydrahil.commands import SUMMARIES, common
from hydrahil.metrics.report import controller_summary

DESCRIPTION = """Run a control law against any plant that speaks the model's DBC.
Decodes and E2E-checks the sensor messages, runs the law on every complete new set of
sensor frames (--trigger event) or on its own cycle (--trigger cycle), and sends the
command message. Sends a zero command and reports StaleSensors when sensor frames stop
or fail E2E for --stale-cycles sensor cycles; recovers by itself.
References: step:POS[@TIME], sine:AMP[:FREQ_HZ[:OFFSET]], multistep:P1,P2,...[@PERIOD],
smoothstep:P1,P2,...[@PERIOD[:RISE]] (metres or radians, seconds, hertz); a drive with
two tracked axes (arm2) takes one per axis, REF1|REF2.
With --device cia408 (valve-cylinder) or cia402 (pump-cylinder) it is a CANopen master
instead: it resets and configures the devices at --node-id and --encoder-node-id over
SDO (PDO mapping, heartbeat producer and consumer, modes), starts them (NMT), sends SYNC
at the law's cycle, walks the device state machine to its enabled state through the
control word, sends the commands by RPDO and reads the signals from the TPDOs; a missed
heartbeat or an EMCY disables the device and is reported under 'reactions'. A real valve's
or drive's own EDS or DCF (--eds, --encoder-eds) is checked before any frame for the objects
the master and the law use, and its 0x1000 and 0x1018 against the device's. A device with
only node guarding (0x100C/0x100D) is guarded instead (--error-control). The devices have
--boot-timeout seconds to send their boot-up after the reset; every phase after NMT start (all OPERATIONAL, a first complete set of TPDOs, enabled) has --phase-timeout
seconds; missing one, or a run in which the law never ran, is an error (exit 1)."""


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("controller", help=SUMMARIES["controller"], description=DESCRIPTION)
    common.add_bus_arguments(parser)
    common.add_model_arguments(parser, device=True)
    common.add_run_arguments(parser, None)
    common.add_law_arguments(parser)
    common.add_device_arguments(parser, "master")
    common.add_host_arguments(parser)
    common.add_quiet_argument(parser)
    group = parser.add_argument_group("a whole machine (--machine)")
    group.add_argument("--machine", default=None, metavar="PRESET", choices=("excavator", "tractor"),
                       help="be the machine controller of PRESET on a J1939 bus (dbc/iso11783_aux_valves.dbc, "
                            "address 0x27): joysticks (operator) or the cycle's positions (closed-loop) to the "
                            "valve sections' AVnnC; blocks a section whose DM1 lists a DTC, unlatches a timed-out "
                            "one, blocks a function whose POSnn goes stale; summary on exit")
    group.add_argument("--mode", choices=("closed-loop", "operator"), default="closed-loop",
                       help="with --machine: follow the positions (closed-loop, default) or the joysticks")
    group.add_argument("--profile", default=None, metavar="TOML",
                       help="with --machine: the cycle to follow ([start] positions, [cycle] key frames "
                            "[t, command %%] per function); default: the preset's own")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.machine is not None:
        return run_machine(args)
    spec = common.run_spec(args, record=False)  # tracking figures are kept running, no trace
    if spec.canopen:
        from hydrahil.commands import canopen_run
        return canopen_run.run_master(spec, args)
    node = spec.controller_node()
    stats, host = common.run_on_bus(spec, node, common.status_line(args, "controller", node, "sensors"))
    common.emit_summary({**controller_summary(node, stats), "host": host}, args.json, "controller")
    return 0


def run_machine(args: argparse.Namespace) -> int:
    """``--machine PRESET``: the machine controller on the bus of the bus flags; 1 with an ``error:``
    line when it never claimed its address or never heard what it follows."""
    import sys

    from hydrahil.machine.controller_run import machine_reference, run_machine_controller
    machine_reference(args.machine, args.mode, args.profile)   # a bad cycle file is one error before the bus opens
    with common.bus_spec(args).open() as bus, common.stop_on_signals() as stop:
        with common.host_tuning(args) as host:
            summary, error = run_machine_controller(args.machine, args.mode, bus, args.duration, args.profile, stop)
    summary["host"] = host
    common.emit_summary(summary, args.json, "controller --machine")
    if error is not None:
        print(f"error: {error}", file=sys.stderr)
        return 1
    return 0
