"""``hydrahil`` command line: one module per subcommand in :mod:`hydrahil.commands`.

Exit codes: 0 success; 2 a value on the command line (or in a file it names) is out of
range, unknown or does not fit the rest (argparse's own usage errors, and every
:class:`~hydrahil.errors.ConfigError`), refused before any run; 1 anything else that
stopped the command (a DBC that does not load, a bus that does not open, ...); 130
interrupted; 141 the reader of stdout went away (``hydrahil ... | head``), as a shell
reports SIGPIPE. Errors are one ``error:`` line on stderr that says what to do next (the
subcommand's ``--help``, the closest flag or choice of a mistyped one, the bus flags to pass);
``--debug``, before or after the subcommand, shows the traceback instead.
"""
from __future__ import annotations

import argparse
import difflib
import os
import re
import sys
from collections.abc import Collection
from importlib import metadata

from hydrahil.commands import SUMMARIES
from hydrahil.errors import BusError, ConfigError, HydrahilError

SUBCOMMANDS = tuple(SUMMARIES)
#: Exit code of a bad value on the command line (argparse's own).
USAGE_ERROR = 2
#: Exit code when stdout's reader closed the pipe (128 + SIGPIPE, as shells report it).
BROKEN_PIPE = 141

#: argparse's message for a value not among an option's choices.
INVALID_CHOICE = re.compile(r"invalid choice: '(?P<given>[^']*)' \(choose from (?P<choices>.*)\)")


class OneLineErrorParser(argparse.ArgumentParser):
    """argparse with usage errors as one ``error:`` line pointing at this (sub)command's ``--help``."""

    def error(self, message):
        choice = INVALID_CHOICE.search(message)
        if choice is not None:   # argparse's own: "invalid choice: 'demoo' (choose from 'demo', ...)"
            close = difflib.get_close_matches(choice["given"], re.findall(r"'([^']*)'", choice["choices"]), n=1)
            message += f"; did you mean {close[0]}?" if close else ""
        self.exit(USAGE_ERROR, f"error: {message} (see '{self.prog} --help')\n")


def _command_parsers(parser: argparse.ArgumentParser) -> dict[tuple[str, ...], argparse.ArgumentParser]:
    """Every parser under ``parser`` by its command words, ``()`` for ``parser`` itself."""
    found: dict[tuple[str, ...], argparse.ArgumentParser] = {(): parser}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                found.update({(name, *words): p for words, p in _command_parsers(sub).items()})
    return found


def refuse_unknown(parser: argparse.ArgumentParser, extras: list[str]) -> None:
    """Refuse ``extras`` that ``parser`` did not take, naming the closest flag of its command for each."""
    flags = [flag for action in parser._actions for flag in action.option_strings]
    hints = []
    for extra in extras:
        close = difflib.get_close_matches(extra.split("=", 1)[0], flags, n=1) if extra.startswith("-") else []
        if close:
            hints.append(f"did you mean {close[0]}?")
    parser.error(f"unrecognized arguments: {' '.join(extras)}" + (f"; {' '.join(hints)}" if hints else ""))


def _chosen_parser(parser: argparse.ArgumentParser, args: argparse.Namespace) -> argparse.ArgumentParser:
    """The deepest (sub)command parser that ``args`` went through."""
    parsers = _command_parsers(parser)
    words = tuple(w for w in (getattr(args, "command", None), getattr(args, "action", None)) if w)
    while words not in parsers:
        words = words[:-1]
    return parsers[words]


#: Buses that need no hardware and no root, as flags.
NO_HARDWARE_BUSES = "-i udp_multicast -c 239.74.163.2 (nodes in separate processes) or -i virtual (one process)"
#: The command that runs the whole loop without any bus setup.
TRY_DEMO = "or try 'hydrahil demo' (the whole loop in one process)"


def bus_hint(message: str) -> str | None:
    """What to do about the bus error ``message``, or None when it says so itself."""
    if 'interface type "None"' in message:
        return f"no bus given and no python-can config: pass -i socketcan -c vcan0, {NO_HARDWARE_BUSES}, {TRY_DEMO}"
    if "[Errno 97]" in message:
        return f"this system has no SocketCAN: pass {NO_HARDWARE_BUSES}, {TRY_DEMO}"
    if "[Errno 19]" in message:
        return (f"no such CAN device: create one (sudo ip link add dev vcan0 type vcan; sudo ip link set up vcan0) "
                f"or pass {NO_HARDWARE_BUSES}, {TRY_DEMO}")
    return None


def _installed_version() -> str:
    """Version of the installed distribution; the package's own in a source checkout."""
    try:
        return metadata.version("hydrahil")
    except metadata.PackageNotFoundError:
        from hydrahil import __version__
        return __version__


def build_parser(full: Collection[str] | None = None) -> argparse.ArgumentParser:
    """The top-level parser with every subcommand.

    ``full``: the subcommands whose options are built (their modules imported); the others
    are there by name and summary only. None: every one. A run builds only its own, so it
    does not import what the other subcommands need (about 1.4 s of a 2.5 s start here,
    half a minute on an emulated guest).
    """
    import importlib

    parser = OneLineErrorParser(
        prog="hydrahil",
        description="CAN-bus hardware-in-the-loop emulator for electro-hydraulic drives. "
                    "Start with 'hydrahil demo' (no vcan, no root).")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_installed_version()}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True,
                                       parser_class=OneLineErrorParser)
    for name in SUBCOMMANDS:
        if full is None or name in full:
            importlib.import_module(f"hydrahil.commands.{name.replace('-', '_')}").add_subparser(subparsers)
        else:
            subparsers.add_parser(name, help=SUMMARIES[name])
    for words, command in _command_parsers(parser).items():
        if words:  # --debug after the subcommand too; unset there, it keeps the top level's value
            command.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                                 help="show tracebacks on errors")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; errors print as one ``error:`` line with a non-zero exit unless --debug."""
    argv = sys.argv[1:] if argv is None else argv
    # The subcommand is the first word that is not a flag: the top level takes no values.
    parser = build_parser(full=[word for word in argv if not word.startswith("-")][:1])
    args, extras = parser.parse_known_args(argv)
    if extras:
        refuse_unknown(_chosen_parser(parser, args), extras)
    try:
        return args.run(args)
    except HydrahilError as exc:
        if args.debug:
            raise
        hint = bus_hint(str(exc)) if isinstance(exc, BusError) else None
        print(f"error: {exc}" + (f"; {hint}" if hint else ""), file=sys.stderr)
        return USAGE_ERROR if isinstance(exc, ConfigError) else 1
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # the reader went away (e.g. ``| head``): end quietly, as Unix tools do
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so the flush at exit finds no broken pipe
        return BROKEN_PIPE


if __name__ == "__main__":
    sys.exit(main())
