"""``hydrahil monitor``: a terminal dashboard of a running bench, fed by its ``--stream``."""
from __future__ import annotations

import argparse
import socket
import sys
import time
from typing import TYPE_CHECKING

from hydrahil.commands import SUMMARIES, common
from hydrahil.errors import BusError, HydrahilError
from hydrahil.run_spec import RANGES

if TYPE_CHECKING:
    from hydrahil.monitor.dashboard import BenchView

DESCRIPTION = """Listen on HOST:PORT for the JSON datagrams a 'hydrahil plant' or 'hydrahil demo'
started with --stream HOST:PORT sends, and draw the bench live: its nodes and their states,
bus load, E2E verdicts, tick lateness histogram, the last values of the bound signals and
the faults active. Stop with Ctrl-C. --once prints one snapshot and exits, for scripts."""

#: Where the monitor listens by default (PlotJuggler's UDP server takes 9870).
DEFAULT_LISTEN = "127.0.0.1:9871"


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("monitor", help=SUMMARIES["monitor"], description=DESCRIPTION)
    parser.add_argument("--listen", default=DEFAULT_LISTEN, metavar="HOST:PORT",
                        help="UDP address the bench streams to (default: %(default)s)")
    parser.add_argument("--once", action="store_true",
                        help="print one snapshot after --collect seconds of datagrams and exit")
    parser.add_argument("--collect", type=common.in_range("duration_s"), default=1.0, metavar="S",
                        help=f"with --once: seconds of datagrams the snapshot takes in, {RANGES['duration_s'].text()} "
                             "(default: %(default)g)")
    parser.add_argument("--wait", type=common.in_range("duration_s"), default=10.0, metavar="S",
                        help=f"give up when no datagram came within S seconds, {RANGES['duration_s'].text()} "
                             "(default: %(default)g)")
    parser.add_argument("--bitrate", type=common.in_range("bitrate"), default=1_000_000, metavar="BIT/S",
                        help=f"bit rate the bus load is given against, {RANGES['bitrate'].text()} (default: %(default)s)")
    parser.set_defaults(run=run)


def _import_rich() -> None:
    try:
        import rich  # noqa: F401
    except ImportError:
        raise HydrahilError("hydrahil monitor needs rich: pip install 'hydrahil[monitor]'") from None


def open_listener(text: str) -> socket.socket:
    """A UDP socket bound to ``HOST:PORT``; one error when the address is bad or taken."""
    from hydrahil.monitor.publisher import parse_address
    address = parse_address(text, "--listen")
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        listener.bind(address)
    except OSError as exc:
        listener.close()
        raise BusError(f"--listen {text}: cannot listen there ({exc.strerror or exc})") from None
    return listener


def run(args: argparse.Namespace) -> int:
    _import_rich()
    from rich.console import Console
    from rich.live import Live

    from hydrahil.monitor.dashboard import BenchView, render
    listener = open_listener(args.listen)
    view = BenchView(bitrate=args.bitrate)
    console = Console()
    try:
        if not _take(listener, view, time.monotonic() + args.wait, first_only=True):
            raise HydrahilError(f"no datagram on {args.listen} within {args.wait:g} s: start the bench with "
                                f"--stream {args.listen}")
        if args.once:
            _take(listener, view, time.monotonic() + args.collect)
            if not view.datagrams:
                raise HydrahilError(f"the {view.ignored} datagrams on {args.listen} were no samples of a "
                                    "hydrahil --stream")
            console.print(render(view, args.listen))
            return 0
        with Live(render(view, args.listen), console=console, refresh_per_second=4) as live:
            last = time.monotonic()
            while time.monotonic() - last < args.wait:
                if _take(listener, view, time.monotonic() + 0.25):
                    last = time.monotonic()
                live.update(render(view, args.listen))
        print(f"monitor: no datagram for {args.wait:g} s: the bench stopped streaming", file=sys.stderr)
    finally:
        listener.close()
    return 0


def _take(listener: socket.socket, view: BenchView, until: float, first_only: bool = False) -> bool:
    """Feed ``view`` every datagram (``first_only``: the first) until the monotonic time ``until`` [s];
    whether any came."""
    took = False
    while (left := until - time.monotonic()) > 0:
        listener.settimeout(left)
        try:
            data = listener.recv(65536)
        except TimeoutError:
            break
        view.feed(data)
        took = True
        if first_only:
            break
    return took
