"""Options and helpers shared by the subcommands."""
from __future__ import annotations

import argparse
import json
import math
import numbers
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

import can
import can.cli

from hydrahil.bus.node import TickedNode
from hydrahil.commands.stimulus_options import stimulus_fields
from hydrahil.drives import DRIVES
from hydrahil.errors import ConfigError
from hydrahil.nodes.controller_node import TRIGGERS
from hydrahil.run_spec import (  # noqa: F401 (re-exported)
    CANOPEN_MODELS,
    CANOPEN_NODE_IDS,
    DEVICES,
    LOG_SUFFIXES,
    RANGES,
    TRACE_TICKS_LIMIT,
    BusSpec,
    HostSpec,
    LinkSpec,
    RunSpec,
    frame_logger,
    spec_default,
)
from hydrahil.runtime.status_line import StatusLine, said_if_slow

if TYPE_CHECKING:
    from hydrahil.monitor.publisher import LiveStream
    from hydrahil.restbus.build import RestBus

_Number = TypeVar("_Number", int, float)


def _number(text: str, kind: Callable[[str], _Number]) -> _Number:
    try:
        return kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"not {'an integer' if kind is int else 'a number'}: {text!r}") from None


class RangeType:
    """argparse type: a number whose SI value (``scale`` x the given one) lies in ``RANGES[name]``.

    ``unit`` names the unit the option is given in (default: the range's SI unit);
    :attr:`text` is the range as an option's ``--help`` shows it.
    """

    def __init__(self, name: str, scale: float = 1.0, unit: str | None = None) -> None:
        self.__name__ = name  # argparse names the type in its messages
        self.bound, self.scale, self.unit = RANGES[name], scale, unit

    @property
    def text(self) -> str:
        """The range in the option's unit, e.g. ``"0.5..100 ms"``."""
        return self.bound.text(self.scale, self.unit)

    def __call__(self, text: str) -> float:
        value = _number(text, int if self.bound.integer and self.scale == 1.0 else float)
        if not self.bound.contains(value * self.scale):
            raise argparse.ArgumentTypeError(f"must be {self.text}, got {text}")
        return value


def in_range(name: str, scale: float = 1.0, unit: str | None = None) -> RangeType:
    """argparse type of ``RANGES[name]`` (:class:`RangeType`)."""
    return RangeType(name, scale, unit)


class RangeListType:
    """argparse type: a comma-separated list of numbers, each as :class:`RangeType`."""

    def __init__(self, name: str, scale: float = 1.0, unit: str | None = None) -> None:
        self.__name__ = f"{name} list"
        self.one = RangeType(name, scale, unit)

    @property
    def text(self) -> str:
        """The range of each item in the option's unit."""
        return self.one.text

    def __call__(self, text: str) -> tuple[float, ...]:
        items = [item for item in text.split(",") if item.strip()]
        if not items:
            raise argparse.ArgumentTypeError(f"not a comma-separated list of numbers: {text!r}")
        return tuple(self.one(item) for item in items)


def number_list(name: str, scale: float = 1.0, unit: str | None = None) -> RangeListType:
    """argparse type of a list of ``RANGES[name]`` numbers (:class:`RangeListType`)."""
    return RangeListType(name, scale, unit)


def output_file(text: str) -> str:
    """argparse type: a file to write (or ``none``), refused before any run when its folder is missing,
    not writable, or it is a folder itself."""
    if text.lower() == "none":
        return text
    path = Path(text).expanduser()
    folder = path.parent
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder; give a file name in it")
    if not folder.is_dir():
        raise argparse.ArgumentTypeError(f"folder {folder} of {text} does not exist; create it or give another")
    if not os.access(folder, os.W_OK):
        raise argparse.ArgumentTypeError(f"folder {folder} of {text} is not writable; give another")
    return text


def add_model_arguments(parser: argparse.ArgumentParser, device: bool = False) -> None:
    """``--model``, ``--dbc`` and ``--binding``; with ``device`` (a command that has
    ``--device``) the default model is the one the device implies."""
    parser.add_argument("--model", default=None if device else "valve-cylinder", choices=sorted(DRIVES),
                        help="emulated drive (default: valve-cylinder%s)" % (
                            "; with --device cia402: pump-cylinder" if device else ""))
    parser.add_argument("--dbc", default=None, metavar="FILE",
                        help="CAN matrix to use instead of the model's own DBC in dbc/")
    parser.add_argument("--binding", default=None, metavar="FILE.toml",
                        help="map the model's signals onto the messages of any DBC ([signals] "
                             "PistonPosition = \"MESSAGE.SIGNAL\"; units converted); the DBC is --dbc "
                             "or the one the file names (see 'hydrahil matrix check')")


def add_rest_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """``--rest-bus [DBC]`` and ``--rest-bus-fault``: the DBC's other messages sent beside the run."""
    parser.add_argument("--rest-bus", nargs="?", const="", default=None, metavar="DBC",
                        help="send every other message of the DBC (the binding's or the run's own; or DBC) from "
                             "one rest-bus node per sending node, at its GenMsgCycleTime and send type, start "
                             "values from GenSigStartValue (the binding's [rest_bus] table tunes it)")
    parser.add_argument("--rest-bus-fault", action="append", default=None, metavar="NODE:KIND:START:DURATION",
                        help="a frame fault on one rest-bus node, e.g. ENGINE:drop:2:1 silences ENGINE for 1 s "
                             "from 2 s (drop, delay, duplicate, bad-crc, wrong-dlc, bus-off)")


def add_stream_arguments(parser: argparse.ArgumentParser) -> None:
    """``--stream HOST:PORT`` (repeatable) and ``--stream-rate HZ``: the live view of the run."""
    parser.add_argument("--stream", action="append", default=None, metavar="HOST:PORT",
                        help="send every trace column and node counter as one JSON object per UDP datagram to "
                             "HOST:PORT (PlotJuggler's UDP server, protocol JSON, timestamp field 'timestamp'; "
                             "or 'hydrahil monitor'); repeat for more receivers")
    parser.add_argument("--stream-rate", type=in_range("stream_rate_hz"), default=None, metavar="HZ",
                        help=f"samples per second and node of --stream, {RANGES['stream_rate_hz'].text()} "
                             "(default: 50)")


def rest_bus_members(rest: RestBus | None) -> dict:
    """The rest bus's nodes by their run names (none without a rest bus), for the live stream."""
    if rest is None:
        return {}
    from hydrahil.restbus.setup import run_nodes_of
    return run_nodes_of(rest)


@contextmanager
def live_stream(args: argparse.Namespace, nodes: dict) -> Iterator[LiveStream | None]:
    """A ``with`` block streaming ``nodes`` (name -> node) as ``--stream`` asks; nothing without it."""
    if not getattr(args, "stream", None):
        yield None
        return
    from hydrahil.monitor.publisher import DEFAULT_RATE_HZ, LiveStream, parse_address
    stream = LiveStream([parse_address(text) for text in args.stream],
                        DEFAULT_RATE_HZ if args.stream_rate is None else args.stream_rate)
    stream.attach(nodes)
    with stream:
        yield stream
    if stream.dropped:
        print(f"warning: --stream dropped {stream.dropped} samples: the sender fell behind the nodes",
              file=sys.stderr)


def rest_bus_faults(args: argparse.Namespace) -> tuple:
    """The ``--rest-bus-fault`` options as (node, fault text) pairs, checked."""
    from hydrahil.restbus.setup import parse_node_fault
    return tuple(parse_node_fault(text) for text in getattr(args, "rest_bus_fault", None) or [])


def add_fmu_arguments(parser: argparse.ArgumentParser) -> None:
    """``--fmu`` and ``--fmu-solver``: an FMU as the plant, bound by the binding's ``[fmu]`` table."""
    from hydrahil.plants.fmu import SOLVERS
    parser.add_argument("--fmu", default=None, metavar="FILE.fmu",
                        help="run this FMU (FMI 2.0/3.0, co-simulation or model exchange) as the plant, bound by "
                             "the --binding file's [fmu] table (overrides its file); --param NAME=VALUE then sets "
                             "the FMU's parameters by name")
    parser.add_argument("--fmu-solver", default=spec_default("fmu_solver"), choices=SOLVERS,
                        help="integrator of a model-exchange FMU: fixed-step RK4 substeps ([fmu] max_step, "
                             "default 0.1 ms) or FMPy's CVode (default: %(default)s)")


def fmu_summary(plant: object) -> dict:
    """The ``fmu`` entry of a run's summary when ``plant`` (a node's plant) is an FMU, else nothing:
    file, interface, solver, step wall time p50/p99/max [us], overruns (steps longer than their
    interval) and whether the FMU failed."""
    from hydrahil.metrics.streaming import duration_percentiles_us
    from hydrahil.plants.fmu import FmuPlant
    if not isinstance(plant, FmuPlant):
        return {}
    times = duration_percentiles_us(plant.step_durations, points=(50, 99))  # type: ignore[arg-type]
    return {"fmu": {"file": str(plant.archive.path), "interface": plant.interface, "solver": plant.solver,
                    "steps": len(plant.step_durations),  # type: ignore[arg-type]
                    "step_us": {"p50": times["p50"], "p99": times["p99"], "max": times["max"]},
                    "overruns": plant.overruns, "failed": plant.failed}}


def add_device_arguments(parser: argparse.ArgumentParser, role: str) -> None:
    """``--device``, ``--node-id``, ``--encoder-node-id``, ``--master-node-id``; ``role`` says what
    this command runs of a CANopen device (``devices``, ``master`` or ``both``)."""
    runs = {"devices": "runs the device and its encoder as CANopen slaves",
            "master": "runs hydrahil's CANopen master (NMT, SDO configuration, SYNC, PDOs, heartbeat and "
                      "EMCY supervision) against them",
            "both": "runs the devices and hydrahil's CANopen master"}[role]
    group = parser.add_argument_group("CANopen device (--device cia408 or cia402)")
    models = ", ".join(f"{kind} = {' or '.join(models)}" for kind, models in CANOPEN_MODELS.items())
    group.add_argument("--device", choices=DEVICES, default=spec_default("device"),
                       help=f"how the drive speaks: native (hydrahil's CAN matrix, default) or as a CANopen "
                            f"device ({models}, CiA 406 encoder beside it); this command {runs}")
    ids = ", ".join(f"{kind} {node_id}" for kind, node_id in CANOPEN_NODE_IDS.items())
    group.add_argument("--node-id", type=in_range("node_id"), default=None, metavar="N",
                       help=f"CANopen node ID of the device, {RANGES['node_id'].text()} (default: {ids})")
    group.add_argument("--encoder-node-id", type=in_range("node_id"), default=None, metavar="N",
                       help=f"CANopen node ID of the position encoder, {RANGES['node_id'].text()} "
                            "(default: --node-id + 1)")
    group.add_argument("--master-node-id", type=in_range("node_id"), default=spec_default("master_node_id"),
                       metavar="N",
                       help=f"CANopen node ID of the master's heartbeat, watched by the devices, "
                            f"{RANGES['node_id'].text()} (default: %(default)s)")
    group.add_argument("--heartbeat-ms", type=in_range("heartbeat_s", 1e-3, "ms"),
                       default=round(spec_default("heartbeat_s") * 1e3), metavar="MS",
                       help=f"heartbeat producer time of the devices and the master, "
                            f"{RANGES['heartbeat_s'].text(1e-3, 'ms')}; either side reacts to a heartbeat "
                            "missing for 2.5 times that (default: %(default)s)")
    eds_help = {"devices": "emulate the drive or valve its maker's EDS or DCF file describes (its objects, "
                           "defaults, limits, PDOs, identity; manufacturer objects are stored values)",
                "master": "the device's own EDS or DCF file (a real valve's or drive's, from its maker): the "
                          "master uses its CiA objects only, checks them before any frame and compares 0x1000 "
                          "and 0x1018 with the device's",
                "both": "the maker's EDS or DCF file, for the emulated device and the master"}
    group.add_argument("--eds", default=None, metavar="FILE", help=f"{eds_help[role]} (default: hydrahil's shipped one)")
    encoder_help = {"devices": "emulate the position encoder its maker's EDS or DCF file describes (a CiA 406 "
                               "linear encoder: 0x6004, 0x6005 sub 1, 0x6030 sub 1 PDO-mappable)",
                    "master": "the position encoder's own EDS or DCF file, for the master",
                    "both": "the position encoder's maker's EDS or DCF file, for the emulated encoder and the master"}
    group.add_argument("--encoder-eds", default=None, metavar="FILE",
                       help=f"{encoder_help[role]} (default: hydrahil's shipped one)")
    if role != "devices":
        group.add_argument("--error-control", choices=("auto", "heartbeat", "guarding"), default="auto",
                           help="how the master watches the device (its encoder: auto): heartbeat (0x1017), node "
                                "guarding (0x100C/0x100D, CiA 301 life guarding), or auto: heartbeat where the "
                                "device has 0x1017, else guarding (default: %(default)s)")
        group.add_argument("--phase-timeout", type=in_range("phase_timeout_s"), default=spec_default("phase_timeout_s"),
                           metavar="S", help=f"time the master gives each phase after NMT start (every device "
                                             f"OPERATIONAL, a first complete set of TPDOs, the device enabled), "
                                             f"{RANGES['phase_timeout_s'].text()}; missing one is an error "
                                             "(default: %(default)s)")
        group.add_argument("--boot-timeout", type=in_range("boot_timeout_s"), default=spec_default("boot_timeout_s"),
                           metavar="S", help=f"time the master waits for every device's boot-up after it resets "
                                             f"their communication, {RANGES['boot_timeout_s'].text()}; a device "
                                             "still silent then is an error (default: %(default)s)")


def add_run_arguments(parser: argparse.ArgumentParser, default_duration: float | None, traced: bool = False) -> None:
    """``--duration``, ``--log``, ``--json``; ``traced``: the command records a trace of every tick,
    whose limit the help of ``--duration`` names too."""
    duration = in_range("duration_s")
    trace = (f"; at most {TRACE_TICKS_LIMIT} ticks of trace, {TRACE_TICKS_LIMIT * 1e-3:g} s at a 1 ms cycle"
             if traced else "")
    parser.add_argument("--duration", type=duration, default=default_duration, metavar="S",
                        help="run time in seconds, {}{} (default: {})".format(
                            duration.text, trace,
                            "until SIGINT/SIGTERM" if default_duration is None else f"{default_duration:g}"))
    parser.add_argument("--log", default=None, metavar="FILE",
                        help=f"record every frame in a python-can log format chosen by the suffix "
                             f"({LOG_SUFFIXES})")
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object on stdout")


def add_link_model_arguments(group: argparse._ActionsContainer) -> None:
    """``--latency-us``, ``--jitter-us``, ``--drop``, ``--corrupt`` of the modelled link, their defaults
    :class:`LinkSpec`'s."""
    group.add_argument("--latency-us", type=in_range("latency_s", 1e-6, "us"),
                       default=spec_default("latency_s", LinkSpec) * 1e6, metavar="US",
                       help=f"fixed delay from end of frame to arrival, {RANGES['latency_s'].text(1e-6, 'us')} "
                            "(default: %(default)g)")
    group.add_argument("--jitter-us", type=in_range("jitter_s", 1e-6, "us"),
                       default=spec_default("jitter_s", LinkSpec) * 1e6, metavar="US",
                       help=f"extra delay per frame, uniform in [0, US], {RANGES['jitter_s'].text(1e-6, 'us')} "
                            "(default: %(default)g)")
    group.add_argument("--drop", type=in_range("drop"), default=spec_default("drop", LinkSpec), metavar="P",
                       help="frame drop probability, 0..1")
    group.add_argument("--corrupt", type=in_range("corrupt"), default=spec_default("corrupt", LinkSpec),
                       metavar="P",
                       help="frame corruption probability, 0..1")


def add_law_arguments(parser: argparse.ArgumentParser) -> None:
    """``--law``, ``--gains``, ``--reference``, ``--trigger``, ``--cycle-ms``, ``--stale-cycles``."""
    parser.add_argument("--law", default=None, help="control law (default: the model's, robust-pi)")
    parser.add_argument("--gains", default=None, metavar="SET",
                        help="printed gain set of the law (e.g. eq35 or eq39 of robust-pi-printed; "
                             "a law without printed gains refuses it)")
    parser.add_argument("--reference", default=None,
                        help="reference, REF1|REF2 for one per axis (default: the model's, step:0.1)")
    parser.add_argument("--trigger", default=spec_default("trigger"), choices=TRIGGERS,
                        help="run the law on each new sensor set or on its own cycle (default: %(default)s)")
    parser.add_argument("--cycle-ms", type=in_range("cycle_s", 1e-3, "ms"), default=None, metavar="MS",
                        help=f"controller cycle, {RANGES['cycle_s'].text(1e-3, 'ms')} "
                             "(default: GenMsgCycleTime of the command message)")
    parser.add_argument("--stale-cycles", type=in_range("stale_cycles"), default=spec_default("stale_cycles"),
                        metavar="N", help=f"sensor cycles without valid data before the zero command, "
                                          f"{RANGES['stale_cycles'].text()} (default: %(default)s)")


def parse_params(items: list[str] | None) -> dict[str, float]:
    """``NAME=VALUE`` overrides of plant parameters (SI units)."""
    params = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep:
            raise ConfigError(f"--param wants NAME=VALUE, got {item!r}")
        try:
            params[name.strip()] = RANGES["param"].check(f"--param {name.strip()}", float(value))
        except ValueError as exc:
            if isinstance(exc, ConfigError):
                raise
            raise ConfigError(f"--param {name}: not a number: {value!r}") from None
    return params


@contextmanager
def stop_on_signals():
    """An Event set by SIGINT or SIGTERM, for a clean shutdown with a summary."""
    stop = threading.Event()
    previous = {}

    def handler(signum, frame):
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, handler)
    try:
        yield stop
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def print_progress(elapsed: float) -> None:
    """A one-line progress mark on stderr, for interactive runs."""
    print(f"\r{elapsed:7.1f} s", end="", file=sys.stderr, flush=True)


def progress_callback():
    """``print_progress`` on a terminal, None otherwise."""
    return print_progress if sys.stderr.isatty() else None


def load_compiled_loop(specs: list[RunSpec], command: str) -> int:
    """Load the compiled lockstep loop and the plant kernels for ``specs`` before a pool forks its
    workers (:func:`hydrahil.sim.compiled.run.prepare`), saying so on stderr when it takes more
    than a moment (a first compile); how many of ``specs`` the compiled loop takes."""
    from hydrahil.sim.compiled.run import prepare

    with said_if_slow(f"{command}: compiling the lockstep loop", "about 30 s, once; later runs load it from "
                      "numba's cache"):
        return prepare(specs)


def load_kernels(command: str) -> None:
    """Compile (or load from numba's cache) the kernels of the nodes built so far, before any
    clock starts, saying so on stderr when it takes more than a moment (a first run)."""
    from hydrahil.jit import resolve_kernels

    with said_if_slow(f"{command}: loading the compiled plant kernels", "compiled at a first run, about 5 s; "
                      "later runs load them from numba's cache"):
        resolve_kernels()


def finite_or_none(value):
    """``value`` with every NaN or infinite float, at any depth, replaced by None (JSON ``null``)."""
    if isinstance(value, dict):
        return {key: finite_or_none(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_or_none(item) for item in value]
    if isinstance(value, numbers.Real) and not isinstance(value, numbers.Integral):
        value = float(value)
        return value if math.isfinite(value) else None
    return value


def summary_json(summary: dict) -> str:
    """``summary`` as strict JSON: no ``NaN``/``Infinity`` (:func:`finite_or_none`)."""
    return json.dumps(finite_or_none(summary), default=float, allow_nan=False)


def emit_summary(summary: dict, as_json: bool, title: str) -> None:
    """Print ``summary`` as strict JSON or as one screen of text."""
    from hydrahil.metrics.report import format_summary

    if sys.stderr.isatty():
        print(file=sys.stderr)
    if as_json:
        print(summary_json(summary))
    else:
        print(format_summary(summary, title))


def run_on_bus(spec: RunSpec, node: TickedNode, status: StatusLine,
               before: Callable[[can.BusABC], object] | None = None) -> tuple:
    """Run ``node`` on the wall clock on the bus of ``spec`` until its duration or SIGINT/SIGTERM,
    recording to its log, its state on ``status`` meanwhile; ``before(bus)`` runs first (a
    CANopen master's configuration), then the host tuning. Returns the loop's stats and the
    host tunings in effect; the bus is shut."""
    bus = spec.bus.open()
    try:
        with spec.frame_logger({status.role: node}) as logger, stop_on_signals() as stop:
            where = bus.channel_info if bus.channel_info != "unknown" else type(bus).__name__
            status.say(f"started on {where}, " + (
                f"for {spec.duration_s:g} s" if spec.duration_s is not None else "until Ctrl-C or SIGTERM"))
            load_kernels(status.role)
            if before is not None:
                before(bus)
            with spec.host.applied() as host, status:
                stats = spec.run_realtime(node, bus, stop, logger=logger)
    finally:
        bus.shutdown()
    return stats, host


def run_beside_rest_bus(spec: RunSpec, nodes: dict, rest: RestBus | None, status: StatusLine) -> tuple[dict, dict]:
    """Run ``nodes`` (the drive's, by name, the first logged, and any beside them) and the rest bus
    ``rest`` (None: none) on the wall clock, one thread and bus each, until the duration or SIGINT/SIGTERM;
    the stats by node and the host tunings."""
    from hydrahil.restbus.setup import run_nodes_of
    from hydrahil.runtime.inprocess import run_nodes
    if rest is not None:
        status.say(rest.describe())
    beside = {} if rest is None else run_nodes_of(rest, one_thread=True)
    with spec.frame_logger(nodes) as logger, stop_on_signals() as stop, status:
        load_kernels(status.role)
        with spec.host.applied() as host:
            stats = run_nodes({**nodes, **beside}, spec.duration_s, logger=logger, stop=stop,
                              logged=next(iter(nodes)), open_one=spec.bus.open)
    return stats, host


def rest_bus_outcome(rest: RestBus | None, summary: dict) -> int:
    """The rest bus's part of a summary (``rest_bus``: frames per node) and the exit code: 1, with
    one ``error:`` line each, when a hook failed during the run."""
    if rest is None:
        return 0
    summary["rest_bus"] = rest.summary()
    failures = rest.hook_failures()
    for line in failures:
        print(f"error: {line}", file=sys.stderr)
    return 1 if failures else 0


def status_line(args: argparse.Namespace, role: str, node: object, waiting_for: str) -> StatusLine:
    """The status line of a node command's ``node`` on stderr; off with ``--quiet``."""
    return StatusLine(role, node, waiting_for, enabled=not getattr(args, "quiet", False))


def add_quiet_argument(parser: argparse.ArgumentParser) -> None:
    """``--quiet``: no status line on stderr while the node runs."""
    parser.add_argument("--quiet", action="store_true",
                        help="no status line (start, wait, ticks, frames, state) on stderr while the node runs")


def add_host_arguments(parser: argparse.ArgumentParser) -> None:
    """``--rt-priority``, ``--cpu``, ``--timer-slack-ns``, ``--no-gc-freeze`` (host tuning of the loop)."""
    group = parser.add_argument_group("host tuning (applied where permitted, reported under 'host')")
    group.add_argument("--rt-priority", type=in_range("rt_priority"), default=None, metavar="N",
                       help=f"run the loop under SCHED_FIFO at priority N ({RANGES['rt_priority'].text()}; "
                            "keep it modest)")
    group.add_argument("--cpu", type=in_range("cpu"), default=None, metavar="N",
                       help=f"pin the loop to CPU N ({RANGES['cpu'].text()})")
    group.add_argument("--timer-slack-ns", type=in_range("timer_slack_ns"), default=None, metavar="NS",
                       help=f"let timed waits end at most NS late ({RANGES['timer_slack_ns'].text()}; "
                            "Linux default 50000; SCHED_FIFO has none)")
    group.add_argument("--no-gc-freeze", dest="gc_freeze", action="store_false",
                       help="keep Python's cyclic garbage collector running during the loop")


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """python-can's own bus flags: ``-i/--interface``, ``-c/--channel``, ``-b/--bitrate``, ..."""
    can.cli.add_bus_arguments(parser, group_title="bus (as python-can's tools; unset flags "
                                                  "fall back to python-can's config file and CAN_* env vars)")
    for action in parser._actions:  # python-can's bit rates as plain int: give them their range
        if action.dest in ("bitrate", "data_bitrate"):
            action.type = in_range(f"bus_{action.dest}")
            action.help = f"{(action.help or '').rstrip('.')}, {action.type.text}"


def bus_spec(args: argparse.Namespace) -> BusSpec:
    """The bus described by :func:`add_bus_arguments` flags."""
    options = dict(getattr(args, "bus_kwargs", None) or {})
    for key in ("fd", "data_bitrate", "timing", "can_filters"):
        value = getattr(args, key, None)
        if value is not None:
            options[key] = value
    return BusSpec(getattr(args, "interface", None), getattr(args, "channel", None),
                   getattr(args, "bitrate", None), options)


@contextmanager
def host_tuning(args: argparse.Namespace) -> Iterator[dict]:
    """The host tuning of the flags applied for the ``with`` block (the tunings in effect), then undone."""
    with host_spec(args).applied() as tuning:
        yield tuning


def host_spec(args: argparse.Namespace) -> HostSpec:
    """The host tuning of :func:`add_host_arguments` flags (the defaults where the command has none)."""
    if not hasattr(args, "gc_freeze"):
        return HostSpec()
    return HostSpec(args.gc_freeze, args.rt_priority, args.cpu, args.timer_slack_ns)


def link_spec(args: argparse.Namespace) -> LinkSpec:
    """The modelled link of ``--link-bitrate``, ``--seed``, ``--latency-us`` ... (defaults where absent)."""
    given = {name: getattr(args, option) for name, option in (("bitrate", "link_bitrate"), ("seed", "seed"))
             if getattr(args, option, None) is not None}
    return LinkSpec(**given, **link_model_options(args))


def link_model_options(args: argparse.Namespace) -> dict:
    """:class:`LinkSpec`'s ``latency_s`` [s], ``jitter_s`` [s], ``drop`` and ``corrupt`` of
    :func:`add_link_model_arguments`' flags (those given)."""
    given = {name: getattr(args, name) for name in ("drop", "corrupt") if getattr(args, name, None) is not None}
    for name, option in (("latency_s", "latency_us"), ("jitter_s", "jitter_us")):
        if getattr(args, option, None) is not None:
            given[name] = getattr(args, option) * 1e-6
    return given


def fault_specs(args: argparse.Namespace) -> tuple:
    """The faults of ``--scenario`` then ``--fault``, checked."""
    from hydrahil.faults import load_scenario, parse_fault

    scenario = getattr(args, "scenario", None)
    specs = load_scenario(scenario) if scenario else []
    return tuple(specs + [parse_fault(text) for text in getattr(args, "fault", None) or []])


def run_spec(args: argparse.Namespace, **fixed: object) -> RunSpec:
    """The one :class:`RunSpec` of a subcommand's parsed flags; ``fixed`` sets what the command decides.

    Flags a subcommand does not have keep the :class:`RunSpec` defaults.
    """
    fields = {name: getattr(args, option) for name, option in (
        ("model", "model"), ("dbc", "dbc"), ("x0", "x0"), ("timeout_cycles", "timeout_cycles"),
        ("law", "law"), ("gains", "gains"), ("reference", "reference"), ("trigger", "trigger"),
        ("stale_cycles", "stale_cycles"), ("clock", "clock"), ("log", "log"), ("echo_count", "echo_count"),
        ("latency_from", "latency_from"), ("binding", "binding"), ("device", "device"), ("node_id", "node_id"),
        ("encoder_node_id", "encoder_node_id"), ("master_node_id", "master_node_id"), ("eds", "eds"),
        ("encoder_eds", "encoder_eds"), ("error_control", "error_control"),
        ("phase_timeout_s", "phase_timeout"), ("boot_timeout_s", "boot_timeout"), ("rest_bus", "rest_bus"), ("fmu", "fmu"),
        ("fmu_solver", "fmu_solver")) if hasattr(args, option)}
    if getattr(args, "rest_bus_fault", None):
        fields["rest_bus_faults"] = rest_bus_faults(args)
    if hasattr(args, "duration"):
        fields["duration_s"] = args.duration
    if getattr(args, "cycle_ms", None) is not None:
        fields["cycle_s"] = args.cycle_ms * 1e-3
    if getattr(args, "spin_us", None) is not None:
        fields["spin_s"] = args.spin_us * 1e-6
    if getattr(args, "heartbeat_ms", None) is not None:
        fields["heartbeat_s"] = args.heartbeat_ms * 1e-3
    fields.update(params=parse_params(getattr(args, "param", None)), faults=fault_specs(args),
                  link=link_spec(args), bus=bus_spec(args), host=host_spec(args))
    fields.update(stimulus_fields(args, fields["faults"], fields.get("reference")))
    fields.update(fixed)
    return RunSpec(**fields)
