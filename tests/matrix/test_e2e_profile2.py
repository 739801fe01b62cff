"""E2E profile-2 receive check against the AUTOSAR state machine, and the CRC against cantools.

The reference below is transcribed from the published description of ``E2E_P02Check``
(AUTOSAR E2E library, R4.2 and later: MaxDeltaCounter grows by one per call, a jump
beyond it is WRONGSEQUENCE and resynchronises when SyncCounterInit > 0, SYNC until
SyncCounterInit frames in sequence, REPEATED and NONEWDATA count towards
MaxNoNewOrRepeatedData). It is written here from the text, not from hydrahil's code.
"""
import subprocess
import sys

import pytest
from cantools.autosar import compute_profile2_crc
from hypothesis import given, settings
from hypothesis import strategies as st

from hydrahil.matrix.e2e import PASSING, E2EReceiver, Verdict, protect

DATA_ID, LENGTH = 0x5A, 8


class ReferenceP02Check:
    """AUTOSAR ``E2E_P02Check`` state and status, for a CRC that is already known good."""

    def __init__(self, max_delta_counter_init, sync_counter_init, max_no_new_or_repeated_data):
        self.init, self.sync_init, self.max_no_new = max_delta_counter_init, sync_counter_init, max_no_new_or_repeated_data
        self.last_valid = 0
        self.max_delta = 0
        self.wait_for_first = True
        self.lost_data = 0
        self.sync_counter = 0
        self.no_new_or_repeated = 0

    def _sync(self, status):
        if self.no_new_or_repeated <= self.max_no_new:
            self.no_new_or_repeated = 0
            if self.sync_counter > 0:
                self.sync_counter -= 1
                return "SYNC"
            return status
        self.no_new_or_repeated = 0
        self.sync_counter = self.sync_init
        return "SYNC"

    def check(self, new_data_available, received_counter=None):
        if self.max_delta < 15:
            self.max_delta += 1
        if not new_data_available:
            if self.no_new_or_repeated < 15:
                self.no_new_or_repeated += 1
            return "NONEWDATA"
        if self.wait_for_first:
            self.wait_for_first = False
            self.max_delta = self.init
            self.last_valid = received_counter
            return "INITIAL"
        delta = received_counter - self.last_valid
        if delta < 0:
            delta += 16
        if delta == 0:
            if self.no_new_or_repeated < 15:
                self.no_new_or_repeated += 1
            return "REPEATED"
        if delta == 1 or delta <= self.max_delta:
            self.max_delta = self.init
            self.last_valid = received_counter
            self.lost_data = delta - 1
            return self._sync("OK" if delta == 1 else "OKSOMELOST")
        self.no_new_or_repeated = 0
        self.sync_counter = self.sync_init
        if self.sync_counter > 0:
            self.max_delta = self.init
            self.last_valid = received_counter
        return "WRONGSEQUENCE"


AUTOSAR_NAME = {Verdict.OK: "OK", Verdict.OK_SOME_LOST: "OKSOMELOST", Verdict.INITIAL: "INITIAL",
                Verdict.REPEATED: "REPEATED", Verdict.WRONG_SEQUENCE: "WRONGSEQUENCE", Verdict.SYNC: "SYNC",
                Verdict.NO_NEW_DATA: "NONEWDATA"}


def frame(counter, body=b"\x11\x22\x33\x44\x55\x66"):
    payload = bytearray(b"\x00\x00" + body)
    protect(payload, counter, DATA_ID)
    assert payload[0] == compute_profile2_crc(bytes(payload), DATA_ID)  # the oracle's CRC
    return bytes(payload)


# a sender that mostly steps by one, sometimes loses, repeats, jumps or goes quiet
events = st.lists(st.one_of(st.sampled_from([1, 1, 1, 1, 2, 3, 0]), st.integers(0, 15), st.none()),
                  min_size=1, max_size=80)


@settings(max_examples=400, deadline=None)
@given(init=st.integers(0, 15), sync_init=st.integers(0, 4), max_no_new=st.integers(0, 15),
       first=st.integers(0, 15), steps=events)
def test_receiver_follows_the_autosar_profile2_state_machine(init, sync_init, max_no_new, first, steps):
    receiver = E2EReceiver(DATA_ID, LENGTH, max_delta_counter_init=init, sync_counter_init=sync_init,
                           max_no_new_or_repeated_data=max_no_new)
    reference = ReferenceP02Check(init, sync_init, max_no_new)
    counter = first
    lost = 0
    for k, step in enumerate([0, *steps]):
        if step is None:  # a receive cycle without a frame
            verdict, expected = receiver.no_new_data(), reference.check(False)
        else:
            counter = (counter + step) % 16
            verdict, expected = receiver.check(frame(counter)), reference.check(True, counter)
            if expected in ("OK", "OKSOMELOST", "SYNC"):
                lost += reference.lost_data
        assert AUTOSAR_NAME[verdict] == expected, (k, step)
        assert receiver.last_counter == reference.last_valid or reference.wait_for_first
    assert receiver.lost == lost


def test_only_ok_ok_some_lost_and_initial_pass():
    assert PASSING == {Verdict.OK, Verdict.OK_SOME_LOST, Verdict.INITIAL}


def test_counter_jump_beyond_the_window_is_a_wrong_sequence_and_never_passes():
    receiver = E2EReceiver(DATA_ID, LENGTH, max_delta_counter_init=2)
    assert receiver.check(frame(5)) is Verdict.INITIAL
    assert receiver.check(frame(8)) is Verdict.OK_SOME_LOST   # 2 lost: within Init + 1
    assert receiver.check(frame(12)) is Verdict.WRONG_SEQUENCE  # 3 lost: beyond
    assert receiver.check(frame(9)) is Verdict.OK and receiver.lost == 2


def test_a_frame_failing_length_or_crc_leaves_the_counter_state_alone():
    receiver = E2EReceiver(DATA_ID, LENGTH, max_delta_counter_init=1)
    receiver.check(frame(0))
    bad = bytearray(frame(3))
    bad[4] ^= 0x01
    for _ in range(10):  # would widen AUTOSAR's window by one each (one call per cycle there)
        assert receiver.check(bytes(bad)) is Verdict.CRC
        assert receiver.check(frame(3)[:5]) is Verdict.LENGTH
    assert receiver.check(frame(3)) is Verdict.WRONG_SEQUENCE


def test_silent_cycles_from_receive_times_widen_the_window():
    receiver = E2EReceiver(DATA_ID, LENGTH, cycle_s=1e-3, max_delta_counter_init=1)
    assert receiver.check(frame(0), 0.010) is Verdict.INITIAL
    assert receiver.check(frame(6), 0.0161) is Verdict.OK_SOME_LOST  # 5 cycles lost, 5 silent
    assert receiver.silent_cycles == 5 and receiver.lost == 5
    assert receiver.check(frame(10), 0.0170) is Verdict.WRONG_SEQUENCE  # 3 lost, none silent
    assert receiver.check(frame(7), 0.01705) is Verdict.OK  # a copy 50 us later: no silent cycle
    assert receiver.silent_cycles == 5


def test_after_a_timeout_a_new_counter_passes_and_a_frozen_one_does_not():
    receiver = E2EReceiver(DATA_ID, LENGTH, max_delta_counter_init=1)
    receiver.check(frame(4))
    receiver.reset()
    assert receiver.check(frame(4)) is Verdict.REPEATED   # frozen sender
    receiver.reset()
    assert receiver.check(frame(4)) is Verdict.REPEATED
    assert receiver.check(frame(13)) is Verdict.INITIAL and receiver.lost == 0  # restarted sender
    assert receiver.check(frame(14)) is Verdict.OK


def test_the_e2e_module_does_not_load_the_code_generator():
    code = ("import sys, hydrahil.matrix.e2e; "
            "sys.exit('hydrahil.matrix.compiled_codec' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


@pytest.mark.parametrize("length", [2, 4, 8, 64])
def test_protect_writes_cantools_crc_for_every_counter(length):
    for counter in range(16):
        payload = bytearray(range(length))
        protect(payload, counter, 200)
        assert payload[1] & 0x0F == counter and payload[1] >> 4 == 0
        assert payload[0] == compute_profile2_crc(bytes(payload), 200)


@settings(max_examples=300, deadline=None)
@given(st.binary(min_size=2, max_size=64), st.integers(0, 255))
def test_crc_of_one_length_equals_cantools(payload, data_id):
    """The per-length unrolled CRC (encode and check use it) is the profile-2 CRC of cantools."""
    from hydrahil.matrix.crc import profile2_crc_of_length

    assert profile2_crc_of_length(len(payload))(payload, data_id) == compute_profile2_crc(payload, data_id)
