"""CiA 402 servo drive of the pump-controlled cylinder: the device state machine in
profile velocity mode (:class:`DriveProfile`).

States and transitions follow CiA 402 (IEC 61800-7-201): the control word 0x6040 names
a command by its bits 0-3 and 7 (switch on, enable voltage, quick stop - active low -,
enable operation, fault reset on a rising edge); the status word 0x6041 shows the state
in bits 0-3, 5 and 6. A command the present state has no transition for is refused
(the state stays, the refusal is counted). The held control word is evaluated again on
every step, as a drive evaluates it continuously, so one word held through an automatic
transition still takes effect.

Profile velocity mode (0x6060 = 3): the demand velocity 0x606B ramps toward the target
velocity 0x60FF (clipped to 0x607F) with the profile acceleration 0x6083 while the
speed grows and the deceleration 0x6084 while it falls; halt (bit 8) ramps it to zero.
QUICK STOP ACTIVE ramps it to zero as the quick stop option code 0x605A says and then
goes to SWITCH ON DISABLED (codes 0-2) or stays (5, 6); FAULT REACTION ACTIVE ramps as
the fault reaction option code 0x605E says, then FAULT. In every other state the drive
function is disabled: demand zero. Velocities [rpm], accelerations [rpm/s], times [s].
"""
from __future__ import annotations

from enum import Enum

import canopen
from canopen.sdo import SdoAbortedError
from canopen.sdo import constants as sdo

from hydrahil.devices.canopen_slave import INITIALISING, CanopenSlave
from hydrahil.devices.cia406 import EncoderNode
from hydrahil.devices.eds import load_eds
from hydrahil.drives import Drive
from hydrahil.nodes.plant_engine import PlantEngine
from hydrahil.trace import LabelledTrace, values_of


class DriveState(str, Enum):
    """CiA 402 device states; the values are the names ``canopen.profiles.p402`` uses."""

    NOT_READY_TO_SWITCH_ON = "NOT READY TO SWITCH ON"
    SWITCH_ON_DISABLED = "SWITCH ON DISABLED"
    READY_TO_SWITCH_ON = "READY TO SWITCH ON"
    SWITCHED_ON = "SWITCHED ON"
    OPERATION_ENABLED = "OPERATION ENABLED"
    QUICK_STOP_ACTIVE = "QUICK STOP ACTIVE"
    FAULT_REACTION_ACTIVE = "FAULT REACTION ACTIVE"
    FAULT = "FAULT"


class Command(Enum):
    """Device control commands of the control word (switch on and disable operation share
    one pattern, as do enable operation and switch on + enable operation)."""

    SHUTDOWN = "shutdown"
    SWITCH_ON = "switch on"
    ENABLE_OPERATION = "enable operation"
    DISABLE_VOLTAGE = "disable voltage"
    QUICK_STOP = "quick stop"
    FAULT_RESET = "fault reset"


CW_SWITCH_ON, CW_ENABLE_VOLTAGE, CW_QUICK_STOP, CW_ENABLE_OPERATION = 0x01, 0x02, 0x04, 0x08
CW_FAULT_RESET, CW_HALT = 0x80, 0x100

SW_READY_TO_SWITCH_ON, SW_SWITCHED_ON, SW_OPERATION_ENABLED, SW_FAULT = 0x01, 0x02, 0x04, 0x08
SW_VOLTAGE_ENABLED, SW_QUICK_STOP, SW_SWITCH_ON_DISABLED = 0x10, 0x20, 0x40
SW_REMOTE, SW_TARGET_REACHED, SW_INTERNAL_LIMIT, SW_SPEED_ZERO = 0x200, 0x400, 0x800, 0x1000

S = DriveState
#: Status word bits 0-6 of each state (bit 4 voltage enabled, bit 5 quick stop not active).
STATE_BITS = {
    S.NOT_READY_TO_SWITCH_ON: 0x00,
    S.SWITCH_ON_DISABLED: SW_SWITCH_ON_DISABLED,
    S.READY_TO_SWITCH_ON: SW_QUICK_STOP | SW_VOLTAGE_ENABLED | SW_READY_TO_SWITCH_ON,
    S.SWITCHED_ON: SW_QUICK_STOP | SW_VOLTAGE_ENABLED | SW_SWITCHED_ON | SW_READY_TO_SWITCH_ON,
    S.OPERATION_ENABLED: SW_QUICK_STOP | SW_VOLTAGE_ENABLED | 0x07,
    S.QUICK_STOP_ACTIVE: SW_VOLTAGE_ENABLED | 0x07,
    S.FAULT_REACTION_ACTIVE: SW_VOLTAGE_ENABLED | 0x0F,
    S.FAULT: SW_FAULT,
}

#: Commanded transitions of CiA 402 (numbers as in the profile); any other command is refused.
TRANSITIONS = {
    (S.SWITCH_ON_DISABLED, Command.SHUTDOWN): S.READY_TO_SWITCH_ON,             # 2
    (S.READY_TO_SWITCH_ON, Command.SWITCH_ON): S.SWITCHED_ON,                   # 3
    (S.READY_TO_SWITCH_ON, Command.ENABLE_OPERATION): S.OPERATION_ENABLED,      # 3 + 4
    (S.SWITCHED_ON, Command.ENABLE_OPERATION): S.OPERATION_ENABLED,             # 4
    (S.OPERATION_ENABLED, Command.SWITCH_ON): S.SWITCHED_ON,                    # 5 (disable operation)
    (S.SWITCHED_ON, Command.SHUTDOWN): S.READY_TO_SWITCH_ON,                    # 6
    (S.READY_TO_SWITCH_ON, Command.DISABLE_VOLTAGE): S.SWITCH_ON_DISABLED,      # 7
    (S.READY_TO_SWITCH_ON, Command.QUICK_STOP): S.SWITCH_ON_DISABLED,           # 7
    (S.OPERATION_ENABLED, Command.SHUTDOWN): S.READY_TO_SWITCH_ON,              # 8
    (S.OPERATION_ENABLED, Command.DISABLE_VOLTAGE): S.SWITCH_ON_DISABLED,       # 9
    (S.SWITCHED_ON, Command.DISABLE_VOLTAGE): S.SWITCH_ON_DISABLED,             # 10
    (S.SWITCHED_ON, Command.QUICK_STOP): S.SWITCH_ON_DISABLED,                  # 10
    (S.OPERATION_ENABLED, Command.QUICK_STOP): S.QUICK_STOP_ACTIVE,             # 11
    (S.QUICK_STOP_ACTIVE, Command.DISABLE_VOLTAGE): S.SWITCH_ON_DISABLED,       # 12
    (S.QUICK_STOP_ACTIVE, Command.ENABLE_OPERATION): S.OPERATION_ENABLED,       # 16 (codes 5-8 only)
    (S.FAULT, Command.FAULT_RESET): S.SWITCH_ON_DISABLED,                       # 15
}

#: Commands that keep a state as it is (not refusals).
HOLDING = {
    S.NOT_READY_TO_SWITCH_ON: {Command.DISABLE_VOLTAGE},
    S.SWITCH_ON_DISABLED: {Command.DISABLE_VOLTAGE, Command.QUICK_STOP},
    S.READY_TO_SWITCH_ON: {Command.SHUTDOWN},
    S.SWITCHED_ON: {Command.SWITCH_ON},
    S.OPERATION_ENABLED: {Command.ENABLE_OPERATION},
    S.QUICK_STOP_ACTIVE: {Command.QUICK_STOP},
    S.FAULT_REACTION_ACTIVE: {Command.DISABLE_VOLTAGE},
    S.FAULT: {Command.DISABLE_VOLTAGE},
}

#: Quick stop option codes 0x605A this drive has: ramp used (None: stop at once) and
#: whether QUICK STOP ACTIVE is left for SWITCH ON DISABLED once stopped.
QUICK_STOP_OPTIONS = {0: (None, True), 1: ("deceleration", True), 2: ("quick_stop_deceleration", True),
                      5: ("deceleration", False), 6: ("quick_stop_deceleration", False)}
#: Fault reaction option codes 0x605E this drive has: the ramp of the fault reaction.
FAULT_REACTION_OPTIONS = {0: None, 1: "deceleration", 2: "quick_stop_deceleration"}
PROFILE_VELOCITY_MODE = 3
NO_MODE = 0
#: Modes of operation 0x6060 this drive accepts.
MODES = (NO_MODE, PROFILE_VELOCITY_MODE)


def decode_command(word: int, previous: int) -> Command | None:
    """The command of control word ``word`` after ``previous`` (None: no command).

    With bit 7 set only its rising edge is a command (fault reset).
    """
    if word & CW_FAULT_RESET:
        return Command.FAULT_RESET if not previous & CW_FAULT_RESET else None
    if not word & CW_ENABLE_VOLTAGE:
        return Command.DISABLE_VOLTAGE
    if not word & CW_QUICK_STOP:
        return Command.QUICK_STOP
    if not word & CW_SWITCH_ON:
        return Command.SHUTDOWN
    return Command.ENABLE_OPERATION if word & CW_ENABLE_OPERATION else Command.SWITCH_ON


def ramp(value: float, goal: float, rate: float | None, dt: float) -> float:
    """``value`` moved toward ``goal`` by at most ``rate * dt`` (None: at once)."""
    if rate is None:
        return goal
    step = rate * dt
    return min(value + step, goal) if goal > value else max(value - step, goal)


class DriveProfile:
    """The CiA 402 state machine and profile velocity ramps of one drive.

    Attributes
    ----------
    state : DriveState
    target : float
        Target velocity 0x60FF [rpm].
    demand : float
        Velocity demand 0x606B: the motor speed command [rpm].
    acceleration, deceleration, quick_stop_deceleration : float
        Ramps 0x6083, 0x6084, 0x6085 [rpm/s].
    max_velocity : float
        Max profile velocity 0x607F [rpm].
    velocity_window, velocity_threshold : float
        0x606D (target reached) and 0x606F (speed zero) [rpm].
    quick_stop_option, fault_reaction_option, mode : int
        0x605A, 0x605E, 0x6060.
    error_code : int
        0x603F: the code of the fault that put the drive into FAULT REACTION ACTIVE.
    refused : int
        Control words whose command the present state refused.
    """

    def __init__(self):
        self.acceleration = self.deceleration = 1e6
        self.quick_stop_deceleration = 1e5
        self.max_velocity = 1500.0
        self.velocity_window, self.velocity_threshold = 2.0, 1.0
        self.quick_stop_option, self.fault_reaction_option = 2, 2
        self.mode = PROFILE_VELOCITY_MODE
        self.refused = 0
        self.reset()

    def reset(self) -> None:
        """Back to power-on: NOT READY TO SWITCH ON, no command, no motion, no error."""
        self.state = S.NOT_READY_TO_SWITCH_ON
        self.controlword = 0
        self.target = 0.0
        self.demand = 0.0
        self.error_code = 0
        self._fault_ramp: str | None = None
        self._fault_persists = False

    # commands -------------------------------------------------------------------------
    def command(self, word: int) -> DriveState:
        """Take control word ``word``; a command the present state forbids is counted in
        :attr:`refused`. Returns the state after it."""
        previous, self.controlword = self.controlword, word
        cmd = decode_command(word, previous)
        if cmd is not None and not self._apply(cmd) and cmd not in HOLDING[self.state]:
            self.refused += 1
        return self.state

    def _apply(self, cmd: Command) -> bool:
        """Take the transition of ``cmd`` from the present state; False if there is none."""
        nxt = TRANSITIONS.get((self.state, cmd))
        if nxt is None:
            return False
        if self.state is S.QUICK_STOP_ACTIVE and nxt is S.OPERATION_ENABLED and self._leaves_quick_stop():
            return False  # transition 16 needs a quick stop option code that stays in QUICK STOP ACTIVE
        if self.state is S.FAULT:
            if self._fault_persists:
                return False
            self.error_code = 0
        self.state = nxt
        return True

    def fault(self, code: int, persistent: bool = False, at_once: bool = False) -> None:
        """A fault with error code ``code`` (0x603F): FAULT REACTION ACTIVE from any state
        (transition 13), ramping as 0x605E says, or stopping ``at_once``. A ``persistent``
        fault refuses the fault reset until :meth:`reset`. A fault during a fault reaction
        or in FAULT keeps the first code."""
        self._fault_persists = self._fault_persists or persistent
        if self.state in (S.FAULT_REACTION_ACTIVE, S.FAULT):
            if at_once:
                self._fault_ramp = None
            return
        self.error_code = code
        self._fault_ramp = None if at_once else FAULT_REACTION_OPTIONS[self.fault_reaction_option]
        self.state = S.FAULT_REACTION_ACTIVE

    # motion ---------------------------------------------------------------------------
    def step(self, dt: float) -> float:
        """Advance ``dt`` [s]: automatic transitions, the held control word, the ramps.

        Returns the demand velocity [rpm] for the motor from now on.
        """
        if self.state is S.NOT_READY_TO_SWITCH_ON:
            self.state = S.SWITCH_ON_DISABLED  # transition 1: initialisation done
        cmd = decode_command(self.controlword, self.controlword)
        if cmd is not None:
            self._apply(cmd)
        state = self.state
        if state is S.OPERATION_ENABLED:
            goal = self.limited_target()
            growing = abs(goal) > abs(self.demand) and goal * self.demand >= 0.0
            self.demand = ramp(self.demand, goal, self.acceleration if growing else self.deceleration, dt)
        elif state is S.QUICK_STOP_ACTIVE:
            rate_name, leaves = QUICK_STOP_OPTIONS[self.quick_stop_option]
            self.demand = ramp(self.demand, 0.0, getattr(self, rate_name) if rate_name else None, dt)
            if self.demand == 0.0 and leaves:
                self.state = S.SWITCH_ON_DISABLED  # transition 12: quick stop completed
        elif state is S.FAULT_REACTION_ACTIVE:
            rate_name = self._fault_ramp
            self.demand = ramp(self.demand, 0.0, getattr(self, rate_name) if rate_name else None, dt)
            if self.demand == 0.0:
                self.state = S.FAULT  # transition 14: fault reaction completed
        else:
            self.demand = 0.0
        return self.demand

    def limited_target(self) -> float:
        """The velocity the ramp heads for in OPERATION ENABLED [rpm]: the target within
        +-max profile velocity, zero on halt or without profile velocity mode."""
        if self.controlword & CW_HALT or self.mode != PROFILE_VELOCITY_MODE:
            return 0.0
        return min(max(self.target, -self.max_velocity), self.max_velocity)

    def _leaves_quick_stop(self) -> bool:
        return QUICK_STOP_OPTIONS[self.quick_stop_option][1]

    # status ---------------------------------------------------------------------------
    def statusword(self, actual: float) -> int:
        """Status word 0x6041 with the motor at ``actual`` [rpm].

        Bits 0-6 the state, 9 remote, and while the drive function is enabled 10 target
        reached (demand at its goal, actual within the velocity window), 11 internal
        limit (target clipped to the max profile velocity), 12 speed zero (actual within
        the velocity threshold).
        """
        word = STATE_BITS[self.state]
        if self.state is S.NOT_READY_TO_SWITCH_ON:
            return word
        word |= SW_REMOTE
        if self.state in (S.OPERATION_ENABLED, S.QUICK_STOP_ACTIVE):
            goal = self.limited_target() if self.state is S.OPERATION_ENABLED else 0.0
            if self.demand == goal and abs(actual - goal) <= self.velocity_window:
                word |= SW_TARGET_REACHED
            if self.state is S.OPERATION_ENABLED and abs(self.target) > self.max_velocity:
                word |= SW_INTERNAL_LIMIT
        if abs(actual) <= self.velocity_threshold:
            word |= SW_SPEED_ZERO
        return word


# --- the drive as a CANopen device ------------------------------------------------------

EDS_NAME = "cia402_drive"
DEFAULT_NODE_ID = 32
#: EMCY / 0x603F error codes: RPDO deadline missed (CiA 301), heartbeat of the master lost,
#: plant state not finite (internal software), piston at an end of its stroke (manufacturer).
EMCY_RPDO_TIMEOUT, EMCY_HEARTBEAT_LOST, EMCY_NON_FINITE, EMCY_END_STOP = 0x8250, 0x8130, 0x6100, 0xFF01
#: Error register bits (0x1001) that go with each code, besides the generic bit.
ERROR_REGISTER = {EMCY_RPDO_TIMEOUT: 0x10, EMCY_HEARTBEAT_LOST: 0x10, EMCY_NON_FINITE: 0x00, EMCY_END_STOP: 0x80}
CONTROLWORD, STATUSWORD, ERROR_CODE = 0x6040, 0x6041, 0x603F
QUICK_STOP_OPTION, FAULT_REACTION_OPTION, MODE, MODE_DISPLAY = 0x605A, 0x605E, 0x6060, 0x6061
VELOCITY_DEMAND, VELOCITY_ACTUAL, VELOCITY_WINDOW, VELOCITY_THRESHOLD = 0x606B, 0x606C, 0x606D, 0x606F
RATED_CURRENT, CURRENT_ACTUAL, MAX_PROFILE_VELOCITY = 0x6075, 0x6078, 0x607F
ACCELERATION, DECELERATION, QUICK_STOP_DECELERATION, TARGET_VELOCITY = 0x6083, 0x6084, 0x6085, 0x60FF
PRESSURE_A, PRESSURE_B, STROKE = 0x2101, 0x2102, 0x2103
RPDO1_COMM = 0x1400
#: Velocity objects count 0.1 rpm; pressures 0.01 bar = 1000 Pa.
VELOCITY_STEP_RPM, PRESSURE_STEP_PA = 0.1, 1e3
_I16, _I32 = (-2**15, 2**15 - 1), (-2**31, 2**31 - 1)


def _clamp(value: float, limits: tuple[int, int]) -> int:
    return min(max(round(value), limits[0]), limits[1])


#: Parameters a master may set: object -> (profile attribute, value step, allowed codes;
#: None: any value, "positive": above zero).
PROFILE_PARAMETERS = {
    QUICK_STOP_OPTION: ("quick_stop_option", None, tuple(QUICK_STOP_OPTIONS)),
    FAULT_REACTION_OPTION: ("fault_reaction_option", None, tuple(FAULT_REACTION_OPTIONS)),
    MODE: ("mode", None, MODES),
    TARGET_VELOCITY: ("target", VELOCITY_STEP_RPM, None),
    MAX_PROFILE_VELOCITY: ("max_velocity", VELOCITY_STEP_RPM, None),
    VELOCITY_WINDOW: ("velocity_window", VELOCITY_STEP_RPM, None),
    VELOCITY_THRESHOLD: ("velocity_threshold", VELOCITY_STEP_RPM, None),
    ACCELERATION: ("acceleration", 1.0, "positive"),
    DECELERATION: ("deceleration", 1.0, "positive"),
    QUICK_STOP_DECELERATION: ("quick_stop_deceleration", 1.0, "positive"),
}


def checked(value: int, allowed) -> int:
    """``value`` if the parameter allows it, else the SDO abort code of CiA 301."""
    if allowed == "positive" and value <= 0:
        raise SdoAbortedError(sdo.ABORT_VALUE_TOO_LOW)
    if isinstance(allowed, tuple) and value not in allowed:
        raise SdoAbortedError(sdo.ABORT_INVALID_VALUE)
    return value


class DriveDevice(CanopenSlave):
    """The pump-controlled cylinder's servo drive: a CiA 402 slave in profile velocity mode.

    Every tick integrates the plant with the motor speed held since the last tick, then
    steps :class:`DriveProfile`: its demand velocity [rpm] is the plant's motor speed
    command from then on (zero unless OPERATION ENABLED, ramping down in QUICK STOP
    ACTIVE and FAULT REACTION ACTIVE). A SYNC integrates the plant up to its instant
    first, so the synchronous TPDOs carry the values at the SYNC.

    Faults, each an EMCY and the fault reaction: no RPDO1 within its event timer
    (0x1400 sub 5 [ms], armed by the first RPDO1) while OPERATION ENABLED (0x8250; in
    other states only the EMCY); the master's heartbeat lost while OPERATION ENABLED
    (0x8130, the EMCY is the communication layer's); a non-finite plant state (0x6100:
    the plant stays stopped, the fault cannot be reset); the piston reaching an end of
    its stroke (0xFF01). A fault reset sends the error reset EMCY (0x0000).

    Parameters
    ----------
    drive : Drive
        The pump-cylinder drive (its contract gives the trace's units).
    plant : PumpCylinderPlant
    node_id : int
    period_s : float
        Tick period [s].
    od : canopen.ObjectDictionary, optional
        Default: the shipped ``cia402_drive`` EDS for ``node_id``.
    record : bool
        Keep :attr:`trace`, one row every tick (layout of :mod:`hydrahil.trace`).

    Attributes
    ----------
    profile : DriveProfile
    faults : dict
        Counts of each fault kind.
    trace : LabelledTrace
    """

    def __init__(self, drive: Drive, plant, node_id: int = DEFAULT_NODE_ID, period_s: float = 1e-3,
                 od: canopen.ObjectDictionary | None = None, record: bool = True, name: str = ""):
        super().__init__(od if od is not None else load_eds(EDS_NAME, node_id), node_id, period_s,
                         name or f"drive-{node_id}")
        self.drive, self.plant, self.record = drive, plant, record
        self.profile = DriveProfile()
        self.faults = dict.fromkeys(("command_timeout", "heartbeat_lost", "non_finite", "end_stop"), 0)
        #: Integrates the plant, skipping empty intervals (a SYNC at a tick's instant), and
        #: keeps its signals, a non-finite one counting as a divergence.
        self.engine = PlantEngine(plant, {c.name: c.unit for c in drive.contract}, skip_empty=True,
                                  watch_sensors=True)
        self.trace: LabelledTrace = self.engine.trace
        self._outputs = values_of(self.trace.names("output"))
        self.t0 = self._last_step = 0.0
        self.rated_current_ma = 1.0
        self.rpdo_deadline_s = 0.0
        self._last_rpdo: float | None = None  # deadline monitoring armed since this RPDO1 [s]
        self._live = {
            STATUSWORD: lambda: self.profile.statusword(self._signals()["MotorSpeed"]),
            ERROR_CODE: lambda: self.profile.error_code,
            MODE_DISPLAY: lambda: self.profile.mode,
            VELOCITY_ACTUAL: lambda: _clamp(self._signals()["MotorSpeed"] / VELOCITY_STEP_RPM, _I32),
            VELOCITY_DEMAND: lambda: _clamp(self.profile.demand / VELOCITY_STEP_RPM, _I32),
            PRESSURE_A: lambda: _clamp(self._signals()["PressureA"] * 1e5 / PRESSURE_STEP_PA, _I16),
            PRESSURE_B: lambda: _clamp(self._signals()["PressureB"] * 1e5 / PRESSURE_STEP_PA, _I16),
            CURRENT_ACTUAL: lambda: _clamp(self._signals()["MotorCurrent"] * 1e6 / self.rated_current_ma, _I16),
            STROKE: lambda: round(plant.params.L * 1e6),
        }
        self.local.add_read_callback(self._read_live)
        self.local.add_write_callback(self._on_write)
        self._load_parameters()

    # --- object dictionary ----------------------------------------------------------------
    def _read_live(self, index: int, subindex: int, od, **_):
        getter = self._live.get(index)
        return getter() if getter is not None else None

    def _on_write(self, index: int, subindex: int, od, data: bytes, **_) -> None:
        """Write callback: control word, parameters and the RPDO1 deadline; refusals abort."""
        if index == CONTROLWORD:
            before = self.profile.state
            self._state_changed(before, self.profile.command(od.decode_raw(data)))
        elif index in PROFILE_PARAMETERS:
            self._set_parameter(index, od.decode_raw(data))
        elif index == RATED_CURRENT:
            self.rated_current_ma = float(checked(od.decode_raw(data), "positive"))
        elif index == RPDO1_COMM and subindex == 5:
            self.rpdo_deadline_s = od.decode_raw(data) * 1e-3
            self._last_rpdo = None

    def _set_parameter(self, index: int, value: int) -> None:
        attribute, step, allowed = PROFILE_PARAMETERS[index]
        value = checked(value, allowed)
        setattr(self.profile, attribute, value if step is None else value * step)

    def _load_parameters(self) -> None:
        """Take every parameter from the store (after a reset: the EDS defaults)."""
        for index in PROFILE_PARAMETERS:
            self._set_parameter(index, self.value(index))
        self.rated_current_ma = float(self.value(RATED_CURRENT))
        self.rpdo_deadline_s = self.value(RPDO1_COMM, 5) * 1e-3
        self._last_rpdo = None

    # --- Node protocol and slave hooks ------------------------------------------------------
    def start(self, now: float, send, clock=None) -> None:
        """Boot at ``now`` [s] with the motor stopped."""
        self.engine.start(now)
        self.t0 = self._last_step = now
        super().start(now, send, clock)

    def device_tick(self, now: float) -> None:
        """Integrate to ``now``, raise the faults seen, step the profile, hold its demand."""
        engine = self.engine
        with engine.plant_lock:
            engine.advance_to(now)
            end_stops = engine.take_end_stops()
        for _ in range(end_stops):
            self.faults["end_stop"] += 1
            self._fault(EMCY_END_STOP)
        if self.diverged and self.profile.state not in (S.FAULT_REACTION_ACTIVE, S.FAULT):
            self.faults["non_finite"] += 1
            self._fault(EMCY_NON_FINITE)
        self._check_deadline(now)
        before = self.profile.state
        demand = self.profile.step(now - self._last_step)
        self._last_step = now
        self._state_changed(before, self.profile.state)
        with engine.plant_lock:
            if self.diverged:
                self.plant.fail_safe()
            else:
                self.plant.apply_command({self.plant.command_signal: demand})
        if self.record:
            engine.record(now, self._outputs(self._signals()))

    def on_sync(self, now: float) -> None:
        """Integrate the plant up to the SYNC: the synchronous TPDOs carry its values."""
        with self.engine.plant_lock:
            self.engine.advance_to(now)

    def on_rpdo(self, number: int, now: float) -> None:
        """RPDO1 (control word, target velocity) arms or restarts its deadline."""
        if number == 1:
            self._last_rpdo = now

    def on_heartbeat_lost(self, producer_id: int, now: float) -> None:
        """The master's heartbeat stopped: the fault reaction while OPERATION ENABLED."""
        self.faults["heartbeat_lost"] += 1
        if self.profile.state is S.OPERATION_ENABLED:
            self.profile.fault(EMCY_HEARTBEAT_LOST)

    def on_nmt_state(self, old: str, new: str) -> None:
        """A reset (node or communication) takes the parameters from the reset store."""
        if new == INITIALISING:
            self._load_parameters()

    def on_reset_node(self) -> None:
        """Application reset: the state machine back to NOT READY TO SWITCH ON, motor stopped."""
        self.profile.reset()
        self._load_parameters()
        with self.engine.plant_lock:
            self.plant.fail_safe()

    # --- plant --------------------------------------------------------------------------
    def _signals(self) -> dict[str, float]:
        """The plant's signals [DBC units] after its last interval (the last finite ones once diverged)."""
        signals = self.engine.signals
        assert signals is not None  # watched: kept after every interval
        return signals

    @property
    def diverged(self) -> bool:
        """The plant diverged: it stays stopped for the rest of the run."""
        return self.engine.diverged

    @property
    def fault_message(self) -> str:
        """Why the plant diverged; empty before."""
        return self.engine.fault_message

    def share_plant(self) -> None:
        """Let the encoder sample the plant from its own thread (:meth:`sample`): lock it."""
        self.engine.share_plant()

    def sample(self, now: float) -> dict[str, float] | None:
        """The plant's signals at ``now`` [s, DBC units], integrated up to it; None once diverged."""
        return self.engine.sample(now)

    # --- faults -------------------------------------------------------------------------
    def _check_deadline(self, now: float) -> None:
        if self._last_rpdo is None or self.rpdo_deadline_s <= 0 or now - self._last_rpdo <= self.rpdo_deadline_s:
            return
        self._last_rpdo = None
        self.faults["command_timeout"] += 1
        if self.profile.state is S.OPERATION_ENABLED:
            self._fault(EMCY_RPDO_TIMEOUT)
        else:
            self.emcy(EMCY_RPDO_TIMEOUT, ERROR_REGISTER[EMCY_RPDO_TIMEOUT])

    def _fault(self, code: int) -> None:
        """Fault ``code``: the fault reaction (at once for a non-finite state) and its EMCY."""
        persistent = code == EMCY_NON_FINITE
        self.profile.fault(code, persistent=persistent, at_once=persistent)
        self.emcy(code, ERROR_REGISTER[code])

    def _state_changed(self, before: DriveState, after: DriveState) -> None:
        if before is S.FAULT and after is not S.FAULT:
            self.clear_emcy()

    def summary(self) -> dict:
        """The slave's counts, the 402 state, refused commands and fault counts."""
        return {**super().summary(), "drive_state": self.profile.state.value, "error_code": self.profile.error_code,
                "refused_commands": self.profile.refused, **{f"fault_{k}": v for k, v in self.faults.items()},
                "fault_message": self.fault_message}


def build_drive_devices(drive: Drive, plant, node_id: int = DEFAULT_NODE_ID, encoder_node_id: int | None = None,
                        period_s: float = 1e-3, encoder_period_s: float | None = None,
                        record: bool = True) -> dict[str, CanopenSlave]:
    """The CiA 402 drive and its CiA 406 encoder by name, the drive first.

    The encoder (node ``encoder_node_id``, default ``node_id + 1``, cycle
    ``encoder_period_s``, default ``period_s``) counts the piston position from the
    retracted end of the stroke (:func:`encoder_position`), as a linear encoder on the
    cylinder does; the drive shares its plant with it.
    """
    device = DriveDevice(drive, plant, node_id, period_s, record=record)
    device.share_plant()
    half_stroke = plant.params.L / 2.0

    def from_retracted_end(now: float) -> dict | None:
        signals = device.sample(now)
        if signals is None:
            return None
        return {**signals, "PistonPosition": encoder_position(signals["PistonPosition"], half_stroke)}

    encoder = EncoderNode(from_retracted_end, node_id + 1 if encoder_node_id is None else encoder_node_id,
                          encoder_period_s or period_s)
    return {"drive": device, "encoder": encoder}


def encoder_position(x: float, half_stroke: float) -> float:
    """Position from the retracted end [m] of a piston at ``x`` [m] from mid-stroke."""
    return x + half_stroke
