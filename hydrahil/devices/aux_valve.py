"""An ISO 11783-7 auxiliary valve section as a J1939 device of its own.

Section n (0..3 in ``dbc/iso11783_aux_valves.dbc``) claims its address (default
0x70 + n), takes AVnnC (PGN 0xFE30 + n) from any source and sends, every
``status_period_s`` on its own clock, AVnnEF (0xFE10 + n: the flows it estimates, state,
fail-safe mode, limit status, exit/reason code) and AVnnMF (0xFE20 + n: measured flows,
port and return pressures, limit status), plus DM1 (:class:`~hydrahil.bus.j1939_ecu.J1939Ecu`).

The command is a request the valve may refuse:

- a port flow over 100 % or a valve state other than block, extend, retract, float or
  *don't care* (the state stays) is refused (exit/reason code 6 *remote command out of
  range*, DTC on the command); the flow is the standard-resolution one (0.4 %/bit);
- while active (not block) the command must repeat: after ``command_timeout_s`` without
  one (default 250 ms: two lost 100 ms repetitions) the valve takes its fail-safe mode,
  the last one commanded (block: no flow; float: both ports to the tank), reports exit
  code 5 *remote command timeout* with a DTC, and stays there, latched, until a command
  in state *block* arrives (the operator's return to neutral); it then follows commands
  again.

What flows comes from ``flow(signed_command_percent, floating, now) -> SectionReading``:
a machine hydraulics model plugs in there; :class:`LaggedSection` (a first-order lag
on fixed pressures) is the default. Faults (:data:`FAULT_KINDS`): a stuck spool
(``stuck-spool``) freezes the flow where it was and reports limit status 6
*non-recoverable fault*; a lost command (``lost-command``) never reaches the section (the
DTC is that of the timeout it then detects while active); a leaking compensator
(``leaking-compensator``: its hydraulics pass more flow than commanded) is reported with
its DTC (flow above normal) while the flow model carries its effect.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any

import cantools

from hydrahil.bus import j1939_diagnostics as dm
from hydrahil.bus.j1939 import Name
from hydrahil.bus.j1939_ecu import J1939Ecu
from hydrahil.bus.j1939_transport import Received
from hydrahil.drives import DBC_DIR
from hydrahil.errors import ConfigError

DBC = DBC_DIR / "iso11783_aux_valves.dbc"
SECTIONS = 4
FIRST_ADDRESS = 0x70
PGN_COMMAND, PGN_ESTIMATED, PGN_MEASURED = 0xFE30, 0xFE10, 0xFE20
STATUS_PRIORITY = 3
#: Valve states (4 bits) and fail-safe modes (2 bits).
BLOCK, EXTEND, RETRACT, FLOAT, DONT_CARE = 0, 1, 2, 3, 15
FAILSAFE_BLOCK, FAILSAFE_FLOAT = 0, 1
#: Limit status (3 bits).
NOT_LIMITED, OPERATOR_LIMITED, LIMITED_HIGH, NON_RECOVERABLE_FAULT = 0, 1, 2, 6
#: Exit/reason codes (6 bits).
NO_REASON, REMOTE_COMMAND_TIMEOUT, REMOTE_COMMAND_OUT_OF_RANGE, FUNCTION_FAULT = 0, 5, 6, 9
COMMAND_TIMEOUT_S = 0.25
#: Fault kind -> its (section parameter, FMI), or None: the section detects it itself (the timeout).
FAULT_KINDS: dict[str, tuple[str, int] | None] = {
    "stuck-spool": dm.FAULT_DTCS["stuck-spool"], "leaking-compensator": ("flow", 16), "lost-command": None}


@dataclass(frozen=True)
class SectionReading:
    """What the section's hydraulics give at one instant.

    Attributes: ``extend_flow_percent`` (out of the extend port, % of rated flow; negative
    into it); ``retract_flow_percent`` (out of the retract port); ``extend_pressure_pa``,
    ``retract_pressure_pa``, ``return_pressure_pa`` [Pa]; ``limited``: the flow asked for
    could not be delivered (the pump at its limit).
    """

    extend_flow_percent: float
    retract_flow_percent: float
    extend_pressure_pa: float = 0.0
    retract_pressure_pa: float = 0.0
    return_pressure_pa: float = 0.0
    limited: bool = False


#: ``flow(signed_command_percent, floating, now) -> SectionReading``.
FlowModel = Callable[[float, bool, float], SectionReading]


class LaggedSection:
    """A flow that follows the command with a first-order lag, on fixed port pressures.

    Parameters
    ----------
    time_constant_s : float
        Lag of the flow behind the command [s].
    load_pressure_pa, return_pressure_pa : float
        Pressure of the port that feeds the load, and of the return [Pa].
    """

    def __init__(self, time_constant_s: float = 0.05, load_pressure_pa: float = 80e5, return_pressure_pa: float = 3e5):
        self.time_constant_s = time_constant_s
        self.load_pressure_pa = load_pressure_pa
        self.return_pressure_pa = return_pressure_pa
        self.flow_percent = 0.0
        self._last: float | None = None

    def __call__(self, command_percent: float, floating: bool, now: float) -> SectionReading:
        dt = 0.0 if self._last is None else max(0.0, now - self._last)
        self._last = now
        target = 0.0 if floating else command_percent
        self.flow_percent += (target - self.flow_percent) * min(1.0, dt / self.time_constant_s)
        feeding = self.load_pressure_pa if not floating else self.return_pressure_pa
        extend_p, retract_p = (feeding, self.return_pressure_pa) if self.flow_percent >= 0 else \
            (self.return_pressure_pa, feeding)
        return SectionReading(self.flow_percent, -self.flow_percent, extend_p, retract_p, self.return_pressure_pa)


@cache
def matrix_messages() -> dict[str, Any]:
    """The cantools messages of the shipped ISO 11783-7 matrix, by name (loaded once, read only)."""
    database = cantools.database.load_file(str(DBC), strict=True)
    return {message.name: message for message in getattr(database, "messages", [])}


def _clipped_raw(value: float, mask: int, scale: float, offset: float) -> int:
    """The raw field of ``mask`` holding ``value`` [DBC unit] by ``scale`` and ``offset``, clipped to it."""
    return min(max(round((value - offset) / scale), 0), mask)


class RawLayout:
    """The fields of one DBC message of little-endian unsigned signals, packed by integer operations.

    Unused and reserved bits are sent as ones (the J1939 convention). A value is turned
    into its raw field by the signal's scale and offset, rounded and clipped to the field.

    Parameters
    ----------
    message : cantools Message
    """

    def __init__(self, message: Any):
        self.length = message.length
        self.fields: dict[str, tuple[int, int, float, float]] = {}
        used = 0
        for signal in message.signals:
            if signal.byte_order != "little_endian" or signal.is_signed or signal.is_float:
                raise ConfigError(f"{message.name}.{signal.name}: not a little-endian unsigned field")
            mask = (1 << signal.length) - 1
            self.fields[signal.name] = (signal.start, mask, signal.scale, signal.offset)
            used |= mask << signal.start
        self.unused = ((1 << 8 * self.length) - 1) & ~used

    def raw(self, name: str, value: float) -> int:
        """The raw field of ``name`` holding ``value`` [DBC unit], clipped to the field."""
        _, mask, scale, offset = self.fields[name]
        return _clipped_raw(value, mask, scale, offset)

    def packer(self, scaled: Sequence[str], raw: Sequence[str] = ()) -> Callable[..., bytes]:
        """``pack(*values)``: the payload of the fields ``scaled`` given in DBC units (made raw as
        :meth:`raw` does), then of the fields ``raw`` given raw; the same bytes as :meth:`pack`.

        Raises
        ------
        ConfigError
            Not every field named once.
        """
        names = [*scaled, *raw]
        if sorted(names) != sorted(self.fields):
            raise ConfigError(f"a packer names every field once: {', '.join(self.fields)}")
        to_scale = [self.fields[name] for name in scaled]
        as_raw = [self.fields[name][:2] for name in raw]
        unused, length, n_scaled = self.unused, self.length, len(to_scale)

        def pack(*values: float) -> bytes:
            word = unused
            for value, (start, mask, scale, offset) in zip(values, to_scale, strict=False):
                raw = round((value - offset) / scale)   # _clipped_raw, inlined: a call per field costs
                word |= (raw if 0 <= raw <= mask else 0 if raw < 0 else mask) << start
            for value, (start, mask) in zip(values[n_scaled:], as_raw, strict=True):
                word |= (int(value) & mask) << start
            return word.to_bytes(length, "little")
        return pack

    def pack(self, raw: dict[str, int]) -> bytes:
        """The payload of raw field values (every field given)."""
        word = self.unused
        for name, (start, mask, _, _) in self.fields.items():
            word |= (raw[name] & mask) << start
        return word.to_bytes(self.length, "little")

    def unpack(self, data: bytes | bytearray) -> dict[str, int]:
        """Raw field values of a payload."""
        word = int.from_bytes(bytes(data[:self.length]), "little")
        return {name: (word >> start) & mask for name, (start, mask, _, _) in self.fields.items()}


class AuxValveNode(J1939Ecu):
    """One auxiliary valve section on the J1939 bus.

    Parameters
    ----------
    section : int
        Valve number n (0..3): the PGNs 0xFE30 + n, 0xFE10 + n, 0xFE20 + n.
    flow : callable, optional
        The section's hydraulics (:data:`FlowModel`); default :class:`LaggedSection`.
    address : int, optional
        Source address (default 0x70 + n).
    period_s : float
        Tick of its own clock [s].
    status_period_s : float
        Cycle of AVnnEF and AVnnMF [s].
    command_timeout_s : float
        Longest wait for the next command while active [s].
    drift_ppm : float
        Clock error [ppm].
    phase_s : float or None
        First tick after start [s]; None: one period.
    identity : int
        Identity number of its NAME (default 0x1100 + n).
    """

    def __init__(self, section: int, flow: FlowModel | None = None, address: int | None = None,
                 period_s: float = 0.01, status_period_s: float = 0.1, command_timeout_s: float = COMMAND_TIMEOUT_S,
                 drift_ppm: float = 0.0, phase_s: float | None = None, identity: int | None = None):
        if not 0 <= section < SECTIONS:
            raise ConfigError(f"{DBC.name} has valve sections 0..{SECTIONS - 1}, not {section}")
        if not status_period_s >= period_s > 0 or not command_timeout_s > 0:
            raise ConfigError("an auxiliary valve needs 0 < period <= status period and a command timeout > 0")
        address = FIRST_ADDRESS + section if address is None else address
        name = Name(identity_number=0x1100 + section if identity is None else identity, function=129,
                    function_instance=section, industry_group=2)
        super().__init__(name, address, period_s, drift_ppm, phase_s, label=f"valve-{section}")
        messages = matrix_messages()
        self.section = section
        self.listens = frozenset({PGN_COMMAND + section})
        self.command_layout = RawLayout(messages[f"AV{section:02d}C"])
        self.estimated_layout = RawLayout(messages[f"AV{section:02d}EF"])
        self.measured_layout = RawLayout(messages[f"AV{section:02d}MF"])
        self._pack_estimated = self.estimated_layout.packer(
            ("ExtendPortEstimatedFlow", "RetractPortEstimatedFlow"),
            ("ValveState", "FailSafeMode", "LimitStatus", "ExitReasonCode"))
        self._pack_measured = self.measured_layout.packer(
            ("ExtendPortMeasuredFlow", "RetractPortMeasuredFlow", "ExtendPortPressure", "RetractPortPressure",
             "ReturnPortPressure"), ("LimitStatus",))
        self.flow = flow or LaggedSection()
        self.status_period_s = status_period_s
        self.command_timeout_s = command_timeout_s
        self.state, self.flow_percent, self.failsafe_mode = BLOCK, 0.0, FAILSAFE_BLOCK
        self.exit_code = NO_REASON
        self.latched = False
        self.last_command: float | None = None
        self.commands, self.refused, self.timeouts, self.commands_lost = 0, 0, 0, 0
        self.faults: set[str] = set()
        self.reading = SectionReading(0.0, 0.0)
        self._next_status = 0.0

    @property
    def signed_command_percent(self) -> float:
        """The flow the valve is set to: + extend, - retract, 0 block or float [%]."""
        if self.latched or self.state in (BLOCK, FLOAT):
            return 0.0
        return self.flow_percent if self.state == EXTEND else -self.flow_percent

    @property
    def floating(self) -> bool:
        """Both ports to the tank (commanded float, or the float fail-safe)."""
        if self.latched:
            return self.failsafe_mode == FAILSAFE_FLOAT
        return self.state == FLOAT

    def inject(self, kind: str, active: bool = True) -> None:
        """Start (or end) a fault of ``kind`` with its DTC: a section's own (:data:`FAULT_KINDS`, none for
        what it detects itself) or the fault library's (:data:`~hydrahil.bus.j1939_diagnostics.FAULT_DTCS`)."""
        if kind not in FAULT_KINDS:
            self.diagnostics.set(*dm.fault_dtc(kind, self.section), active)
        elif (code := FAULT_KINDS[kind]) is not None:
            self.diagnostics.set(*dm.section_spn_fmi(self.section, code), active)
        (self.faults.add if active else self.faults.discard)(kind)

    def on_message(self, message: Received) -> None:
        """AVnnC from any source: accepted, refused or (while latched) the way back from fail-safe."""
        if message.pgn != PGN_COMMAND + self.section:
            return
        if len(message.data) < self.command_layout.length:
            return
        if "lost-command" in self.faults:
            self.commands_lost += 1
            return
        fields = self.command_layout.unpack(message.data)
        raw_flow, state, failsafe = fields["PortFlowCommand"], fields["ValveState"], fields["FailSafeMode"]
        if state == DONT_CARE:
            state = self.state   # the flow changes, the state stays
        invalid = raw_flow > 250 or state not in (BLOCK, EXTEND, RETRACT, FLOAT)
        self.diagnostics.set(*dm.section_spn_fmi(self.section, dm.COMMAND_INVALID_DTC), invalid)
        if invalid:
            self.refused += 1
            self.exit_code = REMOTE_COMMAND_OUT_OF_RANGE
            return
        self.commands += 1
        self.last_command = message.time
        if failsafe in (FAILSAFE_BLOCK, FAILSAFE_FLOAT):
            self.failsafe_mode = failsafe
        if self.latched:
            if state != BLOCK:
                return   # back from fail-safe only through block
            self.latched = False
            self.diagnostics.set(*dm.section_spn_fmi(self.section, dm.COMMAND_TIMEOUT_DTC), False)
        self.state, self.flow_percent = state, raw_flow * 0.4
        self.exit_code = NO_REASON

    def device_tick(self, now: float) -> None:
        """Command timeout, the section's flow, and AVnnEF/AVnnMF when due."""
        last = self.last_command
        if last is not None and self.state != BLOCK and not self.latched and now - last > self.command_timeout_s:
            self.latched = True
            self.timeouts += 1
            self.exit_code = REMOTE_COMMAND_TIMEOUT
            self.diagnostics.set(*dm.section_spn_fmi(self.section, dm.COMMAND_TIMEOUT_DTC), True)
        if "stuck-spool" not in self.faults:
            self.reading = self.flow(self.signed_command_percent, self.floating, now)
        if now >= self._next_status:
            self._next_status = now + self.status_period_s
            self._send_status(now)

    def limit_status(self) -> int:
        """Limit status of AVnnEF: fault, fail-safe (operator limited), flow limited, or none."""
        if "stuck-spool" in self.faults:
            return NON_RECOVERABLE_FAULT
        if self.latched:
            return OPERATOR_LIMITED
        return LIMITED_HIGH if self.reading.limited else NOT_LIMITED

    def reported_state(self) -> int:
        """The valve state it reports: the fail-safe's while latched."""
        if self.latched:
            return FLOAT if self.failsafe_mode == FAILSAFE_FLOAT else BLOCK
        return self.state

    def _send_status(self, now: float) -> None:
        estimate = self.signed_command_percent
        exit_code = FUNCTION_FAULT if self.faults and self.exit_code == NO_REASON else self.exit_code
        limit = self.limit_status()
        estimated = self._pack_estimated(estimate, -estimate, self.reported_state(), self.failsafe_mode, limit,
                                         exit_code)
        r = self.reading
        measured = self._pack_measured(r.extend_flow_percent, r.retract_flow_percent, r.extend_pressure_pa / 1e3,
                                       r.retract_pressure_pa / 1e3, r.return_pressure_pa / 1e3, limit)
        self.send_pg(PGN_ESTIMATED + self.section, estimated, now, priority=STATUS_PRIORITY)
        self.send_pg(PGN_MEASURED + self.section, measured, now, priority=STATUS_PRIORITY)

    def summary(self) -> dict:
        """The ECU's counts and the section's: commands, refusals, timeouts, state and flow [%]."""
        return {**super().summary(), "section": self.section, "commands": self.commands, "refused": self.refused,
                "timeouts": self.timeouts, "commands_lost": self.commands_lost, "latched": self.latched, "state": self.reported_state(),
                "flow_percent": self.reading.extend_flow_percent, "exit_code": self.exit_code}
