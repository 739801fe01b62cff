"""The CiA 408 device state machine, state by state and control word by control word.

The tables are written from the profile's transition list (see
:mod:`hydrahil.devices.cia408_profile`), not from the code: one row per state, one cell
per control word 0x0..0xF (bits R M H D); ``*`` marks a word whose request is refused.
"""
from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hydrahil.devices.cia408_profile import FAULT_REACTIONS, ValveProfile, ValveState, requested_level

S = ValveState
ABBREVIATIONS = {"NR": S.NOT_READY, "IN": S.INIT, "DI": S.DISABLED, "HO": S.HOLD, "AC": S.ACTIVE,
                 "FR": S.FAULT_REACTION, "FH": S.FAULT_HOLD, "FD": S.FAULT_DISABLED, "FI": S.FAULT_INIT}

#: Previous control word without R, no fault condition present: words 0x8-0xF are a reset edge.
RISING_R = {
    S.NOT_READY:      "NR NR* NR NR* NR NR* NR NR*   NR NR* NR NR* NR NR* NR NR*",
    S.INIT:           "IN DI  IN HO  IN DI  IN AC    IN DI  IN HO  IN DI  IN AC",
    S.DISABLED:       "IN DI  DI HO  DI DI  DI AC    IN DI  DI HO  DI DI  DI AC",
    S.HOLD:           "IN DI  HO HO  HO HO  HO AC    IN DI  HO HO  HO HO  HO AC",
    S.ACTIVE:         "IN DI  HO HO  AC AC  AC AC    IN DI  HO HO  AC AC  AC AC",
    S.FAULT_REACTION: "FR FR* FR FR* FR FR* FR FR*   FR FR* FR FR* FR FR* FR FR*",
    S.FAULT_HOLD:     "FI FD  FH FH  FH FH  FH FH*   IN DI  HO HO  HO HO  HO AC",
    S.FAULT_DISABLED: "FI FD  FD FD* FD FD  FD FD*   IN DI  DI HO  DI DI  DI AC",
    S.FAULT_INIT:     "FI FI* FI FI* FI FI* FI FI*   IN DI  IN HO  IN DI  IN AC",
}

#: Previous control word with R held: no edge, so no reset.
HELD_R = {
    **{s: RISING_R[s] for s in (S.NOT_READY, S.INIT, S.DISABLED, S.HOLD, S.ACTIVE, S.FAULT_REACTION)},
    S.FAULT_HOLD:     "FI FD  FH FH  FH FH  FH FH*   FI FD  FH FH  FH FH  FH FH*",
    S.FAULT_DISABLED: "FI FD  FD FD* FD FD  FD FD*   FI FD  FD FD* FD FD  FD FD*",
    S.FAULT_INIT:     "FI FI* FI FI* FI FI* FI FI*   FI FI* FI FI* FI FI* FI FI*",
}

#: Previous control word without R, the fault condition still present: a reset edge is refused.
FAULT_PRESENT = {
    S.FAULT_HOLD:     "FI FD  FH FH  FH FH  FH FH*   FI* FD* FH* FH* FH* FH* FH* FH*",
    S.FAULT_DISABLED: "FI FD  FD FD* FD FD  FD FD*   FI* FD* FD* FD* FD* FD* FD* FD*",
    S.FAULT_INIT:     "FI FI* FI FI* FI FI* FI FI*   FI* FI* FI* FI* FI* FI* FI* FI*",
}

#: The level bits M H D a master holds in each state (the word that got it there).
HELD_BITS = {S.NOT_READY: 0, S.INIT: 0, S.DISABLED: 0x1, S.HOLD: 0x3, S.ACTIVE: 0x7, S.FAULT_REACTION: 0x7,
             S.FAULT_HOLD: 0x7, S.FAULT_DISABLED: 0x7, S.FAULT_INIT: 0x0}


def cells(row: str):
    """(state, refused) per control word 0x0..0xF of a table row."""
    out = [(ABBREVIATIONS[c.rstrip("*")], c.endswith("*")) for c in row.split()]
    assert len(out) == 16
    return out


def profile_in(state: ValveState, r_held: bool, keep_fault: bool = False) -> ValveProfile:
    """A profile brought to ``state`` along allowed transitions, its last word the state's level
    bits (with R when ``r_held``), its fault condition cleared unless ``keep_fault``."""
    p = ValveProfile()
    r = 0x8 if r_held else 0
    if state is S.NOT_READY:
        p.command(r)
    else:
        p.initialised()
        start = {S.FAULT_HOLD: 0x7, S.FAULT_DISABLED: 0x3, S.FAULT_INIT: 0x0}.get(state, HELD_BITS[state])
        p.command(start | r)
        fault = {S.FAULT_HOLD: "command_timeout", S.FAULT_DISABLED: "non_finite", S.FAULT_INIT: "end_stop",
                 S.FAULT_REACTION: "command_timeout"}.get(state)
        if fault is not None:
            assert p.fault(fault)
            if state is not S.FAULT_REACTION:
                p.reaction_done()
                p.command(HELD_BITS[state] | r)
                if not keep_fault:
                    p.clear(fault)
    assert p.state is state
    p.refused = 0
    return p


def table_cases(table, r_held, keep_fault=False):
    for state, row in table.items():
        for word, (expected, refused) in enumerate(cells(row)):
            yield pytest.param(state, word, expected, refused, r_held, keep_fault,
                               id=f"{state.name}-{word:04b}")


@pytest.mark.parametrize("state, word, expected, refused, r_held, keep_fault",
                         [*table_cases(RISING_R, False), *table_cases(HELD_R, True),
                          *table_cases(FAULT_PRESENT, False, True)])
def test_state_by_control_word(state, word, expected, refused, r_held, keep_fault):
    p = profile_in(state, r_held, keep_fault)
    assert p.command(word) is expected
    assert p.state is expected
    assert p.refused == int(refused)
    assert p.control_word == word


@pytest.mark.parametrize("state", list(S))
def test_bits_4_to_15_do_not_steer(state):
    """The device control commands are the four low-order bits of the control word."""
    for word in range(16):
        low, high = profile_in(state, False), profile_in(state, False)
        assert low.command(word) is high.command(word | 0xFFF0)


def test_status_words():
    bits = {S.NOT_READY: 0b0000, S.INIT: 0b1000, S.DISABLED: 0b1001, S.HOLD: 0b1011, S.ACTIVE: 0b1111,
            S.FAULT_REACTION: 0b0111, S.FAULT_HOLD: 0b0011, S.FAULT_DISABLED: 0b0001, S.FAULT_INIT: 0b0000}
    for state, expected in bits.items():
        p = profile_in(state, False)
        assert p.status_word == expected, state
        p.limit_touched = p.control_deviation = True
        assert p.status_word == expected | 0x400 | 0x800


def test_transition_numbers_of_one_write():
    p = ValveProfile()
    p.initialised()
    p.command(0x7)
    assert p.taken == {"TR0": 1, "TR1": 1, "TR2": 1, "TR3": 1, "TR4": 1}
    p.command(0x0)
    assert {k: p.taken[k] for k in ("TR5", "TR6", "TR7")} == {"TR5": 1, "TR6": 1, "TR7": 1}


@pytest.mark.parametrize("start_word, fault, expected", [
    (0x0, "command_timeout", S.FAULT_INIT),       # never above the level the fault came from
    (0x2, "command_timeout", S.FAULT_INIT),       # INIT held with H alone: TR15 would not take it down
    (0x1, "command_timeout", S.FAULT_DISABLED),
    (0x5, "command_timeout", S.FAULT_DISABLED),   # DISABLED held with M: TR15 would not take it down
    (0x3, "command_timeout", S.FAULT_HOLD),
    (0x7, "command_timeout", S.FAULT_HOLD),       # TR9
    (0x7, "non_finite", S.FAULT_DISABLED),        # TR12
    (0x7, "end_stop", S.FAULT_HOLD),
])
def test_fault_reaction_ends_in_the_lower_of_target_and_origin(start_word, fault, expected):
    p = ValveProfile()
    p.initialised()
    p.command(start_word)
    assert p.fault(fault)
    assert p.state is S.FAULT_REACTION
    assert p.reaction_done() is expected


def test_second_fault_lowers_the_reaction_and_sends_no_second_emcy():
    p = ValveProfile()
    p.initialised()
    p.command(0x7)
    assert p.fault("command_timeout")
    assert not p.fault("command_timeout")          # already present: no new EMCY
    assert p.fault("non_finite")
    assert p.reaction_done() is S.FAULT_DISABLED
    assert p.conditions == {"command_timeout", "non_finite"}


def test_reaction_done_follows_the_control_word_down():
    p = ValveProfile()
    p.initialised()
    p.command(0x7)
    p.fault("command_timeout")
    assert p.command(0x0) is S.FAULT_REACTION      # nothing happens during the reaction
    assert p.reaction_done() is S.FAULT_INIT       # TR9, TR15, TR16
    assert p.reaction_done() is S.FAULT_INIT       # nothing outside FAULT_REACTION


def test_reset_needs_every_condition_cleared():
    p = profile_in(S.FAULT_HOLD, False, keep_fault=True)
    p.fault("end_stop")
    p.reaction_done()
    p.clear("command_timeout")
    assert p.command(0xB) is S.FAULT_HOLD and p.refused == 1
    p.command(0x3)
    p.clear("end_stop")
    assert p.command(0xB) is S.HOLD


def test_power_on_is_an_application_reset():
    p = profile_in(S.FAULT_DISABLED, False, keep_fault=True)
    p.power_on()
    assert (p.state, p.control_word, p.conditions) == (S.NOT_READY, 0, set())
    p.initialised()
    assert p.state is S.INIT
    p.initialised()
    assert p.state is S.INIT and p.taken["TR1"] == 2


@pytest.mark.parametrize("state, expected", [(S.ACTIVE, 1234), (S.HOLD, -77)]
                         + [(s, 0) for s in S if s not in (S.ACTIVE, S.HOLD)])
def test_spool_setpoint_per_state(state, expected):
    assert profile_in(state, False).spool_setpoint(1234, -77) == expected


def test_requested_level():
    assert [requested_level(w) for w in range(8)] == [0, 1, 0, 2, 0, 1, 0, 3]


def test_every_fault_has_a_reaction_that_ends_in_a_fault_state():
    for reaction in FAULT_REACTIONS.values():
        assert 0 <= reaction.target_level <= 2
        assert reaction.error_register & 0x01   # generic error bit with every error


@settings(max_examples=300, deadline=None)
@given(st.lists(st.one_of(st.integers(0, 0xFFFF), st.sampled_from(sorted(FAULT_REACTIONS)),
                          st.sampled_from(["done", "clear"])), max_size=60))
def test_sequences_never_leave_a_fault_without_a_reset(events):
    """Whatever the order of words, faults and reaction ends: a fault state is left only on a
    rising R with no fault condition present, and the control word never raises its level."""
    p = ValveProfile()
    p.initialised()
    for event in events:
        before, conditions, previous = p.state, set(p.conditions), p.control_word
        if isinstance(event, int):
            after = p.command(event)
            if before in (S.FAULT_INIT, S.FAULT_DISABLED, S.FAULT_HOLD):
                reset = bool(event & 0x8 and not previous & 0x8) and not conditions
                assert after.is_fault != reset
                if after.is_fault:
                    assert after.level <= before.level
        elif event == "done":
            after = p.reaction_done()
        elif event == "clear":
            for name in conditions:
                p.clear(name)
            after = p.state
        else:
            new = p.fault(event)
            after = p.state
            assert new == (event not in conditions)
            assert after is (S.FAULT_REACTION if new else before)
        assert after is not S.NOT_READY
        assert p.spool_setpoint(100, 50) == {S.ACTIVE: 100, S.HOLD: 50}.get(after, 0)
