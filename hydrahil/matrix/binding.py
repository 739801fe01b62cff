"""A binding file: the model's signals mapped onto messages and signals of any DBC.

::

    dbc = "foreign_cylinder.dbc"            # optional, relative to this file (--dbc overrides)

    [signals]                               # model signal = "MESSAGE.SIGNAL" of the DBC
    PistonPosition = "CYL_POS.Position"     # mm in the DBC, m in the model
    ValveCommand   = "VALVE_CMD.SpoolSetpoint"

    [constants]                             # optional: unbound DBC signals sent at a fixed value
    "VALVE_CMD.Enable" = 1

    [units]                                 # optional: the unit of a DBC signal whose own is
    "PUMP_CMD.Setpoint" = "rpm"             # ambiguous or missing ("rpm/psi", "")

    [messages]                              # all optional
    sensor = ["CYL_POS", "CYL_PRESS"]       # default: the messages of the plant's signals
    command = ["VALVE_CMD"]                 # default: the messages of the controller's signals
    plant_status = "DRIVE_STATUS"           # default: none (the plant sends no status)
    controller_status = "ECU_STATUS"        # default: none

    [rest_bus]                              # optional: the DBC's other messages sent by a rest
                                            # bus (hydrahil.restbus.config)
    [fmu]                                   # optional: an FMU is the plant (:class:`FmuTable`)
    file = "cylinder.fmu"                   # relative to this file (--fmu overrides)
    inputs = { ValveCommand = "u", supply_pressure = "p_s" }     # role = FMU variable
    outputs = { PistonPosition = "x", PressureA = "p_a" }       # sensor signal = FMU variable
    parameters = { m = 12.3 }               # FMU parameters by name, the FMU's units
    start = { x0 = 0.0 }                    # start values by name

Bind only what the device has: a model signal the chosen law needs
(:meth:`~hydrahil.drives.Drive.signals_needed`) and the binding leaves unbound is refused;
one the law does not need may stay unbound (:attr:`BoundMatrix.unbound`: the plant does
not send it). A DBC message that fails cantools' strict check is refused only when the
binding uses it (:attr:`BoundMatrix.warnings` names each other one).

A :class:`BoundMatrix` is the DBC seen through a binding: every message the binding
uses, keyed by its DBC name, encoding and decoding the model's names in the model's
units (the contract's, :class:`~hydrahil.matrix.contract.SignalContract`). Units convert
through :mod:`hydrahil.matrix.units`; scale, offset, range and cycle time are the DBC's.
A message with the E2E profile-2 attributes is protected, one without is not (its
staleness shows by receive timeout only; :attr:`BoundMatrix.unprotected` lists them).
DBC signals the binding does not name are sent at their ``[constants]`` value, else at a
value of that name the node offers (e.g. a status count), else at the value nearest 0 in
their range, and decoded under their DBC names.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from cantools.database.can import Database, Signal

from hydrahil.errors import ConfigError, DbcError
from hydrahil.matrix.codec import MatrixCodec, MessageCodec, broken_messages, load_database, non_strict_warning
from hydrahil.matrix.contract import SignalContract
from hydrahil.matrix.topology import Topology, parse_topology
from hydrahil.matrix.units import UnitError, factor_to

#: Largest binding file read [bytes].
BINDING_SIZE_LIMIT = 1024 * 1024
_MESSAGE_KEYS = {"sensor", "command", "plant_status", "controller_status"}
_FMU_KEYS = {"file", "interface", "inputs", "outputs", "parameters", "start", "max_step"}
#: ``[fmu] interface`` values and the FMI interface each names.
FMU_INTERFACES = {"co-simulation": "CoSimulation", "model-exchange": "ModelExchange"}


@dataclass(frozen=True)
class FmuTable:
    """The ``[fmu]`` table of a binding: an FMU as the plant (:mod:`hydrahil.plants.fmu`).

    Attributes
    ----------
    file : Path or None
        The FMU, resolved against the binding's directory (None: ``--fmu`` gives it).
    inputs : dict of str to str
        Role -> FMU input: a command signal of the model, ``load_force`` or ``supply_pressure``.
    outputs : dict of str to str
        Sensor signal of the model -> FMU variable it samples.
    parameters, start : dict of str to float
        Values set by FMU variable name before initialisation (the FMU's units).
    max_step : float or None
        Largest substep [s] of a model-exchange FMU's fixed-step integrator (None: 1e-4 s).
    interface : {"CoSimulation", "ModelExchange"} or None
        The interface to run (None: co-simulation where the FMU has it).
    """

    file: Path | None = None
    inputs: dict[str, str] = field(default_factory=dict)
    outputs: dict[str, str] = field(default_factory=dict)
    parameters: dict[str, float] = field(default_factory=dict)
    start: dict[str, float] = field(default_factory=dict)
    max_step: float | None = None
    interface: str | None = None


def _fmu_table(path: Path, table: object) -> FmuTable | None:
    """The ``[fmu]`` table of binding ``path`` (None when it has none); a :class:`ConfigError` when malformed."""
    if table is None:
        return None
    where = f"binding {path}: [fmu]"
    if not isinstance(table, dict) or set(table) - _FMU_KEYS:
        raise ConfigError(f"{where} takes {', '.join(sorted(_FMU_KEYS))}")
    file = table.get("file")
    if file is not None and not isinstance(file, str):
        raise ConfigError(f"{where} file must be a file name, got {file!r}")
    names = {}
    for key in ("inputs", "outputs"):
        names[key] = table.get(key, {})
        if not (isinstance(names[key], dict) and all(isinstance(v, str) for v in names[key].values())):
            raise ConfigError(f"{where} {key} wants role = \"FMU variable\"")
    values = {}
    for key in ("parameters", "start"):
        values[key] = table.get(key, {})
        if not (isinstance(values[key], dict) and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                      for v in values[key].values())):
            raise ConfigError(f"{where} {key} wants NAME = number")
    max_step = table.get("max_step")
    if max_step is not None and (isinstance(max_step, bool) or not isinstance(max_step, (int, float))
                                 or not 0.0 < max_step <= 0.1):
        raise ConfigError(f"{where} max_step must be > 0 and <= 0.1 s, got {max_step!r}")
    interface = table.get("interface")
    if interface is not None and interface not in FMU_INTERFACES:
        raise ConfigError(f"{where} interface must be {' or '.join(FMU_INTERFACES)}, got {interface!r}")
    return FmuTable(None if file is None else path.parent / file, dict(names["inputs"]), dict(names["outputs"]),
                    {k: float(v) for k, v in values["parameters"].items()},
                    {k: float(v) for k, v in values["start"].items()},
                    None if max_step is None else float(max_step), FMU_INTERFACES.get(interface or ""))


@dataclass(frozen=True)
class Binding:
    """The content of a binding file (see the module docstring).

    Attributes
    ----------
    path : Path or None
        The file (None for a binding made in code).
    dbc : Path or None
        The DBC the file names, resolved against the file's directory.
    signals : dict
        Model signal name -> (message name, signal name) in the DBC.
    sensor_messages, command_messages : tuple of str, or None
        Roles given in ``[messages]``; None: from the bound signals' senders.
    plant_status, controller_status : str or None
        Status messages; None: the node sends none.
    """

    path: Path | None = None
    dbc: Path | None = None
    signals: dict[str, tuple[str, str]] = field(default_factory=dict)
    sensor_messages: tuple[str, ...] | None = None
    command_messages: tuple[str, ...] | None = None
    plant_status: str | None = None
    controller_status: str | None = None
    constants: dict[tuple[str, str], float] = field(default_factory=dict)
    #: (message, signal) -> unit of that DBC signal, in place of the DBC's own.
    units: dict[tuple[str, str], str] = field(default_factory=dict)
    #: The drive split into devices (:mod:`hydrahil.matrix.topology`); None: one plant node.
    topology: Topology | None = None
    #: The ``[rest_bus]`` table as written (read by :mod:`hydrahil.restbus.config`); None: none.
    rest_bus: dict | None = None
    #: An FMU as the plant (the ``[fmu]`` table); None: the drive's own plant.
    fmu: FmuTable | None = None


def load_binding(path: str | Path) -> Binding:
    """Read a binding file; any problem is one :class:`ConfigError` naming the file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"binding file not found: {path}")
    if path.stat().st_size > BINDING_SIZE_LIMIT:
        raise ConfigError(f"binding {path}: larger than {BINDING_SIZE_LIMIT // 1024} KiB")
    try:
        content = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"binding {path}: not TOML: {str(exc).splitlines()[0]}") from None
    unknown = set(content) - {"dbc", "signals", "messages", "constants", "units", "topology", "device", "rest_bus",
                              "fmu"}
    if unknown:
        raise ConfigError(f"binding {path}: unknown key(s) {', '.join(sorted(unknown))} "
                          "(expected dbc, [signals], [constants], [units], [messages], [topology], [[device]], "
                          "[rest_bus], [fmu])")
    dbc = content.get("dbc")
    if dbc is not None and not isinstance(dbc, str):
        raise ConfigError(f"binding {path}: dbc must be a file name, got {dbc!r}")
    signals = {}
    table = content.get("signals", {})
    if not isinstance(table, dict) or not table:
        raise ConfigError(f"binding {path}: [signals] must map model signals to \"MESSAGE.SIGNAL\"")
    for name, target in table.items():
        message, dot, signal = target.partition(".") if isinstance(target, str) else ("", "", "")
        if not (dot and message and signal):
            raise ConfigError(f"binding {path}: {name} = {target!r} is not \"MESSAGE.SIGNAL\"")
        signals[name] = (message, signal)
    constants = {}
    table = content.get("constants", {})
    for target, value in (table.items() if isinstance(table, dict) else [("", None)]):
        message, dot, signal = target.partition(".")
        if not (dot and message and signal) or isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"binding {path}: [constants] wants \"MESSAGE.SIGNAL\" = number, "
                              f"got {target!r} = {value!r}")
        constants[message, signal] = float(value)
    units = {}
    table = content.get("units", {})
    for target, unit in (table.items() if isinstance(table, dict) else [("", None)]):
        message, dot, signal = target.partition(".")
        if not (dot and message and signal) or not isinstance(unit, str):
            raise ConfigError(f"binding {path}: [units] wants \"MESSAGE.SIGNAL\" = \"unit\", "
                              f"got {target!r} = {unit!r}")
        units[message, signal] = unit
    messages = content.get("messages", {})
    if not isinstance(messages, dict) or set(messages) - _MESSAGE_KEYS:
        raise ConfigError(f"binding {path}: [messages] takes {', '.join(sorted(_MESSAGE_KEYS))}")
    roles = {}
    for key in ("sensor", "command"):
        names = messages.get(key)
        if names is not None and not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
            raise ConfigError(f"binding {path}: messages.{key} must be a list of message names")
        roles[key] = None if names is None else tuple(names)
    for key in ("plant_status", "controller_status"):
        if key in messages and not isinstance(messages[key], str):
            raise ConfigError(f"binding {path}: messages.{key} must be one message name")
    topology = parse_topology(f"binding {path}", content.get("topology"), content.get("device"))
    return Binding(path, None if dbc is None else (path.parent / dbc), signals, roles["sensor"], roles["command"],
                   messages.get("plant_status"), messages.get("controller_status"), constants, units, topology,
                   content.get("rest_bus"), _fmu_table(path, content.get("fmu")))


@dataclass(frozen=True)
class BoundSignal:
    """One signal as the model sees it: its name and unit, the DBC's field in the model's unit.

    ``scale`` is the DBC resolution and ``minimum``/``maximum`` the DBC range, converted
    to ``unit``; ``factor`` turns a model value into the DBC's unit.
    """

    name: str
    message: str
    dbc_signal: str
    unit: str
    dbc_unit: str
    factor: float
    scale: float
    minimum: float | None
    maximum: float | None


class BoundMessageCodec:
    """A message codec (protected or not) that speaks the model's names and units."""

    def __init__(self, inner: MessageCodec, signals: list[BoundSignal], passthrough: dict[str, float]):
        self.inner = inner
        self.message = inner.message
        self.name, self.frame_id, self.length = inner.name, inner.frame_id, inner.length
        self.is_extended_id, self.is_fd, self.cycle_s = inner.is_extended_id, inner.is_fd, inner.cycle_s
        self.protected = inner.protected
        self.saturations = inner.saturations
        self.fallback_reason = inner.fallback_reason
        self.bound = signals
        #: Unbound DBC signal -> value sent when the node offers none [DBC units].
        self.passthrough = passthrough
        self.signal_names = tuple(s.name for s in signals)
        self._to_dbc = [(s.name, s.dbc_signal, s.factor) for s in signals]
        self._to_model = [(s.dbc_signal, s.name, 1.0 / s.factor) for s in signals]

    @property
    def data_id(self) -> int:
        """E2E data ID of a protected message."""
        return self.inner.data_id

    @property
    def profile(self) -> int:
        """E2E profile of a protected message."""
        return self.inner.profile

    def protect(self, payload: bytearray, counter: int) -> None:
        """Counter and CRC of the message's E2E profile into ``payload``, in place."""
        self.inner.protect(payload, counter)

    def counter_of(self, payload: bytes | bytearray) -> int:
        """The alive counter a payload of this message carries."""
        return self.inner.counter_of(payload)

    def encode(self, values: dict[str, float]) -> bytes:
        """``values`` [model units, model names] into a payload (saturated at the DBC range)."""
        data = {name: values.get(name, fill) for name, fill in self.passthrough.items()}
        for name, dbc_name, factor in self._to_dbc:
            data[dbc_name] = values[name] * factor
        return self.inner.encode(data)

    def decode(self, data: bytes) -> dict[str, float]:
        """A checked payload as model names and units (unbound signals under their DBC names)."""
        raw = self.inner.decode(data)
        values = {name: raw[name] for name in self.passthrough}
        for dbc_name, name, factor in self._to_model:
            values[name] = raw[dbc_name] * factor
        return values

    def receiver(self):
        """A fresh receive-side check (E2E profile 2, or length only when unprotected)."""
        return self.inner.receiver()


class BoundMatrix(MatrixCodec):
    """The messages of a DBC a :class:`Binding` uses, speaking the model's names and units.

    Parameters
    ----------
    path : str or Path
        The DBC.
    binding : Binding
    contract : tuple of SignalContract
        The model's signals (name, sender, unit).
    database : cantools Database, optional
        Already loaded from ``path``.
    needed : tuple of str, optional
        The model signals the run cannot do without (:meth:`~hydrahil.drives.Drive.signals_needed`
        of its law); None: every one of ``contract``.
    law : str, optional
        The law that needs them, named in the refusal.
    alternatives : tuple of str
        The drive's laws whose needs the binding does bind, offered in the refusal.

    Attributes
    ----------
    sensor_messages, command_messages : tuple of str
    plant_status, controller_status : str or None
    signals : dict
        Model name -> :class:`BoundSignal` of every bound signal.
    unbound : tuple of str
        Model signals of ``contract`` the binding leaves unbound (not needed; never sent).
    warnings : tuple of str
        One per DBC message that fails cantools' strict check (none of them is bound).
    """

    def __init__(self, path: str | Path, binding: Binding, contract: tuple[SignalContract, ...],
                 database: Database | None = None, needed: tuple[str, ...] | None = None,
                 law: str | None = None, alternatives: tuple[str, ...] = ()):
        path = Path(path)
        database = load_database(path) if database is None else database
        where = f"{path.name} through {binding.path.name if binding.path else 'the binding'}"
        units = {c.name: c.unit for c in contract}
        check_needed(where, binding, contract, needed, law, alternatives)
        self.unbound = tuple(c.name for c in contract if c.name not in binding.signals)
        self._unbound_units = {c.name: c.unit for c in contract if c.name in self.unbound}
        self.signals: dict[str, BoundSignal] = {}
        for name, (message_name, signal_name) in binding.signals.items():
            self.signals[name] = bind_signal(database, where, name, message_name, signal_name, units.get(name),
                                             binding.units.get((message_name, signal_name)))
        bound_contract = [item for item in contract if item.name in self.signals]
        by_sender: dict[str, list[str]] = {"plant": [], "controller": []}
        for item in bound_contract:
            message = self.signals[item.name].message
            if message not in by_sender[item.sender]:
                by_sender[item.sender].append(message)
        self.sensor_messages = binding.sensor_messages or tuple(by_sender["plant"])
        self.command_messages = binding.command_messages or tuple(by_sender["controller"])
        self.plant_status, self.controller_status = binding.plant_status, binding.controller_status
        self.topology = binding.topology
        #: The binding's ``[rest_bus]`` table (None: none) and the file it is in.
        self.rest_bus, self.binding_path = binding.rest_bus, binding.path
        #: The binding's ``[fmu]`` table (None: the drive's own plant).
        self.fmu = binding.fmu
        if self.topology is not None:
            self.topology.check(where, self.sensor_messages)
        for item in bound_contract:
            roles = self.sensor_messages if item.sender == "plant" else self.command_messages
            if self.signals[item.name].message not in roles:
                raise DbcError(f"{where}: {item.name} travels in {self.signals[item.name].message}, which is not "
                               f"a {'sensor' if item.sender == 'plant' else 'command'} message of the binding")
        targets = [(s.message, s.dbc_signal) for s in self.signals.values()]
        twice = sorted({t for t in targets if targets.count(t) > 1})
        if twice:
            raise DbcError(f"{where}: {'.'.join(twice[0])} is bound to more than one model signal")
        used = [*self.sensor_messages, *self.command_messages,
                *(m for m in (self.plant_status, self.controller_status) if m)]
        repeated = sorted({m for m in used if used.count(m) > 1})
        if repeated:
            raise DbcError(f"{where}: message {repeated[0]} has more than one role (sensor, command, status)")
        broken = broken_messages(database)
        for name in used:
            if name in broken:
                raise DbcError(f"{where}: bound {non_strict_warning(name, broken[name])}")
            _check_message(database, where, name)
        self.warnings = tuple(f"{path.name}: {non_strict_warning(name, reason)}" for name, reason in broken.items())
        for (message_name, signal_name) in binding.units:
            if (message_name, signal_name) not in targets:
                raise DbcError(f"{where}: [units] {message_name}.{signal_name} is no bound signal")
        for message_name, signal_name in binding.constants:
            if message_name not in used or signal_name not in database.get_message_by_name(message_name).signal_tree:
                raise DbcError(f"{where}: constant {message_name}.{signal_name} is no signal of a bound message")
        super().__init__(path, database, messages=used, allow_unprotected=True)
        inner = dict(self.by_name)
        self.by_name, self.by_id = {}, {}
        for name in used:
            codec = inner[name]
            bound = [s for s in self.signals.values() if s.message == name]
            taken = {s.dbc_signal for s in bound}
            payload = [s for s in codec.message.signals if s.name in codec.signal_names and s.name not in taken]
            wrapped = BoundMessageCodec(codec, bound, {s.name: binding.constants.get((name, s.name), _nearest_zero(s))
                                                       for s in payload})
            self.by_name[name] = wrapped  # type: ignore[assignment]
            self.by_id[codec.frame_id, codec.is_extended_id] = wrapped  # type: ignore[assignment]

    def signal(self, name: str) -> BoundSignal | Signal:  # type: ignore[override]  # duck-types Signal: scale, range, unit
        """The :class:`BoundSignal` of model signal ``name`` (a passthrough signal: the DBC's; an
        unbound model signal: its model unit, no message, no range)."""
        if name in self.signals:
            return self.signals[name]
        if name in self._unbound_units:
            unit = self._unbound_units[name]
            return BoundSignal(name, "", "", unit, "", 1.0, 0.0, None, None)
        return super().signal(name)


def check_needed(where: str, binding: Binding, contract: tuple[SignalContract, ...],
                 needed: tuple[str, ...] | None, law: str | None = None, alternatives: tuple[str, ...] = ()) -> None:
    """A :class:`DbcError` naming every model signal of ``needed`` (None: all of ``contract``)
    that ``binding`` leaves unbound, the ``law`` that needs them and the ``alternatives``
    (laws that do without them)."""
    wanted = [c.name for c in contract] if needed is None else needed
    missing = [c for c in contract if c.name in wanted and c.name not in binding.signals]
    if not missing:
        return
    names = ", ".join(f"{c.name} ({c.sender}, {c.unit})" for c in missing)
    plural = len(missing) > 1
    them = "them" if plural else "it"
    text = f"{where}: model signal{'s' if plural else ''} {names} {'have' if plural else 'has'} no binding"
    bind = f"bind {them} to the DBC signal{'s that carry' if plural else ' that carries'} {them}"
    if law is None:
        raise DbcError(f"{text}: {bind}")
    offer = (f", or choose a law that does without {them}: --law {' or '.join(alternatives)}" if alternatives
             else f" (no law of the model does without {them})")
    raise DbcError(f"{text}, and law {law} needs {them}: {bind}{offer}")


def bind_signal(database: Database, where: str, name: str, message_name: str, signal_name: str,
                model_unit: str | None, dbc_unit: str | None = None) -> BoundSignal:
    """``name`` bound to ``message_name.signal_name`` of ``database``, converted to ``model_unit``.

    ``dbc_unit`` (the binding's ``[units]``) stands for the DBC signal's own unit. A
    :class:`DbcError` (prefixed ``where``) when the DBC lacks it, it is multiplexed, or
    its unit does not convert (``model_unit`` None: not a model signal, taken in the DBC's unit).
    """
    try:
        message = database.get_message_by_name(message_name)
    except KeyError:
        raise DbcError(f"{where}: {name} is bound to message {message_name}, which the DBC does not have") from None
    try:
        signal = message.get_signal_by_name(signal_name)
    except KeyError:
        raise DbcError(f"{where}: {name} is bound to {message_name}.{signal_name}, "
                       f"which the DBC does not have") from None
    if signal.multiplexer_ids or signal.is_multiplexer:
        raise DbcError(f"{where}: {name} is bound to the multiplexed signal {message_name}.{signal_name}")
    dbc_unit = (signal.unit or "") if dbc_unit is None else dbc_unit
    unit = dbc_unit if model_unit is None else model_unit  # not a model signal: taken as it is
    try:
        to_model = 1.0 if model_unit is None else factor_to(dbc_unit, unit, f"signal {name} ({message_name}.{signal_name})")
    except UnitError as exc:
        raise DbcError(f"{where}: {exc}") from None

    def converted(value):
        return None if value is None else value * to_model
    low, high = converted(signal.minimum), converted(signal.maximum)
    if low is not None and high is not None and to_model < 0:
        low, high = high, low
    return BoundSignal(name, message_name, signal_name, unit, dbc_unit, 1.0 / to_model,
                       abs(signal.scale * to_model), low, high)


def _check_message(database: Database, where: str, name: str) -> None:
    try:
        message = database.get_message_by_name(name)
    except KeyError:
        raise DbcError(f"{where}: message {name} is not in the DBC") from None
    if not message.cycle_time:
        raise DbcError(f"{where}: message {name} has no cycle time (GenMsgCycleTime)")
    capacity = 64 if message.is_fd else 8
    if message.length > capacity:
        raise DbcError(f"{where}: message {name} has {message.length} bytes, more than its frame carries ({capacity})")
    if message.is_multiplexed():
        raise DbcError(f"{where}: message {name} is multiplexed; bound messages are plain cyclic ones")


def _nearest_zero(signal: Signal) -> float:
    """The value nearest 0 in the signal's DBC range [DBC units]."""
    low = -float("inf") if signal.minimum is None else signal.minimum
    high = float("inf") if signal.maximum is None else signal.maximum
    return float(min(max(0.0, low), high))
