"""The CiA 402 device state machine of a servo drive in profile velocity mode: no bus, no plant.

The drive of the pump-controlled cylinder (:mod:`hydrahil.devices.cia402`) runs one
:class:`DriveProfile`.

States and transitions follow CiA 402 (IEC 61800-7-201): the control word 0x6040 names
a command by its bits 0-3 and 7 (switch on, enable voltage, quick stop - active low -,
enable operation, fault reset on a rising edge); the status word 0x6041 shows the state
in bits 0-3, 5 and 6. A command the present state has no transition for is refused
(the state stays, the refusal is counted). The held control word is evaluated again on
every step, as a drive evaluates it continuously, so one word held through an automatic
transition still takes effect.

Profile velocity mode (0x6060 = 3): the demand velocity 0x606B ramps toward the target
velocity 0x60FF (cyclic synchronous velocity mode, 9: takes it at once) (clipped to 0x607F) with the profile acceleration 0x6083 while the
speed grows and the deceleration 0x6084 while it falls; halt (bit 8) ramps it to zero.
QUICK STOP ACTIVE ramps it to zero as the quick stop option code 0x605A says and then
goes to SWITCH ON DISABLED (codes 0-2) or stays (5, 6); FAULT REACTION ACTIVE ramps as
the fault reaction option code 0x605E says, then FAULT. In every other state the drive
function is disabled: demand zero. Velocities [rpm], accelerations [rpm/s], times [s].
"""
from __future__ import annotations

from enum import Enum


class DriveState(str, Enum):  # noqa: UP042 - str() and f-strings of a member stay as they are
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
PROFILE_VELOCITY_MODE, CYCLIC_SYNC_VELOCITY_MODE = 3, 9
NO_MODE = 0
#: Modes of operation 0x6060 that move the motor at the target velocity 0x60FF.
VELOCITY_MODES = (PROFILE_VELOCITY_MODE, CYCLIC_SYNC_VELOCITY_MODE)
#: Modes of operation 0x6060 the shipped drive accepts.
MODES = (NO_MODE, PROFILE_VELOCITY_MODE)
#: Bit of each velocity mode in the supported drive modes 0x6502.
SUPPORTED_MODE_BITS = {PROFILE_VELOCITY_MODE: 1 << 2, CYCLIC_SYNC_VELOCITY_MODE: 1 << 8}


def supported_velocity_modes(supported: int | None) -> tuple[int, ...]:
    """The velocity modes the supported drive modes 0x6502 ``supported`` lists (None: no 0x6502,
    every velocity mode)."""
    if supported is None:
        return VELOCITY_MODES
    return tuple(mode for mode in VELOCITY_MODES if supported & SUPPORTED_MODE_BITS[mode])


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
            rate = None if self.mode == CYCLIC_SYNC_VELOCITY_MODE else \
                self.acceleration if growing else self.deceleration
            self.demand = ramp(self.demand, goal, rate, dt)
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
        +-max profile velocity, zero on halt or without a velocity mode."""
        if self.controlword & CW_HALT or self.mode not in VELOCITY_MODES:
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
