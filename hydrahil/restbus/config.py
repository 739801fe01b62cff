"""The ``[rest_bus]`` table of a binding file (or made in code): what the rest bus sends, and how.

::

    [rest_bus]
    enabled = true                # optional: false keeps the table but sends no rest bus
    dbc = "vehicle.dbc"           # optional: the DBC of the rest bus (default: the binding's)
    nodes = ["ENGINE", "DISPLAY"] # optional: emulate only these sending nodes (BU_)
    leave_out = ["GATEWAY"]       # optional: sending nodes not emulated
    ecu = ["VCM"]                 # optional: nodes of the ECU under test (never emulated; the
                                  # senders of the command messages always are)
    default_cycle_ms = 100        # optional: cycle of messages the DBC gives none
    counter = "(?i)alive"         # optional: pattern of rolling counter signals
    checksum = "mychecks:xor8"    # optional: checksum hook, function(data) -> int
    checksum_signal = "(?i)chk$"  # optional: pattern of checksum signals

    [rest_bus.constants]          # signals sent at a fixed value [DBC units]
    "EEC1.EngineSpeed" = 1200

    [rest_bus.messages.EEC1]      # per message, all optional
    cycle_ms = 20
    send_type = "cyclic"          # cyclic, on-change, cyclic-if-active, cyclic+on-change
    hook = "engine:speed"         # function(time, signals) -> signals
    e2e_profile = 1               # AUTOSAR profile (1, 2 or 5) with data_id, in place of the DBC's
    data_id = 0x0123
    counter = "EEC1_Alive"        # the counter signal by name
    checksum = "mychecks:xor8"
    leave_out = true

    [rest_bus.faults]             # per sending node: faults as --fault writes them
    ENGINE = ["drop:2:1", "delay:5:2:ms=30"]
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydrahil.errors import ConfigError
from hydrahil.faults.spec import FaultSpec, parse_fault
from hydrahil.restbus.protection import CHECKSUM_PATTERN, COUNTER_PATTERN
from hydrahil.restbus.timing import check_send_type

#: The frame faults a rest-bus node takes (the others act on a plant or its E2E state).
NODE_FAULTS = ("drop", "delay", "duplicate", "bad-crc", "wrong-dlc", "bus-off")
_KEYS = {"dbc", "nodes", "leave_out", "ecu", "default_cycle_ms", "counter", "checksum", "checksum_signal",
         "constants", "messages", "faults", "enabled"}
_MESSAGE_KEYS = {"cycle_ms", "send_type", "hook", "e2e_profile", "data_id", "counter", "checksum", "leave_out"}
_OPTION_PROFILES = (1, 2, 5)


@dataclass(frozen=True)
class MessageOptions:
    """The ``[rest_bus.messages.NAME]`` entry of one message (None: as the DBC says)."""

    cycle_ms: float | None = None
    send_type: str | None = None
    hook: str | None = None
    e2e_profile: int | None = None
    data_id: int | None = None
    counter: str | None = None
    checksum: str | None = None
    leave_out: bool = False


@dataclass(frozen=True)
class RestBusConfig:
    """What the rest bus sends and how (see the module docstring); the defaults send every message.

    Attributes
    ----------
    base : Path or None
        Folder relative paths (DBC, hook files) are taken from: the binding file's.
    constants : dict
        (message, signal) -> value [DBC units].
    faults : dict
        Sending node -> its faults.
    """

    dbc: Path | None = None
    nodes: tuple[str, ...] | None = None
    leave_out: tuple[str, ...] = ()
    ecu: tuple[str, ...] = ()
    default_cycle_ms: float | None = None
    counter: str = COUNTER_PATTERN
    checksum: str | None = None
    checksum_signal: str = CHECKSUM_PATTERN
    constants: dict[tuple[str, str], float] = field(default_factory=dict)
    messages: dict[str, MessageOptions] = field(default_factory=dict)
    faults: dict[str, tuple[FaultSpec, ...]] = field(default_factory=dict)
    base: Path | None = None


def _names(value: object, where: str) -> tuple[str, ...]:
    if not (isinstance(value, list) and all(isinstance(n, str) for n in value)):
        raise ConfigError(f"{where} must be a list of names, got {value!r}")
    return tuple(value)


def _pattern(value: object, where: str) -> str:
    if not isinstance(value, str):
        raise ConfigError(f"{where} must be a regular expression, got {value!r}")
    try:
        re.compile(value)
    except re.error as exc:
        raise ConfigError(f"{where}: {value!r} is no regular expression: {exc}") from None
    return value


def _cycle(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 1 <= value <= 65535 \
            or value != int(value):
        raise ConfigError(f"{where} must be a whole number of ms, 1..65535, got {value!r}")
    return float(value)


def parse_rest_bus(table: object, where: str, base: Path | None = None) -> RestBusConfig:
    """The :class:`RestBusConfig` of a ``[rest_bus]`` table; any problem is one :class:`ConfigError`."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: [rest_bus] must be a table")
    unknown = sorted(set(table) - _KEYS)
    if unknown:
        raise ConfigError(f"{where}: [rest_bus] has unknown key(s) {', '.join(unknown)} "
                          f"(expected {', '.join(sorted(_KEYS))})")
    here = f"{where}: rest_bus"
    if not isinstance(table.get("enabled", True), bool):
        raise ConfigError(f"{here}.enabled must be true or false, got {table['enabled']!r}")
    dbc = table.get("dbc")
    if dbc is not None and not isinstance(dbc, str):
        raise ConfigError(f"{here}.dbc must be a file name, got {dbc!r}")
    options: dict[str, Any] = {}
    for key in ("nodes", "leave_out", "ecu"):
        if key in table:
            options[key] = _names(table[key], f"{here}.{key}")
    if "default_cycle_ms" in table:
        options["default_cycle_ms"] = _cycle(table["default_cycle_ms"], f"{here}.default_cycle_ms")
    for key in ("counter", "checksum_signal"):
        if key in table:
            options[key] = _pattern(table[key], f"{here}.{key}")
    if "checksum" in table:
        options["checksum"] = _hook_text(table["checksum"], f"{here}.checksum")
    constants = {}
    entries = table.get("constants", {})
    if not isinstance(entries, dict):
        raise ConfigError(f"{here}.constants must be a table of \"MESSAGE.SIGNAL\" = number")
    for target, value in entries.items():
        message, dot, signal = target.partition(".")
        if not (dot and message and signal) or isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{here}.constants wants \"MESSAGE.SIGNAL\" = number, got {target!r} = {value!r}")
        constants[message, signal] = float(value)
    messages = {}
    entries = table.get("messages", {})
    if not isinstance(entries, dict):
        raise ConfigError(f"{here}.messages must hold one table per message")
    for name, entry in entries.items():
        messages[name] = _message_options(entry, f"{here}.messages.{name}")
    faults = {}
    entries = table.get("faults", {})
    if not isinstance(entries, dict):
        raise ConfigError(f"{here}.faults must map a node to a list of faults")
    for node, texts in entries.items():
        faults[node] = tuple(node_fault(text, f"{here}.faults.{node}") for text in _names(texts, f"{here}.faults.{node}"))
    return RestBusConfig(dbc=None if dbc is None else (base / dbc if base is not None else Path(dbc)),
                         constants=constants, messages=messages, faults=faults, base=base, **options)


def node_fault(text: str, where: str) -> FaultSpec:
    """A rest-bus node's fault ``KIND:START:DURATION[:options]``: a frame fault of :data:`NODE_FAULTS`."""
    spec = parse_fault(text)
    if spec.kind not in NODE_FAULTS:
        raise ConfigError(f"{where}: fault {text!r}: a rest-bus node takes {', '.join(NODE_FAULTS)}, not {spec.kind}")
    return spec


def _hook_text(value: object, where: str) -> str:
    if not isinstance(value, str) or ":" not in value.strip(":"):
        raise ConfigError(f"{where} must be \"module:function\" or \"file.py:function\", got {value!r}")
    return value


def _message_options(entry: object, where: str) -> MessageOptions:
    if not isinstance(entry, dict):
        raise ConfigError(f"{where} must be a table")
    unknown = sorted(set(entry) - _MESSAGE_KEYS)
    if unknown:
        raise ConfigError(f"{where} has unknown key(s) {', '.join(unknown)} (expected {', '.join(sorted(_MESSAGE_KEYS))})")
    values: dict = {}
    if "cycle_ms" in entry:
        values["cycle_ms"] = _cycle(entry["cycle_ms"], f"{where}.cycle_ms")
    if "send_type" in entry:
        values["send_type"] = check_send_type(entry["send_type"], where)
    for key in ("hook", "checksum"):
        if key in entry:
            values[key] = _hook_text(entry[key], f"{where}.{key}")
    if "counter" in entry:
        if not isinstance(entry["counter"], str):
            raise ConfigError(f"{where}.counter must be a signal name, got {entry['counter']!r}")
        values["counter"] = entry["counter"]
    if "leave_out" in entry:
        if not isinstance(entry["leave_out"], bool):
            raise ConfigError(f"{where}.leave_out must be true or false")
        values["leave_out"] = entry["leave_out"]
    if ("e2e_profile" in entry) != ("data_id" in entry):
        raise ConfigError(f"{where}: e2e_profile and data_id go together")
    if "e2e_profile" in entry:
        profile, data_id = entry["e2e_profile"], entry["data_id"]
        if profile not in _OPTION_PROFILES or isinstance(profile, bool):
            raise ConfigError(f"{where}.e2e_profile must be one of {', '.join(map(str, _OPTION_PROFILES))}, "
                              f"got {profile!r}")
        limit = 0xFF if profile == 2 else 0xFFFF
        if isinstance(data_id, bool) or not isinstance(data_id, int) or not 0 <= data_id <= limit:
            raise ConfigError(f"{where}.data_id must be 0..{limit} for profile {profile}, got {data_id!r}")
        values.update(e2e_profile=profile, data_id=data_id)
    return MessageOptions(**values)
