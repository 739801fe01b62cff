"""The CiA 408 device state machine of a proportional valve: no bus, no plant.

States, status word bits 0-3 (R M H D) and the transitions TR0-TR16 of the fluid-power
profile, as valves that implement it document them:

=================  ====  =============================================================
state              RMHD  spool
=================  ====  =============================================================
NOT_READY          0000  closed (electronics starting; TR1 leads to INIT)
INIT               1000  closed
DISABLED           1001  closed
HOLD               1011  hold setpoint 0x6314
ACTIVE             1111  setpoint 0x6300
FAULT_REACTION     0111  closed (transient: the fault reaction runs, then TR9/12/13)
FAULT_HOLD         0011  closed (this valve's fault reaction; a reset returns to HOLD)
FAULT_DISABLED     0001  closed
FAULT_INIT         0000  closed
=================  ====  =============================================================

The control word 0x6040 is a level command, bits D (0), H (1), M (2) and R (3, reset
fault); every transition between the present state and the one the bits ask for is
taken in one write:

- TR2 INIT -> DISABLED when D; TR3 DISABLED -> HOLD when H and D; TR4 HOLD -> ACTIVE
  when M, H and D.
- TR5 ACTIVE -> HOLD when not M; TR6 HOLD -> DISABLED when neither M nor H;
  TR7 DISABLED -> INIT when none of M, H, D.
- TR8 any state -> FAULT_REACTION when a fault is detected; TR9 / TR12 / TR13
  FAULT_REACTION -> FAULT_HOLD / FAULT_DISABLED / FAULT_INIT once the reaction is done:
  the fault's own target, never above the level the fault came from.
- TR15 FAULT_HOLD -> FAULT_DISABLED when neither M nor H; TR16 FAULT_DISABLED ->
  FAULT_INIT when none of M, H, D.
- TR11 FAULT_HOLD -> HOLD, TR10 FAULT_DISABLED -> DISABLED, TR14 FAULT_INIT -> INIT on a
  rising edge of R while no fault condition is present; from there TR2-TR7 as above.

What the profile forbids is refused the way it says: the control-word bits never raise
the state of NOT_READY, FAULT_REACTION or a fault state (a reset edge with a fault still
present, too). The word is still the one received (the status word tells the master
what it got); each refused word is counted in :attr:`ValveProfile.refused`.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from enum import Enum

#: Control-word and status-word bits 0-3.
D, H, M, R = 0x1, 0x2, 0x4, 0x8
#: Status-word bits beyond the state: local mode (never set here), ramp running (no
#: ramps here), limit touched (setpoint clipped to +-100 %), control deviation.
LOCAL, RAMP_RUNNING, LIMIT_TOUCHED, CONTROL_DEVIATION = 0x10, 0x200, 0x400, 0x800


class ValveState(Enum):
    """A CiA 408 device state: its status bits R M H D and its level (0 init .. 3 active)."""

    # (status bits R M H D, level, number): the number keeps NOT_READY and FAULT_INIT apart
    NOT_READY = (0b0000, 0, 0)
    INIT = (0b1000, 0, 1)
    DISABLED = (0b1001, 1, 2)
    HOLD = (0b1011, 2, 3)
    ACTIVE = (0b1111, 3, 4)
    FAULT_REACTION = (0b0111, 3, 5)
    FAULT_HOLD = (0b0011, 2, 6)
    FAULT_DISABLED = (0b0001, 1, 7)
    FAULT_INIT = (0b0000, 0, 8)

    @property
    def status_bits(self) -> int:
        """Status word bits 0-3 (R M H D)."""
        return self.value[0]

    @property
    def level(self) -> int:
        """0 init, 1 disabled, 2 hold, 3 active."""
        return self.value[1]

    @property
    def is_fault(self) -> bool:
        """FAULT_REACTION or one of the fault states."""
        return self.name.startswith("FAULT")


NORMAL = (ValveState.INIT, ValveState.DISABLED, ValveState.HOLD, ValveState.ACTIVE)
FAULTED = (ValveState.FAULT_INIT, ValveState.FAULT_DISABLED, ValveState.FAULT_HOLD)


@dataclass(frozen=True)
class FaultReaction:
    """What a fault does: its EMCY error code and error register (0x1001), and the fault
    state it ends in (a level: 0 FAULT_INIT, 1 FAULT_DISABLED, 2 FAULT_HOLD)."""

    emcy_code: int
    error_register: int
    target_level: int


#: This valve's fault reactions. Command timeout: CiA 301 "RPDO timeout", communication
#: error; non-finite plant state: "software internal", generic error (the plant stays
#: frozen: no reset clears it); end stop: manufacturer-specific code, manufacturer error.
FAULT_REACTIONS = {
    "command_timeout": FaultReaction(0x8250, 0x11, 2),
    "non_finite": FaultReaction(0x6100, 0x01, 1),
    "end_stop": FaultReaction(0xFF01, 0x81, 2),
}


def requested_level(word: int) -> int:
    """The level the bits D, H, M of a control word ask a rising state for (0..3)."""
    if word & (M | H | D) == M | H | D:
        return 3
    if word & (H | D) == H | D:
        return 2
    return 1 if word & D else 0


class ValveProfile:
    """The device state machine of one CiA 408 valve.

    Starts in NOT_READY (TR0); :meth:`initialised` takes TR1. :meth:`command` takes a
    control word, :meth:`fault` / :meth:`clear` raise and clear fault conditions,
    :meth:`reaction_done` ends the fault reaction.

    Parameters
    ----------
    reactions : dict, optional
        Fault name -> :class:`FaultReaction` (default :data:`FAULT_REACTIONS`).

    Attributes
    ----------
    state : ValveState
    control_word : int
        The last control word received.
    conditions : set of str
        Fault conditions present now (a reset is refused while any is).
    refused : int
        Control words whose request the state machine refused.
    taken : Counter
        Transitions taken so far, by name (``"TR4"``).
    limit_touched, control_deviation : bool
        Status bits 10 and 11, set by the device.
    """

    def __init__(self, reactions: dict[str, FaultReaction] | None = None):
        self.reactions = dict(FAULT_REACTIONS if reactions is None else reactions)
        self.taken: Counter = Counter()
        self.refused = 0
        self.power_on()

    def power_on(self) -> None:
        """TR0: NOT_READY, control word 0, no fault condition (also an application reset)."""
        self.state = ValveState.NOT_READY
        self.control_word = 0
        self.conditions: set[str] = set()
        self.reaction_level = 0
        self.limit_touched = False
        self.control_deviation = False
        self.taken["TR0"] += 1

    def initialised(self) -> None:
        """TR1: the device is initialised (from NOT_READY only)."""
        if self.state is ValveState.NOT_READY:
            self._go(ValveState.INIT, "TR1")

    @property
    def status_word(self) -> int:
        """Status word 0x6041: state bits R M H D, limit touched (10), control deviation (11)."""
        return (self.state.status_bits | (LIMIT_TOUCHED if self.limit_touched else 0)
                | (CONTROL_DEVIATION if self.control_deviation else 0))

    def command(self, word: int) -> ValveState:
        """Take control word ``word`` (0x6040); returns the state it leads to."""
        rising = bool(word & R and not self.control_word & R)
        self.control_word = word & 0xFFFF
        refused = False
        if self.state in FAULTED:
            self._fault_down()
            if rising and self.conditions:
                refused = True
            elif rising:
                self._go(NORMAL[self.state.level], ("TR14", "TR10", "TR11")[self.state.level])
        if self.state in NORMAL:
            self._level_transitions()
        elif self.state in FAULTED:
            refused = refused or requested_level(word) > self.state.level
        else:  # NOT_READY, FAULT_REACTION: no control-word transition at all
            refused = requested_level(word) > 0
        self.refused += refused
        return self.state

    def fault(self, name: str) -> bool:
        """Fault condition ``name`` detected (one of :attr:`reactions`): TR8 to FAULT_REACTION.

        Returns True when it is new (the caller sends its EMCY), False while it was
        already present.
        """
        reaction = self.reactions[name]
        if name in self.conditions:
            return False
        self.conditions.add(name)
        before = self.state
        if before is ValveState.FAULT_REACTION:
            self.reaction_level = min(self.reaction_level, reaction.target_level)
        else:
            self.reaction_level = min(reaction.target_level, before.level)
            self._go(ValveState.FAULT_REACTION, "TR8")
        return True

    def clear(self, name: str) -> None:
        """Fault condition ``name`` is gone (the state stays until a reset)."""
        self.conditions.discard(name)

    def reaction_done(self) -> ValveState:
        """The fault reaction is over: TR9 / TR12 / TR13 to the fault state, then TR15 / TR16
        as the control word asks. Nothing outside FAULT_REACTION."""
        if self.state is ValveState.FAULT_REACTION:
            self._go(FAULTED[self.reaction_level], ("TR13", "TR12", "TR9")[self.reaction_level])
            self._fault_down()
        return self.state

    def spool_setpoint(self, setpoint: int, hold: int) -> int:
        """The spool position the valve drives to [increments]: ``setpoint`` (0x6300) in
        ACTIVE, ``hold`` (0x6314) in HOLD, 0 (closed) in every other state."""
        if self.state is ValveState.ACTIVE:
            return setpoint
        if self.state is ValveState.HOLD:
            return hold
        return 0

    def _level_transitions(self) -> None:
        word = self.control_word
        up = requested_level(word)
        while self.state.level < up:
            self._go(NORMAL[self.state.level + 1], ("TR2", "TR3", "TR4")[self.state.level])
        if self.state is ValveState.ACTIVE and not word & M:
            self._go(ValveState.HOLD, "TR5")
        if self.state is ValveState.HOLD and not word & (M | H):
            self._go(ValveState.DISABLED, "TR6")
        if self.state is ValveState.DISABLED and not word & (M | H | D):
            self._go(ValveState.INIT, "TR7")

    def _fault_down(self) -> None:
        word = self.control_word
        if self.state is ValveState.FAULT_HOLD and not word & (M | H):
            self._go(ValveState.FAULT_DISABLED, "TR15")
        if self.state is ValveState.FAULT_DISABLED and not word & (M | H | D):
            self._go(ValveState.FAULT_INIT, "TR16")

    def _go(self, state: ValveState, transition: str) -> None:
        self.state = state
        self.taken[transition] += 1
