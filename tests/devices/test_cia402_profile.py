"""The CiA 402 state machine and profile velocity ramps of the drive, against a table
written from the profile (IEC 61800-7-201 / CiA 402) and against canopen's own tables."""
from __future__ import annotations

import itertools

import pytest
from canopen.profiles.p402 import State402

from hydrahil.devices.cia402_profile import Command, DriveProfile, DriveState, decode_command

S = DriveState
#: Device control commands by bits 7, 3, 2, 1, 0 of the control word ("x": either).
COMMAND_BITS = {
    Command.SHUTDOWN: "0xx110",
    Command.SWITCH_ON: "0x0111",
    Command.ENABLE_OPERATION: "0x1111",
    Command.DISABLE_VOLTAGE: "0xxx0x",
    Command.QUICK_STOP: "0xx01x",
}
BIT_ORDER = (7, None, 3, 2, 1, 0)  # the pattern's second column stands for bits 4-6, never looked at

#: The profile's state table: state -> {command: next state}; a command not listed keeps
#: the state (refused unless it is the command that holds it).
PROFILE_TABLE = {
    S.SWITCH_ON_DISABLED: {Command.SHUTDOWN: S.READY_TO_SWITCH_ON},
    S.READY_TO_SWITCH_ON: {Command.SWITCH_ON: S.SWITCHED_ON, Command.ENABLE_OPERATION: S.OPERATION_ENABLED,
                           Command.DISABLE_VOLTAGE: S.SWITCH_ON_DISABLED, Command.QUICK_STOP: S.SWITCH_ON_DISABLED},
    S.SWITCHED_ON: {Command.ENABLE_OPERATION: S.OPERATION_ENABLED, Command.SHUTDOWN: S.READY_TO_SWITCH_ON,
                    Command.DISABLE_VOLTAGE: S.SWITCH_ON_DISABLED, Command.QUICK_STOP: S.SWITCH_ON_DISABLED},
    S.OPERATION_ENABLED: {Command.SWITCH_ON: S.SWITCHED_ON, Command.SHUTDOWN: S.READY_TO_SWITCH_ON,
                          Command.DISABLE_VOLTAGE: S.SWITCH_ON_DISABLED, Command.QUICK_STOP: S.QUICK_STOP_ACTIVE},
    S.QUICK_STOP_ACTIVE: {Command.DISABLE_VOLTAGE: S.SWITCH_ON_DISABLED},  # + enable operation for codes 5-8
    S.FAULT_REACTION_ACTIVE: {},
    S.FAULT: {Command.FAULT_RESET: S.SWITCH_ON_DISABLED},
    S.NOT_READY_TO_SWITCH_ON: {},
}
WORDS = {Command.SHUTDOWN: 0x06, Command.SWITCH_ON: 0x07, Command.ENABLE_OPERATION: 0x0F,
         Command.DISABLE_VOLTAGE: 0x00, Command.QUICK_STOP: 0x02, Command.FAULT_RESET: 0x80}
HOLDS = {S.SWITCH_ON_DISABLED: {Command.DISABLE_VOLTAGE, Command.QUICK_STOP},
         S.READY_TO_SWITCH_ON: {Command.SHUTDOWN}, S.SWITCHED_ON: {Command.SWITCH_ON},
         S.OPERATION_ENABLED: {Command.ENABLE_OPERATION}, S.QUICK_STOP_ACTIVE: {Command.QUICK_STOP},
         S.FAULT_REACTION_ACTIVE: {Command.DISABLE_VOLTAGE}, S.FAULT: {Command.DISABLE_VOLTAGE},
         S.NOT_READY_TO_SWITCH_ON: {Command.DISABLE_VOLTAGE}}


def matches(pattern: str, word: int) -> bool:
    return all(c == "x" or bit is None or ((word >> bit) & 1) == int(c) for c, bit in zip(pattern, BIT_ORDER, strict=False))


def profile_in(state: DriveState, quick_stop_option: int = 2) -> DriveProfile:
    """A profile brought into ``state`` by commands only (no automatic transition after)."""
    p = DriveProfile()
    p.quick_stop_option = quick_stop_option
    if state is S.NOT_READY_TO_SWITCH_ON:
        return p
    p.step(1e-3)
    path = {S.READY_TO_SWITCH_ON: [0x06], S.SWITCHED_ON: [0x06, 0x07], S.OPERATION_ENABLED: [0x06, 0x07, 0x0F],
            S.QUICK_STOP_ACTIVE: [0x06, 0x07, 0x0F, 0x02]}.get(state, [])
    for word in path:
        p.command(word)
    if state in (S.FAULT_REACTION_ACTIVE, S.FAULT):
        p.fault(0x8250)
        if state is S.FAULT:
            p.step(1e-3)
    assert p.state is state
    return p


@pytest.mark.parametrize("word", range(0x100))
def test_every_control_word_decodes_as_the_profile_table_says(word):
    named = [cmd for cmd, pattern in COMMAND_BITS.items() if matches(pattern, word)]
    if word & 0x80:
        assert named == []
        assert decode_command(word, 0x00) is Command.FAULT_RESET
        assert decode_command(word, 0x80) is None  # only the rising edge resets
    else:
        assert len(named) == 1
        assert decode_command(word, 0x00) is named[0]


@pytest.mark.parametrize("state,command", list(itertools.product(PROFILE_TABLE, WORDS)))
def test_state_table(state, command):
    p = profile_in(state)
    refused_before = p.refused
    after = p.command(WORDS[command])
    expected = PROFILE_TABLE[state].get(command, state)
    assert after is expected
    refused = expected is state and command not in HOLDS[state]
    assert p.refused - refused_before == int(refused)


def test_quick_stop_active_returns_to_operation_enabled_only_with_codes_that_stay():
    for option, allowed in ((0, False), (1, False), (2, False), (5, True), (6, True)):
        p = profile_in(S.QUICK_STOP_ACTIVE, quick_stop_option=option)
        assert p.command(0x0F) is (S.OPERATION_ENABLED if allowed else S.QUICK_STOP_ACTIVE), option
        assert p.refused == int(not allowed)


@pytest.mark.parametrize("pair", sorted(State402.TRANSITIONTABLE, key=str))
def test_canopen_transition_table_holds(pair):
    """Every transition of canopen's State402 table takes this profile where it says."""
    source, target = pair
    if source == "START":
        assert DriveProfile().state.value == target
        return
    word = State402.TRANSITIONTABLE[pair]
    p = profile_in(S(source), quick_stop_option=6)
    if source in ("NOT READY TO SWITCH ON", "FAULT REACTION ACTIVE"):  # automatic transitions 1 and 14
        p.step(1e-3)
    else:
        if source == "FAULT":
            p.command(0x00)
        p.command(word)
    assert p.state.value == target


@pytest.mark.parametrize("state", list(S))
def test_status_word_shows_the_state_by_canopens_masks(state):
    p = profile_in(state)
    word = p.statusword(actual=0.0)
    shown = [name for name, (mask, bits) in State402.SW_MASK.items() if word & mask == bits]
    assert shown == [state.value]


@pytest.mark.parametrize("state", [s for s in S if s is not S.FAULT_REACTION_ACTIVE])
def test_canopens_path_reaches_operation_enabled_one_word_per_step(state):
    """canopen's own rule for the next state (BaseNode402._next_state) walks this drive
    from every state to OPERATION ENABLED."""
    p = profile_in(state)
    p.command(0x00) if state is S.FAULT else None
    for _ in range(8):
        name = p.state.value
        if name == "OPERATION ENABLED":
            break
        nxt = "OPERATION ENABLED" if (name, "OPERATION ENABLED") in State402.TRANSITIONTABLE \
            else State402.next_state_indirect(name)
        word = State402.TRANSITIONTABLE.get((name, nxt), p.controlword)
        p.command(word)
        p.step(1e-3)
    assert p.state is S.OPERATION_ENABLED


def run(p: DriveProfile, seconds: float, dt: float = 1e-3) -> list[float]:
    return [p.step(dt) for _ in range(round(seconds / dt))]


def test_profile_velocity_ramps_with_acceleration_and_deceleration():
    p = profile_in(S.OPERATION_ENABLED)
    p.acceleration, p.deceleration = 10_000.0, 20_000.0
    p.target = 1000.0
    assert run(p, 0.05)[-1] == pytest.approx(500.0)
    assert run(p, 0.06)[-1] == pytest.approx(1000.0)
    assert p.statusword(actual=999.0) & 0x400  # target reached
    assert not p.statusword(actual=990.0) & 0x400  # outside the 2 rpm window
    p.target = 0.0
    assert run(p, 0.025)[-1] == pytest.approx(500.0)
    p.target = -1000.0  # through zero: decelerate, then accelerate
    demands = run(p, 0.125)
    assert demands[24] == pytest.approx(0.0) and demands[-1] == pytest.approx(-1000.0)


def test_halt_target_limit_and_mode():
    p = profile_in(S.OPERATION_ENABLED)
    p.target = 2000.0
    assert run(p, 0.01)[-1] == pytest.approx(1500.0)  # max profile velocity
    assert p.statusword(actual=1500.0) & 0x800  # internal limit active
    p.command(0x10F)  # halt
    assert run(p, 0.01)[-1] == 0.0 and p.state is S.OPERATION_ENABLED
    p.command(0x0F)
    p.mode = 0
    assert run(p, 0.01)[-1] == 0.0


@pytest.mark.parametrize("option,rate,final", [(0, None, S.SWITCH_ON_DISABLED), (1, 10_000.0, S.SWITCH_ON_DISABLED),
                                               (2, 4_000.0, S.SWITCH_ON_DISABLED), (5, 10_000.0, S.QUICK_STOP_ACTIVE),
                                               (6, 4_000.0, S.QUICK_STOP_ACTIVE)])
def test_quick_stop_ramps_then_follows_its_option_code(option, rate, final):
    p = profile_in(S.OPERATION_ENABLED, quick_stop_option=option)
    p.deceleration, p.quick_stop_deceleration = 10_000.0, 4_000.0
    p.target = 800.0
    run(p, 0.01)
    p.command(0x02)
    assert p.state is S.QUICK_STOP_ACTIVE
    demands = run(p, 0.3)
    if rate is None:
        assert demands[0] == 0.0
    else:
        assert demands[9] == pytest.approx(800.0 - rate * 0.01)
        assert demands[round(800.0 / rate / 1e-3) + 1] == 0.0
    assert p.state is final
    assert p.statusword(actual=0.0) & 0x1000  # speed zero


def test_fault_reaction_ramps_then_fault_and_reset_needs_an_edge():
    p = profile_in(S.OPERATION_ENABLED)
    p.quick_stop_deceleration = 10_000.0
    p.target = 500.0
    run(p, 0.01)
    p.fault(0x8250)
    assert p.state is S.FAULT_REACTION_ACTIVE and p.error_code == 0x8250
    assert run(p, 0.01)[-1] == pytest.approx(400.0)
    p.command(0x80)  # fault reset edge while still reacting: lost
    run(p, 0.05)
    assert p.state is S.FAULT
    p.command(0x80)  # bit 7 held: no edge
    assert p.state is S.FAULT
    p.command(0x00)
    assert p.command(0x80) is S.SWITCH_ON_DISABLED and p.error_code == 0


def test_fault_at_once_and_persistent_fault_refuses_reset():
    p = profile_in(S.OPERATION_ENABLED)
    p.target = 500.0
    run(p, 0.01)
    p.fault(0x6100, persistent=True, at_once=True)
    assert run(p, 1e-3) == [0.0] and p.state is S.FAULT
    p.fault(0x8250)  # a second fault keeps the first code
    assert p.error_code == 0x6100
    p.command(0x00)
    assert p.command(0x80) is S.FAULT and p.refused == 1
    p.reset()
    assert p.state is S.NOT_READY_TO_SWITCH_ON and p.error_code == 0


def test_held_word_takes_effect_after_an_automatic_transition():
    p = DriveProfile()
    p.command(0x06)  # shutdown while still initialising: nothing yet
    assert p.state is S.NOT_READY_TO_SWITCH_ON
    p.step(1e-3)
    assert p.state is S.READY_TO_SWITCH_ON
