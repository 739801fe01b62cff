"""``hydrahil ctl``: steer a running ``hydrahil plant --control PATH`` through its control socket."""
from __future__ import annotations

import argparse
import json
import socket

from hydrahil.commands import SUMMARIES
from hydrahil.errors import ConfigError, HydrahilError

DESCRIPTION = """Send one command to a plant started with --control PATH and print its
answer as JSON. The plant applies it at the start of its next tick.
Commands: set-param NAME VALUE (a plant parameter, SI), set-input NAME VALUE
(load_force N, supply_pressure Pa), fault start KIND [name=value ...] (from the next
tick until 'fault clear'), fault clear, summary (the run so far)."""

#: Longest wait for the plant's answer [s] (it waits up to 5 s for its tick).
ANSWER_TIMEOUT_S = 10.0


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("ctl", help=SUMMARIES["ctl"], description=DESCRIPTION)
    parser.add_argument("path", metavar="PATH", help="the plant's control socket (its --control)")
    parser.add_argument("words", nargs=argparse.REMAINDER, metavar="COMMAND ...",
                        help="set-param NAME VALUE | set-input NAME VALUE | fault start KIND [name=value ...] | "
                             "fault clear | summary")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if not args.words:
        raise ConfigError("ctl: give a command: set-param, set-input, fault or summary")
    answer = request(args.path, args.words[0], args.words[1:])
    if not answer.get("ok"):
        raise ConfigError(f"ctl {' '.join(args.words)}: {answer.get('error', 'refused')}")
    print(json.dumps(answer))
    return 0


def request(path: str, command: str, args: list[str]) -> dict:
    """The plant's answer to ``command`` with ``args`` on the control socket at ``path``."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as connection:
        connection.settimeout(ANSWER_TIMEOUT_S)
        try:
            connection.connect(path)
            connection.sendall(json.dumps({"command": command, "args": args}).encode() + b"\n")
            answer = b""
            while not answer.endswith(b"\n"):
                chunk = connection.recv(65536)
                if not chunk:
                    break
                answer += chunk
        except FileNotFoundError:
            raise HydrahilError(f"ctl: no control socket at {path} (start the plant with --control {path})") from None
        except OSError as exc:
            raise HydrahilError(f"ctl: control socket {path}: {exc.strerror or exc}") from None
    try:
        decoded = json.loads(answer.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise HydrahilError(f"ctl: the plant at {path} answered no JSON line") from None
    if not isinstance(decoded, dict):
        raise HydrahilError(f"ctl: the plant at {path} answered {decoded!r}")
    return decoded
