"""The control socket of a running plant: commands received off the tick, applied at the next one.

A :class:`ControlServer` listens on a local Unix stream socket. Each connection sends
one request as a JSON line (``{"command": "set-param", "args": ["Ps", 12e6]}``) and
reads one JSON line back. The server's thread parses and checks the request and puts
it on a queue; the plant node's :class:`ControlStage` takes the queue's requests at the
start of its next tick, applies them and answers. The tick does no socket work.

Commands: ``set-param NAME VALUE`` (a plant parameter [SI]), ``set-input NAME VALUE``
(``load_force`` [N], ``supply_pressure`` [Pa]), ``fault start KIND [name=value ...]``
(a fault from this tick to the end of the run, or to ``fault clear``), ``fault clear``
(every fault started here ends at this tick) and ``summary`` (the run so far).
"""
from __future__ import annotations

import json
import math
import os
import socket
import stat
import threading
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hydrahil.bus.node import Send
from hydrahil.errors import ConfigError, HydrahilError
from hydrahil.faults.effects import make_effect
from hydrahil.faults.injector import FaultInjector
from hydrahil.faults.spec import make_fault
from hydrahil.metrics.report import rejection_summary
from hydrahil.stimulus.stage import parameter_of, stimulus_summary

if TYPE_CHECKING:
    from hydrahil.faults.spec import FaultSpec
    from hydrahil.nodes.plant_node import PlantNode

#: Longest wait of a request for the tick that applies it [s].
REPLY_TIMEOUT_S = 5.0
#: Largest request read [bytes].
REQUEST_LIMIT = 4096
#: How often the server's thread looks whether it is to stop [s].
ACCEPT_POLL_S = 0.1
COMMANDS = ("set-param", "set-input", "fault", "summary")


@dataclass
class Request:
    """One checked request waiting for the tick: ``command``, its arguments, and the answer."""

    command: str
    name: str = ""
    value: float = math.nan
    fault: FaultSpec | None = None
    answer: dict = field(default_factory=dict)
    done: threading.Event = field(default_factory=threading.Event)


def parse_request(line: bytes) -> Request:
    """The checked :class:`Request` of one JSON request line; :class:`ConfigError` saying what is wrong."""
    try:
        request = json.loads(line.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise ConfigError("request is not one JSON line") from None
    if not isinstance(request, dict) or not isinstance(request.get("args", []), list):
        raise ConfigError('request must be {"command": ..., "args": [...]}')
    command, args = request.get("command"), [str(a) for a in request.get("args", [])]
    if command not in COMMANDS:
        raise ConfigError(f"unknown command {command!r}; commands: {', '.join(COMMANDS)}")
    if command in ("set-param", "set-input"):
        if len(args) != 2:
            raise ConfigError(f"{command} takes NAME VALUE")
        try:
            value = float(args[1])
        except ValueError:
            raise ConfigError(f"{command} {args[0]}: value {args[1]!r} is not a number") from None
        if not math.isfinite(value):
            raise ConfigError(f"{command} {args[0]}: value must be finite, got {args[1]}")
        return Request(command, args[0], value)
    if command == "fault":
        if args[:1] == ["clear"] and len(args) == 1:
            return Request("fault", "clear")
        if len(args) < 2 or args[0] != "start":
            raise ConfigError("fault takes: start KIND [name=value ...] | clear")
        options = {}
        for item in args[2:]:
            name, sep, given = item.partition("=")
            if not sep or not name:
                raise ConfigError(f"fault start {args[1]}: option {item!r} is not name=value")
            options[name] = given
        spec = make_fault(args[1], 0.0, where=f"fault start {args[1]}", **options)
        if spec.family == "frame" and spec["sender"] != "plant":
            raise ConfigError(f"fault start {args[1]}: the plant's socket starts faults of the plant, not sender={spec['sender']}")
        return Request("fault", "start", fault=spec)
    if args:
        raise ConfigError("summary takes no arguments")
    return Request("summary")


class ControlStage:
    """Applies the requests queued by the control server at the start of the plant node's ticks.

    Attributes
    ----------
    applied : list of dict
        Every request applied: ``t_s`` (node time [s]) and the ``command`` as written.
    """

    def __init__(self, node: PlantNode) -> None:
        self.node = node
        self.inbox: deque[Request] = deque()
        self.faults = FaultInjector(node)
        node.stages += [self, self.faults]   # the injector's frame faults wrap the node's send
        self.applied: list[dict] = []

    def wrap_send(self, send: Send) -> Send:
        return send

    def filter_sensors(self, signals: dict, now: float) -> dict:
        return signals

    def before_tick(self, node: PlantNode, now: float) -> None:
        """Apply and answer every request queued since the last tick."""
        inbox = self.inbox
        while inbox:
            request = inbox.popleft()
            t = now - node.t0
            try:
                request.answer = {"ok": True, "t_s": t, **self._apply(request, node, now)}
            except HydrahilError as exc:
                request.answer = {"ok": False, "error": str(exc)}
            if request.answer["ok"] and request.command != "summary":
                self.applied.append({"t_s": round(t, 9), "command": self.text(request)})
            request.done.set()

    @staticmethod
    def text(request: Request) -> str:
        """The request as ``hydrahil ctl`` writes it."""
        if request.command == "fault":
            return "fault clear" if request.fault is None else f"fault start {request.fault.text}"
        return f"{request.command} {request.name} {request.value:g}"

    def _apply(self, request: Request, node: PlantNode, now: float) -> dict:
        plant: Any = node.plant
        if request.command in ("set-param", "set-input"):
            family = "param" if request.command == "set-param" else "input"
            name = parameter_of(plant.params, f"{family}.{request.name}", request.command)
            plant.params = plant.params.with_overrides(**{name: request.value})
            return {"parameter": name, "value": request.value}
        if request.command == "fault":
            if request.fault is None:
                return {"cleared": self.faults.clear(node, now)}
            request.fault = replace(request.fault, start_s=now - node.t0)   # from this tick on
            self.faults.add(make_effect(request.fault, None, node.period_s))
            return {"fault": request.fault.text}
        return {"summary": self.summary_so_far(node, now)}

    def summary_so_far(self, node: PlantNode, now: float) -> dict:
        """The plant's run up to ``now`` [s]: state, ticks, E2E verdicts, the faults started here and the
        frames they kept off the bus, the requests and the stimulus applied."""
        return {"t_s": now - node.t0, "state": node.state.name.lower(), "ticks": node.ticks,
                "overruns": node.overruns, "fail_safe_entries": node.fail_safe_entries,
                "fault": node.fault_message or None, **rejection_summary(node),
                "faults_active": [e.spec.text for e in self.faults.effects if e.active],
                "frames_withheld_by_control_faults": self.faults.withheld(),
                "control": list(self.applied), **stimulus_summary(node)}


class ControlServer:
    """A thread serving the control socket at ``path`` for the plant ``node``'s :class:`ControlStage`.

    Use as a context manager around the run: the socket is bound on entry (refused with
    :class:`ConfigError` when another process serves it) and removed on exit.
    """

    def __init__(self, path: str | Path, node: PlantNode) -> None:
        self.path = Path(path)
        self.stage = ControlStage(node)
        self._stop = threading.Event()
        self._socket = _bind(self.path)
        self._thread = threading.Thread(target=self._serve, name="hydrahil-control", daemon=True)

    def __enter__(self) -> ControlServer:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=2 * ACCEPT_POLL_S + REPLY_TIMEOUT_S)
        self._socket.close()
        self.path.unlink(missing_ok=True)

    def summary(self) -> dict:
        """``{"control": [...]}``: every request applied, when (empty list: none)."""
        return {"control": list(self.stage.applied)}

    def _serve(self) -> None:
        self._socket.settimeout(ACCEPT_POLL_S)
        while not self._stop.is_set():
            try:
                connection, _ = self._socket.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            with connection:
                connection.settimeout(REPLY_TIMEOUT_S)
                try:
                    connection.sendall(json.dumps(self._answer(connection)).encode() + b"\n")
                except OSError:
                    continue

    def _answer(self, connection: socket.socket) -> dict:
        line = b""
        while not line.endswith(b"\n") and len(line) <= REQUEST_LIMIT:
            chunk = connection.recv(REQUEST_LIMIT)
            if not chunk:
                break
            line += chunk
        try:
            request = parse_request(line)
        except HydrahilError as exc:
            return {"ok": False, "error": str(exc)}
        self.stage.inbox.append(request)
        if not request.done.wait(REPLY_TIMEOUT_S):
            return {"ok": False, "error": f"the plant took no tick in {REPLY_TIMEOUT_S:g} s (stopped?)"}
        return request.answer


def _bind(path: Path) -> socket.socket:
    """A listening Unix socket at ``path``; a socket file nobody serves is replaced."""
    if path.exists() or path.is_symlink():
        if not stat.S_ISSOCK(path.lstat().st_mode):
            raise ConfigError(f"--control {path}: exists and is not a socket")
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            probe.connect(str(path))
        except OSError:
            path.unlink()   # left by a run that ended without removing it
        else:
            raise ConfigError(f"--control {path}: another plant serves this socket")
        finally:
            probe.close()
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        server.bind(str(path))
    except OSError as exc:
        server.close()
        raise ConfigError(f"--control {path}: cannot listen there: {exc.strerror or exc}") from None
    os.chmod(path, 0o600)
    server.listen(4)
    return server
