"""``hydrahil controller``: a control law as a CAN node."""
from __future__ import annotations

from hydrahil.bus.transport import add_bus_arguments, open_bus_from_namespace
from hydrahil.commands import common
from hydrahil.metrics.report import controller_summary
from hydrahil.nodes.controller_node import TRIGGERS
from hydrahil.nodes.factory import build_controller_node
from hydrahil.runtime.realtime import run_realtime

DESCRIPTION = """Run a control law against any plant that speaks the model's DBC.
Decodes and E2E-checks the sensor messages, runs the law on every complete new set of
sensor frames (--trigger event) or on its own cycle (--trigger cycle), and sends the
command message. Sends a zero command and reports StaleSensors when sensor frames stop
or fail E2E for --stale-cycles sensor cycles; recovers by itself.
References: step:POS[@TIME], sine:AMP[:FREQ_HZ[:OFFSET]], multistep:P1,P2,...[@PERIOD],
smoothstep:P1,P2,...[@PERIOD[:RISE]] (metres or radians, seconds, hertz); a drive with
two tracked axes (arm2) takes one per axis, REF1|REF2."""


def add_subparser(subparsers) -> None:
    parser = subparsers.add_parser("controller", help="run a controller node", description=DESCRIPTION)
    add_bus_arguments(parser)
    common.add_model_arguments(parser)
    common.add_run_arguments(parser, None)
    add_law_arguments(parser)
    common.add_host_arguments(parser)
    parser.set_defaults(run=run)


def add_law_arguments(parser) -> None:
    """``--law``, ``--reference``, ``--trigger``, ``--cycle-ms``, ``--stale-cycles``."""
    parser.add_argument("--law", default=None, help="control law (default: the model's, robust-pi)")
    parser.add_argument("--gains", default=None, choices=("eq35", "eq39"),
                        help="printed gain set of robust-pi-printed (default: eq39)")
    parser.add_argument("--reference", default=None,
                        help="reference, REF1|REF2 for one per axis (default: the model's, step:0.1)")
    parser.add_argument("--trigger", default="event", choices=TRIGGERS,
                        help="run the law on each new sensor set or on its own cycle (default: event)")
    parser.add_argument("--cycle-ms", type=common.positive_float, default=None, metavar="MS",
                        help="controller cycle (default: GenMsgCycleTime of the command message)")
    parser.add_argument("--stale-cycles", type=common.positive_int, default=3, metavar="N",
                        help="sensor cycles without valid data before the zero command (default: 3)")


def law_options(args) -> dict:
    """Keyword options of the chosen law from the flags."""
    return {"gains": args.gains} if args.gains else {}


def build_from_args(args):
    """The controller node described by the flags."""
    cycle = args.cycle_ms * 1e-3 if args.cycle_ms else None
    return build_controller_node(args.model, args.law, args.reference, args.dbc, cycle, args.trigger,
                                 args.stale_cycles, law_options(args))


def run(args) -> int:
    node = build_from_args(args)
    bus = open_bus_from_namespace(args)
    try:
        with common.frame_logger(args.log) as logger, common.stop_on_signals() as stop:
            host = common.prepare_host(args)
            stats = run_realtime(node, bus, args.duration, stop, spin_s=200e-6, logger=logger,
                                 progress=common.progress_callback())
    finally:
        bus.shutdown()
    common.emit_summary({**controller_summary(node, stats), "host": host}, args.json, "controller")
    return 0
