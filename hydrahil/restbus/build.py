"""The rest bus of a DBC: one :class:`~hydrahil.restbus.node.RestBusNode` per sending node.

Every message is sent by the rest bus unless the emulated devices or the ECU under test
send it: the messages ``taken`` (the drive's sensor, command and status messages, by name
and by frame ID), and every message of a node of the ECU (the senders of the command
messages and the ``ecu`` of the config). A message is sent by its first sender (``BU_``;
``Vector__XXX`` when the DBC names none). A message the rest bus cannot send (it fails
cantools' strict check, it does not fit its frame, cantools cannot encode its start
values, its E2E attributes are incomplete) is one ``warning:`` and left out; a message
with neither a cycle time nor a send type is not sent (counted).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from cantools.database.can import Database, Message

from hydrahil.errors import ConfigError, DbcError, HookFailed, HydrahilError, Unencodable
from hydrahil.faults.effects import make_effect
from hydrahil.faults.injector import FaultInjector
from hydrahil.matrix.codec import broken_messages, build_protected, cantools_text, e2e_data_id, load_database
from hydrahil.restbus.config import MessageOptions, RestBusConfig
from hydrahil.restbus.hooks import load_hook
from hydrahil.restbus.node import RestBusNode, RestMessage
from hydrahil.restbus.protection import E2EEncoder, PlainEncoder, find_signal, profile_codec
from hydrahil.restbus.timing import Timing, message_timing
from hydrahil.restbus.values import inactive_values, start_values

#: The node of messages whose DBC names no sender.
NO_SENDER = "Vector__XXX"


@dataclass
class RestBus:
    """The rest bus of one DBC, built.

    Attributes
    ----------
    path : Path
        The DBC.
    nodes : dict
        Sending node name -> :class:`RestBusNode` (only nodes with a message to send).
    warnings : list of str
        One per message left out (the ``warning:`` text without its prefix).
    not_sent : int
        Messages with neither a cycle time nor a send type.
    """

    path: Path
    nodes: dict[str, RestBusNode] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    not_sent: int = 0

    @property
    def messages(self) -> int:
        """Messages the rest bus sends."""
        return sum(len(node.messages) for node in self.nodes.values())

    def describe(self) -> str:
        """One line: the nodes and their message counts."""
        parts = ", ".join(f"{name} {len(node.messages)}" for name, node in self.nodes.items())
        quiet = f"; {self.not_sent} without cycle time or send type not sent" if self.not_sent else ""
        return (f"rest bus from {self.path.name}: {len(self.nodes)} nodes, {self.messages} messages"
                + (f" ({parts})" if parts else "") + quiet)

    def summary(self) -> dict:
        """Per node: messages and frames sent (those its faults kept off the bus among them; send
        errors and hook failures where there were any)."""
        out = {}
        for name, node in self.nodes.items():
            entry: dict = {"messages": len(node.messages), "frames_sent": node.frames_sent}
            withheld = sum(stage.withheld() for stage in node.stages if isinstance(stage, FaultInjector))
            if node.stages:
                entry["frames_withheld"] = withheld
            if node.send_errors:
                entry["send_errors"] = node.send_errors
            if node.hook_errors():
                entry["hook_errors"] = node.hook_errors()
            out[name] = entry
        return out

    def hook_failures(self) -> list[str]:
        """One line per message whose hook failed during the run."""
        return [f"rest-bus node {name}: hook of {message} failed: {why}"
                for name, node in self.nodes.items() for message, why in node.hook_errors().items()]


def build_rest_bus(path: str | Path, config: RestBusConfig | None = None, taken: tuple[str, ...] = (),
                   taken_ids: tuple[tuple[int, bool], ...] = (), commands: tuple[str, ...] = (),
                   database: Database | None = None) -> RestBus:
    """The rest bus of the DBC at ``path`` (``database``: already loaded from it).

    ``taken`` are the messages others send (by name), ``taken_ids`` their (frame ID,
    extended) on the bus, ``commands`` those of them the ECU under test sends (their
    senders are the ECU's nodes); ``config`` the ``[rest_bus]`` table. A name in the
    config that the DBC lacks is a :class:`ConfigError`.
    """
    config = config or RestBusConfig()
    path = Path(path)
    database = load_database(path) if database is None else database
    where = f"rest bus from {path.name}"
    bus = RestBus(path)
    senders = {m.name: (m.senders[0] if m.senders else NO_SENDER) for m in database.messages}
    _check_names(database, config, where, {n.name for n in database.nodes} | set(senders.values()))
    ecu_nodes = set(config.ecu) | {senders[name] for name in commands if name in senders}
    skipped_nodes = ecu_nodes | set(config.leave_out)
    broken = broken_messages(database)
    taken_set, ids = set(taken), set(taken_ids)
    default_checksum = None if config.checksum is None else load_hook(config.checksum, f"{where}: rest_bus.checksum",
                                                                      config.base)
    grouped: dict[str, list[RestMessage]] = {}
    for message in database.messages:
        node = senders[message.name]
        options = config.messages.get(message.name, MessageOptions())
        if message.name in taken_set or (message.frame_id, message.is_extended_frame) in ids \
                or node in skipped_nodes or options.leave_out or (config.nodes is not None and node not in config.nodes):
            continue
        timing = message_timing(database, message, options.send_type, options.cycle_ms, config.default_cycle_ms)
        if timing is None:
            bus.not_sent += 1
            continue
        reason = broken.get(message.name) or _unsendable(message)
        if reason is None:
            try:
                grouped.setdefault(node, []).append(
                    _rest_message(database, path, message, timing, options, config, default_checksum))
                continue
            except (DbcError, Unencodable) as exc:
                reason = str(exc).removeprefix(f"{path.name}: message {message.name}").lstrip(": ")
        bus.warnings.append(f"{path.name}: message {message.name} left out of the rest bus: {reason}")
    for name, made_messages in grouped.items():
        bus.nodes[name] = RestBusNode(name, made_messages)
    for name, specs in config.faults.items():
        if name not in bus.nodes:
            raise ConfigError(f"{where}: rest_bus.faults names {name}, which sends nothing on this rest bus")
        faulted = bus.nodes[name]
        faulted.stages.append(FaultInjector(faulted, [make_effect(spec, None, faulted.period_s) for spec in specs]))
    return bus


def _check_names(database: Database, config: RestBusConfig, where: str, known_nodes: set[str]) -> None:
    """A :class:`ConfigError` for a node, message or signal of ``config`` that the DBC lacks."""
    for option, named in (("nodes", config.nodes or ()), ("leave_out", config.leave_out), ("ecu", config.ecu),
                          ("faults", tuple(config.faults))):
        unknown = sorted(set(named) - known_nodes)
        if unknown:
            raise ConfigError(f"{where}: rest_bus.{option} names {', '.join(unknown)}, no node of the DBC "
                              f"(nodes: {', '.join(sorted(known_nodes))})")
    messages = {m.name: m for m in database.messages}
    for table, names in (("messages", set(config.messages)), ("constants", {m for m, _ in config.constants})):
        unknown = sorted(names - set(messages))
        if unknown:
            raise ConfigError(f"{where}: rest_bus.{table} names message {unknown[0]}, which the DBC does not have")
    for message_name, signal_name in config.constants:
        if signal_name not in {s.name for s in messages[message_name].signals}:
            raise ConfigError(f"{where}: rest_bus.constants names {message_name}.{signal_name}, "
                              "which the DBC does not have")


def _unsendable(message: Message) -> str | None:
    capacity = 64 if message.is_fd else 8
    if message.length > capacity:
        return f"{message.length} bytes do not fit a{'n FD' if message.is_fd else ' classic'} frame ({capacity})"
    if message.is_container:
        return "a container message (AUTOSAR PDUs)"
    return None


def _rest_message(database: Database, path: Path, message: Message, timing: Timing, options: MessageOptions,
                  config: RestBusConfig, default_checksum: Callable | None) -> RestMessage:
    where = f"rest bus from {path.name}: message {message.name}"
    values = start_values(database, message)
    for (message_name, signal_name), value in config.constants.items():
        if message_name == message.name:
            values[signal_name] = value
    if options.e2e_profile is not None:
        assert options.data_id is not None, "parse_rest_bus takes a profile with its data ID"
        encoder: PlainEncoder | E2EEncoder = E2EEncoder(profile_codec(message, options.e2e_profile, options.data_id))
    elif e2e_data_id(database, message) is not None:
        encoder = E2EEncoder(build_protected(database, message, path.name))
    else:
        counter = find_signal(database, message, "MessageCounter", config.counter)
        if options.counter is not None:
            counter = next((s for s in message.signals if s.name == options.counter), None)
            if counter is None:
                raise ConfigError(f"{where}: counter {options.counter} is no signal of it")
        hook = default_checksum if options.checksum is None else load_hook(options.checksum, f"{where}: checksum",
                                                                           config.base)
        checksum = find_signal(database, message, "MessageChecksum", config.checksum_signal) if hook else None
        encoder = PlainEncoder(message, counter, checksum, hook)
    hook_function = None if options.hook is None else load_hook(options.hook, f"{where}: hook", config.base)
    made = RestMessage(message.name, message.frame_id, message.is_extended_frame, message.is_fd, message.length,
                       timing, encoder, values, inactive_values(database, message), hook_function)
    try:
        encoder.encode(values)
    except HookFailed as exc:
        raise ConfigError(f"{where}: {exc}") from None
    except HydrahilError as exc:
        raise Unencodable(str(exc)) from None
    except Exception as exc:  # cantools raises several unrelated types
        raise Unencodable(f"cantools cannot encode its start values: {cantools_text(exc)}") from None
    if hook_function is not None:
        _check_hook(made, hook_function, where, options.hook or "")
    encoder.reset()   # the trial encode above counted
    return made


def _check_hook(message: RestMessage, hook: Callable, where: str, text: str) -> None:
    """Call ``hook`` once at time 0 on the start values: a hook that fails is refused before the run."""
    try:
        returned = hook(0.0, dict(message.values))
    except Exception as exc:  # the user's function
        raise ConfigError(f"{where}: hook {text} failed at time 0: {type(exc).__name__}: {exc}") from None
    if not isinstance(returned, dict):
        raise ConfigError(f"{where}: hook {text} returned {type(returned).__name__}, not a dict of signals")
    unknown = sorted(set(returned) - set(message.values))
    if unknown:
        raise ConfigError(f"{where}: hook {text} returned signal(s) {', '.join(unknown)} the message does not have")
    bad = [name for name, value in returned.items()
           if isinstance(value, bool) or not isinstance(value, (int, float))]
    if bad:
        raise ConfigError(f"{where}: hook {text} returned {bad[0]} = {returned[bad[0]]!r}, not a number")
