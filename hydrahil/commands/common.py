"""Options and helpers shared by the subcommands."""
from __future__ import annotations

import argparse
import json
import math
import numbers
import signal
import sys
import threading
from contextlib import contextmanager

import can

from hydrahil.drives import DRIVES
from hydrahil.errors import ConfigError
from hydrahil.runtime.host import prepare_realtime


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text}")
    return value


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """``--model`` and ``--dbc``."""
    parser.add_argument("--model", default="valve-cylinder", choices=sorted(DRIVES),
                        help="emulated drive (default: %(default)s)")
    parser.add_argument("--dbc", default=None, metavar="FILE",
                        help="CAN matrix to use instead of the model's own DBC in dbc/")


def add_run_arguments(parser: argparse.ArgumentParser, default_duration: float | None) -> None:
    """``--duration``, ``--log``, ``--json``."""
    parser.add_argument("--duration", type=positive_float, default=default_duration, metavar="S",
                        help="run time in seconds (default: %s)" %
                             ("until SIGINT/SIGTERM" if default_duration is None else f"{default_duration:g}"))
    parser.add_argument("--log", default=None, metavar="FILE",
                        help="record every frame in a python-can log format chosen by the suffix "
                             "(.log candump, .asc, .blf, .csv, .trc)")
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object on stdout")


def parse_params(items: list[str] | None) -> dict[str, float]:
    """``NAME=VALUE`` overrides of plant parameters (SI units)."""
    params = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep:
            raise ConfigError(f"--param wants NAME=VALUE, got {item!r}")
        try:
            params[name.strip()] = float(value)
        except ValueError:
            raise ConfigError(f"--param {name}: not a number: {value!r}") from None
    return params


@contextmanager
def frame_logger(path: str | None):
    """A python-can ``Logger`` for ``path`` (None: no recording), stopped on exit."""
    if path is None:
        yield None
        return
    try:
        logger = can.Logger(path)
    except (ValueError, OSError) as exc:
        raise ConfigError(f"cannot record to {path}: {exc}") from None
    try:
        yield logger
    finally:
        logger.stop()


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


def fifo_priority(text: str) -> int:
    """argparse type: a SCHED_FIFO priority, 1..99."""
    value = positive_int(text)
    if value > 99:
        raise argparse.ArgumentTypeError(f"must be 1..99, got {text}")
    return value


def cpu_index(text: str) -> int:
    """argparse type: a CPU number >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def add_host_arguments(parser) -> None:
    """``--rt-priority``, ``--cpu``, ``--timer-slack-ns``, ``--no-gc-freeze`` (host tuning of the loop)."""
    group = parser.add_argument_group("host tuning (applied where permitted, reported under 'host')")
    group.add_argument("--rt-priority", type=fifo_priority, default=None, metavar="N",
                       help="run the loop under SCHED_FIFO at priority N (1..99; keep it modest)")
    group.add_argument("--cpu", type=cpu_index, default=None, metavar="N", help="pin the loop to CPU N")
    group.add_argument("--timer-slack-ns", type=positive_int, default=None, metavar="NS",
                       help="let timed waits end at most NS late (Linux default 50000; SCHED_FIFO has none)")
    group.add_argument("--no-gc-freeze", dest="gc_freeze", action="store_false",
                       help="keep Python's cyclic garbage collector running during the loop")


def prepare_host(args) -> dict:
    """Apply the host-tuning flags; the tunings in effect."""
    return prepare_realtime(args.gc_freeze, args.rt_priority, args.cpu, args.timer_slack_ns)
