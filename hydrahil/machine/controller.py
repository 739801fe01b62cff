"""The machine controller: a J1939 ECU that turns joysticks or a reference into valve-section commands.

:class:`MachineController` (address 0x27, its own claim) commands section n of
``dbc/iso11783_aux_valves.dbc`` (AVnnC, PGN 0xFE30 + n) for function n of the machine:

- **operator** mode: the Basic Joystick Message of one or two joysticks (left at 0x2C,
  right at 0x2D by default; :data:`~.controller_laws.ISO_EXCAVATOR` pattern) through a
  deadband to the sections, AVnnC every 100 ms while a section is active and at once on
  every change; an axis in error or not available, or a silent joystick, blocks its
  sections;
- **closed-loop** mode: a P/PI law with velocity feed-forward per function on POSnn
  (PGN 0xFF50 + n) against a :class:`~.controller_reference.MachineReference`, all commands
  scaled by one factor when they ask for more than the pump delivers, integrators held while
  scaled or while a section (AVnnEF limit status) or the pump (PUMPS ``FlowLimited``)
  reports its limit (:mod:`.controller_laws`);
- in both: a section whose DM1 lists an active DTC is blocked until its DM1 no longer does;
  a section reporting exit code 5 *remote command timeout* is sent block (its way out of
  the latched fail-safe, repeated every 100 ms until heard) and followed again once it
  reports no reason; a function whose POSnn stays away longer than ``stale_s`` or reports a
  sensor error is blocked (closed loop) until fresh positions return; while the pump's DM1
  lists a DTC, the common scale takes the flow the pump delivered at its limit (the
  highest PUMPS ``PumpFlow`` with ``FlowLimited`` since the DTC came) instead of its full
  flow. Each reaction is counted and logged with its time.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from hydrahil.bus import j1939_diagnostics as dm
from hydrahil.bus.j1939 import Name
from hydrahil.bus.j1939_ecu import J1939Ecu
from hydrahil.bus.j1939_transport import Received
from hydrahil.devices import aux_valve as av
from hydrahil.devices import joystick as js
from hydrahil.errors import ConfigError
from hydrahil.machine import controller_laws as laws
from hydrahil.machine.controller_loop import MachineLaw
from hydrahil.machine.controller_reference import MachineReference
from hydrahil.plants.machine.parameters import MachineParams

ADDRESS = 0x27
JOYSTICK_ADDRESSES = {laws.LEFT: js.ADDRESS, laws.RIGHT: js.ADDRESS + 1}
PGN_POSITION, PGN_PUMP_STATUS = 0xFF50, 0xFF60
COMMAND_PRIORITY = 3
#: AVnnC repetition while a section is active [s].
REPEAT_S = 0.1
MODES = ("operator", "closed-loop")
SENSOR_OK = 0


def decoded(layout: av.RawLayout, data: bytes) -> dict[str, float]:
    """Physical values of a payload of ``layout`` [DBC units]."""
    return {name: raw * layout.fields[name][2] + layout.fields[name][3] for name, raw in layout.unpack(data).items()}


def axis_percent(fields: Mapping[str, int], axis: str) -> float | None:
    """The signed deflection of BJM1 ``axis`` [%] from its raw ``fields``; None in error or not available."""
    prefix = f"{axis.upper()}Axis"
    raw = fields[f"{prefix}Position"]
    negative = "LeverLeftNegative" if axis == "x" else "LeverBackNegative"
    if raw >= js.ERROR_RAW or fields[f"{prefix}NeutralStatus"] >= js.ERROR:
        return None
    return -raw * 0.1 if fields[f"{prefix}{negative}Status"] == js.ON else raw * 0.1


@dataclass
class FunctionState:
    """What the controller knows of one function and its section.

    Attributes: ``section`` its number; ``address`` the section's source address (learnt from its
    AVnnEF); ``dtcs`` active DTCs that block it; ``unlatching`` a timeout being cleared;
    ``position``, ``rate``, ``position_time`` the newest POSnn [m or rad, /s, s]; ``stale``;
    ``limited`` its last AVnnEF limit status was *limited*; ``command`` the last command [%];
    ``sent`` the last AVnnC (raw flow, state) and its time.
    """

    section: int
    address: int
    dtcs: set[tuple[int, int]] = field(default_factory=set)
    unlatching: bool = False
    position: float | None = None
    rate: float = 0.0
    position_time: float = -math.inf
    stale: bool = False
    limited: bool = False
    axis_fault: bool = False
    command: float = 0.0
    sent: tuple[int, int] | None = None
    sent_at: float = -math.inf


class MachineController(J1939Ecu):
    """The machine's ECU on the J1939 bus (module docstring).

    Parameters
    ----------
    params : MachineParams
        The machine: its functions in section order, rated flows, pump size.
    mode : str
        ``operator`` or ``closed-loop``.
    reference : MachineReference, optional
        Positions to follow (required in closed loop; in operator mode only recorded beside).
    pattern : mapping, optional
        Operator: function -> (joystick, axis) (default :func:`~.controller_laws.joystick_pattern`).
    function_laws : mapping, optional
        Closed loop: function -> :class:`~.controller_laws.FunctionLaw` (default
        :func:`~.controller_laws.default_laws`).
    address : int
        Source address (default 0x27).
    period_s : float
        Tick of its clock, the law's sampling time [s].
    deadband_percent : float
        Operator: lever band around neutral [%].
    stale_s : float
        Age after which a joystick's BJM1 or a function's POSnn counts as lost [s].
    joysticks : mapping, optional
        Joystick -> source address (default left 0x2C, right 0x2D).
    """

    def __init__(self, params: MachineParams, mode: str = "operator", reference: MachineReference | None = None,
                 pattern: Mapping[str, tuple[str, str]] | None = None,
                 function_laws: Mapping[str, laws.FunctionLaw] | None = None, address: int = ADDRESS,
                 period_s: float = 0.02, deadband_percent: float = laws.DEADBAND_PERCENT, stale_s: float = 0.1,
                 joysticks: Mapping[str, int] | None = None):
        if mode not in MODES:
            raise ConfigError(f"controller mode {mode!r} is not one of {', '.join(MODES)}")
        if len(params.names) > av.SECTIONS:
            raise ConfigError(f"{av.DBC.name} has {av.SECTIONS} valve sections, the machine {len(params.names)}")
        if mode == "closed-loop" and reference is None:
            raise ConfigError("the closed loop needs a reference per function")
        super().__init__(Name(identity_number=0x2700, function=130, industry_group=2), address, period_s,
                         label="machine-controller")
        self.params, self.mode, self.reference = params, mode, reference
        self.pattern = dict(pattern or laws.joystick_pattern(params.names))
        self.law = MachineLaw(params, reference, function_laws, period_s) \
            if mode == "closed-loop" and reference is not None else None
        self.deadband_percent, self.stale_s = deadband_percent, stale_s
        self.joysticks = dict(joysticks or JOYSTICK_ADDRESSES)
        self.functions = {name: FunctionState(n, av.FIRST_ADDRESS + n) for n, name in enumerate(params.names)}
        messages = av.matrix_messages()
        self.command_layouts = [av.RawLayout(messages[f"AV{n:02d}C"]) for n in range(len(params.names))]
        self.estimated_layout = av.RawLayout(messages["AV00EF"])
        self.bjm_layout = av.RawLayout(messages["BJM1"])
        self.position_layout = av.RawLayout(messages["POS00"])
        self.pump_layout = av.RawLayout(messages["PUMPS"])
        n = len(params.names)
        self.listens = frozenset({js.PGN_BJM1, PGN_PUMP_STATUS, dm.PGN_DM1}
                                 | {av.PGN_ESTIMATED + k for k in range(n)} | {PGN_POSITION + k for k in range(n)})
        self.axes: dict[str, tuple[float, dict[str, int]]] = {}   # joystick -> (time, raw BJM1 fields)
        self.pump_flow_limited = False
        self.pump_address: int | None = None
        self.pump_dtcs: set[tuple[int, int]] = set()
        self.pump_available_l_min: float | None = None   # None: the pump's full flow
        self.start_time: float | None = None
        self.scale = 1.0
        self.counts = {"commands_sent": 0, "dtc_blocks": 0, "dtc_releases": 0, "timeouts_seen": 0,
                       "timeouts_unlatched": 0, "stale_blocks": 0, "sensor_recoveries": 0, "axis_faults": 0,
                       "joystick_lost": 0, "pump_dtcs": 0, "scaled_ticks": 0, "held_integrator_ticks": 0, "ticks": 0}
        self.events: list[tuple[float, str, str]] = []
        self.record: dict[str, list[float]] = {"t": [], "scale": [], "pump_flow_limited": []}
        for name in params.names:
            self.record |= {f"{name}_{what}": [] for what in ("position", "reference", "command", "limited")}

    # -- what it hears -----------------------------------------------------------------------------
    def on_message(self, message: Received) -> None:
        """BJM1, POSnn, PUMPS, AVnnEF and DM1."""
        pgn = message.pgn
        if pgn == js.PGN_BJM1:
            for joystick, address in self.joysticks.items():
                if message.source == address:
                    self.axes[joystick] = (message.time, self.bjm_layout.unpack(message.data))
        elif PGN_POSITION <= pgn < PGN_POSITION + len(self.functions):
            self._on_position(self.params.names[pgn - PGN_POSITION], message)
        elif pgn == PGN_PUMP_STATUS:
            values = decoded(self.pump_layout, message.data)
            self.pump_address = message.source
            self.pump_flow_limited = values["FlowLimited"] >= 0.5
            if self.pump_dtcs and self.pump_flow_limited:
                self.pump_available_l_min = max(self.pump_available_l_min or 0.0, values["PumpFlow"])
        elif av.PGN_ESTIMATED <= pgn < av.PGN_ESTIMATED + len(self.functions):
            self._on_estimated(self.params.names[pgn - av.PGN_ESTIMATED], message)
        elif pgn == dm.PGN_DM1:
            self._on_dm1(message)

    def _on_position(self, name: str, message: Received) -> None:
        values = decoded(self.position_layout, message.data)
        state = self.functions[name]
        if round(values["SensorStatus"]) != SENSOR_OK:
            return   # a reading the sensor itself calls invalid is no reading: it goes stale
        state.position, state.rate, state.position_time = values["Position"], values["Velocity"], message.time

    def _on_estimated(self, name: str, message: Received) -> None:
        state = self.functions[name]
        state.address = message.source
        fields = self.estimated_layout.unpack(message.data)
        state.limited = fields["LimitStatus"] == av.LIMITED_HIGH
        timed_out = fields["ExitReasonCode"] == av.REMOTE_COMMAND_TIMEOUT
        if timed_out and not state.unlatching:
            state.unlatching = True
            self.counts["timeouts_seen"] += 1
            self._log(message.time, name, "section reports a command timeout: block sent to unlatch")
            state.sent = None   # the block goes out at the next tick
        elif not timed_out and state.unlatching:
            state.unlatching = False
            self.counts["timeouts_unlatched"] += 1
            self._log(message.time, name, "section unlatched: commands resume")

    def _on_dm1(self, message: Received) -> None:
        if message.source == self.pump_address:
            active = {d.key for d in dm.parse_dm(message.data)[1]}
            if active and not self.pump_dtcs:
                self.counts["pump_dtcs"] += 1
                self._log(message.time, "pump", f"DM1 {self._keys(active)} active: scale to the flow it delivers")
            elif self.pump_dtcs and not active:
                self.pump_available_l_min = None
                self._log(message.time, "pump", "DM1 clear: scale to its full flow")
            self.pump_dtcs = active
            return
        for name, state in self.functions.items():
            if message.source != state.address:
                continue
            own_timeout = dm.section_spn_fmi(state.section, dm.COMMAND_TIMEOUT_DTC)
            active = {d.key for d in dm.parse_dm(message.data)[1]} - {own_timeout}
            if active - state.dtcs:
                self.counts["dtc_blocks"] += 1
                self._log(message.time, name, f"DM1 {self._keys(active - state.dtcs)} active: section blocked")
            if state.dtcs and not active:
                self.counts["dtc_releases"] += 1
                self._log(message.time, name, "DM1 clear: section released")
            state.dtcs = active

    # -- what it sends -----------------------------------------------------------------------------
    def device_tick(self, now: float) -> None:
        """One law step: the commands of every function, then AVnnC where due."""
        self.counts["ticks"] += 1
        if self.start_time is None and (all(side in self.axes for side in self.joysticks) if self.mode == "operator"
                                        else all(s.position is not None for s in self.functions.values())):
            self.start_time = now   # the reference's time 0: every joystick, or every position, heard
        commands = self._operator(now) if self.mode == "operator" else self._closed_loop(now)
        for name, percent in commands.items():
            state = self.functions[name]
            if state.dtcs or state.unlatching:
                percent = 0.0
            state.command = percent
            self._send_command(name, state, percent, now)
        self._keep(now)

    def _operator(self, now: float) -> dict[str, float]:
        commands = {}
        for name, (joystick, axis) in self.pattern.items():
            heard = self.axes.get(joystick)
            state = self.functions[name]
            if heard is None or now - heard[0] > self.stale_s:
                if heard is not None and not state.axis_fault:
                    self.counts["joystick_lost"] += 1
                    self._log(now, name, f"{joystick} joystick silent: section blocked")
                state.axis_fault = heard is not None
                commands[name] = 0.0
                continue
            percent = axis_percent(heard[1], axis)
            if percent is None:
                if not state.axis_fault:
                    self.counts["axis_faults"] += 1
                    self._log(now, name, f"{joystick} joystick axis {axis} in error: section blocked")
                state.axis_fault = True
                commands[name] = 0.0
                continue
            state.axis_fault = False
            commands[name] = laws.deadband(percent, self.deadband_percent)
        return commands

    def _closed_loop(self, now: float) -> dict[str, float]:
        assert self.law is not None, "the closed loop has a law"
        if self.start_time is None:
            return dict.fromkeys(self.functions, 0.0)
        positions = {}
        for name, state in self.functions.items():
            fresh = state.position is not None and now - state.position_time <= self.stale_s
            if not fresh and not state.stale and state.position is not None:
                self.counts["stale_blocks"] += 1
                self._log(now, name, "position stale: section blocked")
            if fresh and state.stale:
                self.counts["sensor_recoveries"] += 1
                self._log(now, name, "position back: closed loop resumes")
            state.stale = not fresh and state.position is not None
            if fresh and not state.dtcs and not state.unlatching:
                assert state.position is not None, "fresh means a position was heard"
                positions[name] = state.position
            else:
                self.law.laws[name].reset()
        limited = self.pump_flow_limited or any(s.limited for s in self.functions.values())
        commands = self.law.step(now - self.start_time, positions, limited, self.pump_available_l_min)
        self.scale = self.law.scale
        self.counts["scaled_ticks"] += self.scale < 1.0
        self.counts["held_integrator_ticks"] += self.law.held
        return {name: commands.get(name, 0.0) for name in self.functions}

    def _send_command(self, name: str, state: FunctionState, percent: float, now: float) -> None:
        layout = self.command_layouts[state.section]
        flow = layout.raw("PortFlowCommand", abs(percent))
        valve_state = av.BLOCK if flow == 0 else (av.EXTEND if percent > 0 else av.RETRACT)
        command = (flow, valve_state)
        repeating = valve_state != av.BLOCK or state.unlatching   # a block to unlatch repeats until it is heard
        due = command != state.sent or (repeating and now - state.sent_at >= REPEAT_S - 1e-9)
        if not due:
            return
        data = layout.pack({"PortFlowCommand": flow, "ResolutionMode": 0, "ValveState": valve_state,
                            "FailSafeMode": av.FAILSAFE_BLOCK, "PortFlowCommandExtended": 0xFFFF})
        if self.send_pg(av.PGN_COMMAND + state.section, data, now, priority=COMMAND_PRIORITY):
            state.sent, state.sent_at = command, now
            self.counts["commands_sent"] += 1

    def _keep(self, now: float) -> None:
        """One row of :attr:`record` per tick from the reference's start: time since then [s],
        scale, flow limits, and per function position, reference [m or rad], command [%]."""
        if self.start_time is None:
            return
        t = now - self.start_time
        row = self.record
        row["t"].append(t)
        row["scale"].append(self.scale)
        row["pump_flow_limited"].append(float(self.pump_flow_limited))
        for name, state in self.functions.items():
            row[f"{name}_position"].append(math.nan if state.position is None else state.position)
            row[f"{name}_reference"].append(self.reference.position_at(name, t) if self.reference else math.nan)
            row[f"{name}_command"].append(state.command)
            row[f"{name}_limited"].append(float(state.limited))

    @staticmethod
    def _keys(keys: set[tuple[int, int]]) -> str:
        return ", ".join(f"SPN {spn} FMI {fmi}" for spn, fmi in sorted(keys))

    def _log(self, now: float, name: str, what: str) -> None:
        self.events.append((now, name, what))

    def summary(self) -> dict:
        """The ECU's counts, the reactions' counts, the events, and each function's last state."""
        return {**super().summary(), "mode": self.mode, **self.counts,
                "events": [f"{t:.3f} s {name}: {what}" for t, name, what in self.events],
                "functions": {name: {"section": s.section, "address": s.address, "command_percent": s.command,
                                     "blocked_by_dtcs": sorted(s.dtcs), "stale": s.stale}
                              for name, s in self.functions.items()}}
