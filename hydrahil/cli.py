"""``hydrahil`` command line: one module per subcommand in :mod:`hydrahil.commands`.

Exit codes: 0 success; 2 a value on the command line (or in a file it names) is out of
range, unknown or does not fit the rest (argparse's own usage errors, and every
:class:`~hydrahil.errors.ConfigError`), refused before any run; 1 anything else that
stopped the command (a DBC that does not load, a bus that does not open, ...); 130
interrupted; 141 the reader of stdout went away (``hydrahil ... | head``), as a shell
reports SIGPIPE. Errors are one ``error:`` line on stderr (a traceback with ``--debug``).
"""
from __future__ import annotations

import argparse
import os
import sys
from importlib import metadata

from hydrahil.errors import ConfigError, HydrahilError

SUBCOMMANDS = ("demo", "plant", "controller", "study", "sweep", "analyze", "busload", "tune", "matrix")
#: Exit code of a bad value on the command line (argparse's own).
USAGE_ERROR = 2
#: Exit code when stdout's reader closed the pipe (128 + SIGPIPE, as shells report it).
BROKEN_PIPE = 141


class OneLineErrorParser(argparse.ArgumentParser):
    """argparse with usage errors as one ``error:`` line pointing at ``--help``."""

    def error(self, message):
        self.exit(USAGE_ERROR, f"error: {message} (see '{self.prog} --help')\n")


def _installed_version() -> str:
    """Version of the installed distribution; the package's own in a source checkout."""
    try:
        return metadata.version("hydrahil")
    except metadata.PackageNotFoundError:
        from hydrahil import __version__
        return __version__


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every subcommand."""
    import importlib

    parser = OneLineErrorParser(
        prog="hydrahil",
        description="CAN-bus hardware-in-the-loop emulator for electro-hydraulic drives. "
                    "Start with 'hydrahil demo' (no vcan, no root).")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_installed_version()}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in SUBCOMMANDS:
        importlib.import_module(f"hydrahil.commands.{name}").add_subparser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; errors print as one ``error:`` line with a non-zero exit unless --debug."""
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except HydrahilError as exc:
        if args.debug:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return USAGE_ERROR if isinstance(exc, ConfigError) else 1
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # the reader went away (e.g. ``| head``): end quietly, as Unix tools do
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so the flush at exit finds no broken pipe
        return BROKEN_PIPE


if __name__ == "__main__":
    sys.exit(main())
