"""E2E profiles 1, 4 and 5 beside 2: CRCs against cantools and crccheck, the receive check
against AUTOSAR's state machines, and the profile chosen per message from the DBC.

The reference below is transcribed from the published description of ``E2E_P04Check`` and
``E2E_P05Check`` (AUTOSAR E2E library, R4.2 and later): with new data and a right CRC, the
counter's delta to the last received one (modulo the counter range) is 0: REPEATED, 1: OK,
up to MaxDeltaCounter: OKSOMELOST, else WRONGSEQUENCE, and in every case the received
counter becomes the reference; a wrong CRC is ERROR and changes nothing. hydrahil lets the
first frame (and the first new counter after a receive timeout) pass as INITIAL, and keeps
the reference after a WRONGSEQUENCE unless SyncCounterInit > 0 (replays stay harmless).
"""
import crccheck
import pytest
from cantools.autosar import apply_profile5_crc, check_profile5_crc, compute_profile2_crc, compute_profile5_crc
from hypothesis import given, settings
from hypothesis import strategies as st

from hydrahil.errors import DbcError
from hydrahil.matrix.codec import MatrixCodec
from hydrahil.matrix.e2e import E2EReceiver, Verdict, protect
from hydrahil.matrix.e2e_profiles import DATA_ID_ALT, DATA_ID_BOTH, DATA_ID_LOW, DATA_ID_NIBBLE


class _Crc8SaeJ1850Zero(crccheck.crc.Crc8Base):
    """CRC-8 SAE J1850 from 0x00 without final XOR: what ``E2E_P01Protect``'s chained calls compute."""

    _poly, _initvalue, _xor_output = 0x1D, 0x00, 0x00


def p01_reference_crc(payload: bytes, data_id: int, mode: int) -> int:
    low, high = data_id & 0xFF, data_id >> 8 & 0xFF
    counter = payload[1] & 0x0F
    head = {DATA_ID_BOTH: [low, high], DATA_ID_LOW: [low], DATA_ID_NIBBLE: [low, 0],
            DATA_ID_ALT: [low if counter % 2 == 0 else high]}[mode]
    return _Crc8SaeJ1850Zero().calc(bytes(head) + payload[1:])


@settings(max_examples=300, deadline=None)
@given(st.binary(min_size=4, max_size=64), st.integers(0, 0xFFFF), st.integers(0, 255))
def test_profile5_equals_cantools(payload, data_id, counter):
    sealed = bytearray(payload)
    protect(sealed, counter, data_id, profile=5)
    assert sealed[2] == counter and sealed[3:] == payload[3:]
    assert sealed == apply_profile5_crc(bytes(sealed), data_id)
    assert check_profile5_crc(bytes(sealed), data_id)
    assert sealed[0] | sealed[1] << 8 == compute_profile5_crc(bytes(sealed), data_id)


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=2, max_size=64), st.integers(0, 255), st.integers(0, 15))
def test_profile2_still_equals_cantools(payload, data_id, counter):
    sealed = bytearray(payload)
    protect(sealed, counter, data_id)
    assert sealed[0] == compute_profile2_crc(bytes(sealed), data_id) and sealed[1] & 0x0F == counter


@settings(max_examples=300, deadline=None)
@given(st.binary(min_size=2, max_size=64), st.integers(0, 0xFFFF), st.integers(0, 14),
       st.sampled_from([DATA_ID_BOTH, DATA_ID_ALT, DATA_ID_LOW, DATA_ID_NIBBLE]))
def test_profile1_equals_crccheck(payload, data_id, counter, mode):
    sealed = bytearray(payload)
    protect(sealed, counter, data_id, profile=1, data_id_mode=mode)
    assert sealed[1] & 0x0F == counter
    if mode == DATA_ID_NIBBLE:
        assert sealed[1] >> 4 == data_id >> 8 & 0x0F
    assert sealed[0] == p01_reference_crc(bytes(sealed), data_id, mode)
    assert E2EReceiver(data_id, len(sealed), profile=1, data_id_mode=mode).check(bytes(sealed)) is Verdict.INITIAL


def test_profile1_refuses_counter_15_and_a_wrong_data_id_nibble():
    sealed = bytearray(8)
    protect(sealed, 3, 0x1234, profile=1, data_id_mode=DATA_ID_NIBBLE)
    wrong_nibble = bytearray(sealed)
    wrong_nibble[1] ^= 0x10
    protect(wrong_nibble, 3, 0x1234, profile=1, data_id_mode=DATA_ID_LOW)  # right CRC, wrong nibble
    wrong_nibble[1] = (wrong_nibble[1] & 0x0F) | 0x50
    wrong_nibble[0] = p01_reference_crc(bytes(wrong_nibble), 0x1234, DATA_ID_NIBBLE)
    receiver = E2EReceiver(0x1234, 8, profile=1, data_id_mode=DATA_ID_NIBBLE)
    assert receiver.check(bytes(wrong_nibble)) is Verdict.CRC
    fifteen = bytearray(8)
    fifteen[1] = 0x1F
    fifteen[0] = p01_reference_crc(bytes(fifteen), 0x1234, DATA_ID_NIBBLE)
    assert receiver.check(bytes(fifteen)) is Verdict.CRC
    assert receiver.check(bytes(sealed)) is Verdict.INITIAL


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=12, max_size=64), st.integers(0, 0xFFFFFFFF), st.integers(0, 0xFFFF))
def test_profile4_header_and_crc32p4_equal_crccheck(payload, data_id, counter):
    sealed = bytearray(payload)
    protect(sealed, counter, data_id, profile=4)
    assert int.from_bytes(sealed[0:2], "big") == len(sealed)
    assert int.from_bytes(sealed[2:4], "big") == counter
    assert int.from_bytes(sealed[4:8], "big") == data_id
    crc = crccheck.crc.Crc32Autosar().calc(bytes(sealed[:8] + sealed[12:]))
    assert int.from_bytes(sealed[8:12], "big") == crc
    receiver = E2EReceiver(data_id, len(sealed), profile=4)
    assert receiver.check(bytes(sealed)) is Verdict.INITIAL
    other_id = E2EReceiver(data_id ^ 1, len(sealed), profile=4)
    assert other_id.check(bytes(sealed)) is Verdict.CRC  # a right CRC for another data ID is ERROR


class ReferenceP05Check:
    """AUTOSAR ``E2E_P04Check`` / ``E2E_P05Check`` status for frames of known CRC."""

    def __init__(self, max_delta_counter, modulo, adopt_wrong_sequence):
        self.max_delta, self.modulo, self.adopt = max_delta_counter, modulo, adopt_wrong_sequence
        self.counter = None

    def check(self, crc_ok, received_counter):
        if not crc_ok:
            return "ERROR"
        if self.counter is None:  # hydrahil's INITIAL: the first frame
            self.counter = received_counter
            return "INITIAL"
        delta = (received_counter - self.counter) % self.modulo
        if delta > self.max_delta and delta != 1:
            if self.adopt:
                self.counter = received_counter
            return "WRONGSEQUENCE"
        self.counter = received_counter
        if delta == 0:
            return "REPEATED"
        return "OK" if delta == 1 else "OKSOMELOST"


AUTOSAR_NAME = {Verdict.OK: "OK", Verdict.OK_SOME_LOST: "OKSOMELOST", Verdict.INITIAL: "INITIAL",
                Verdict.REPEATED: "REPEATED", Verdict.WRONG_SEQUENCE: "WRONGSEQUENCE", Verdict.CRC: "ERROR"}


@settings(max_examples=400, deadline=None)
@given(profile=st.sampled_from([4, 5]), max_delta=st.integers(0, 15), sync_init=st.integers(0, 2),
       first=st.integers(0, 0xFFFF),
       steps=st.lists(st.tuples(st.one_of(st.sampled_from([1, 1, 1, 2, 3, 0, -1]), st.integers(0, 0xFFFF)),
                                st.booleans()), min_size=1, max_size=60))
def test_receiver_follows_the_autosar_profile4_and_5_state_machines(profile, max_delta, sync_init, first, steps):
    modulo, length, data_id = (1 << 16, 16, 0x00C0FFEE) if profile == 4 else (1 << 8, 8, 0xBEEF)
    receiver = E2EReceiver(data_id, length, max_delta_counter_init=max_delta, sync_counter_init=sync_init,
                           profile=profile)
    reference = ReferenceP05Check(max_delta, modulo, adopt_wrong_sequence=sync_init > 0)
    counter = first % modulo
    lost = 0
    for k, (step, corrupt) in enumerate([(0, False), *steps]):
        counter = (counter + step) % modulo
        payload = bytearray(b"\x00" * 12 + b"\x5a\xa5\x11\x22")[:length]
        protect(payload, counter, data_id, profile=profile)
        if corrupt:
            payload[-1] ^= 0x40
        before = reference.counter
        verdict, expected = receiver.check(bytes(payload)), reference.check(not corrupt, counter)
        if expected == "OKSOMELOST":
            lost += (counter - before) % modulo - 1
        assert AUTOSAR_NAME[verdict] == expected, (k, step, corrupt)
    assert receiver.lost == lost


def test_profile5_repeats_and_stale_replays_never_pass_and_the_sender_is_taken_back():
    receiver = E2EReceiver(0x0102, 8, max_delta_counter_init=1, profile=5)

    def frame(counter):
        payload = bytearray(8)
        protect(payload, counter, 0x0102, profile=5)
        return bytes(payload)

    assert receiver.check(frame(200)) is Verdict.INITIAL
    assert receiver.check(frame(201)) is Verdict.OK
    assert receiver.check(frame(201)) is Verdict.REPEATED
    assert receiver.check(frame(190)) is Verdict.WRONG_SEQUENCE   # a replay of an old frame
    assert receiver.check(frame(202)) is Verdict.OK               # does not put the sender out of step
    assert receiver.check(frame(203)) is Verdict.OK
    autosar = E2EReceiver(0x0102, 8, max_delta_counter_init=1, sync_counter_init=1, profile=5)
    assert [autosar.check(frame(c)) for c in (200, 201, 190, 202, 203)] == \
        [Verdict.INITIAL, Verdict.OK, Verdict.WRONG_SEQUENCE, Verdict.WRONG_SEQUENCE, Verdict.OK]
    receiver.reset()
    assert receiver.check(frame(203)) is Verdict.REPEATED         # a frozen sender after a timeout
    assert receiver.check(frame(7)) is Verdict.INITIAL            # a restarted one


DBC = """VERSION ""
NS_ :
BS_:
BU_: A B
BO_ 16 Five: 8 A
 SG_ E2E_CRC : 0|16@1+ (1,0) [0|65535] "" B
 SG_ E2E_Counter : 16|8@1+ (1,0) [0|255] "" B
 SG_ Value : 24|16@1- (0.01,0) [-100|100] "%" B
BO_ 17 Two: 4 A
 SG_ E2E_CRC : 0|8@1+ (1,0) [0|255] "" B
 SG_ E2E_Counter : 8|4@1+ (1,0) [0|15] "" B
 SG_ Value2 : 16|16@1- (0.01,0) [-100|100] "%" B
BO_ 18 One: 4 A
 SG_ E2E_CRC : 0|8@1+ (1,0) [0|255] "" B
 SG_ E2E_Counter : 8|4@1+ (1,0) [0|15] "" B
 SG_ E2E_Nibble : 12|4@1+ (1,0) [0|15] "" B
 SG_ Value1 : 16|16@1- (0.01,0) [-100|100] "%" B
BA_DEF_ BO_ "E2E_DataID" INT 0 65535;
BA_DEF_ BO_ "E2E_Profile" INT 1 5;
BA_DEF_ BO_ "E2E_DataIDMode" STRING ;
BA_DEF_DEF_ "E2E_DataID" 0;
BA_DEF_DEF_ "E2E_Profile" 2;
BA_DEF_DEF_ "E2E_DataIDMode" "both";
BA_ "E2E_DataID" BO_ 16 4660;
BA_ "E2E_Profile" BO_ 16 5;
BA_ "E2E_DataID" BO_ 17 200;
BA_ "E2E_DataID" BO_ 18 4660;
BA_ "E2E_Profile" BO_ 18 1;
BA_ "E2E_DataIDMode" BO_ 18 "nibble";
"""


def test_the_profile_and_its_data_id_come_from_the_dbc_profile_2_by_default(tmp_path):
    path = tmp_path / "profiles.dbc"
    path.write_text(DBC)
    codec = MatrixCodec(path)
    five, two, one = codec.by_name["Five"], codec.by_name["Two"], codec.by_name["One"]
    assert (five.profile, two.profile, one.profile) == (5, 2, 1) and one.data_id_mode == DATA_ID_NIBBLE
    assert five.e2e_names == ("E2E_CRC", "E2E_Counter") and one.e2e_names == ("E2E_CRC", "E2E_Counter", "E2E_Nibble")
    payload = five.encode({"Value": 12.34})
    assert check_profile5_crc(payload, 4660) and payload[2] == 1
    assert five.decode(payload)["Value"] == pytest.approx(12.34)
    assert five.receiver().check(payload) is Verdict.INITIAL
    assert compute_profile2_crc(two.encode({"Value2": 1.0}), 200) is not None
    sealed = one.encode({"Value1": -5.0})
    assert sealed[1] >> 4 == 0x2 and sealed[0] == p01_reference_crc(sealed, 4660, DATA_ID_NIBBLE)
    assert [one.counter_of(one.encode({"Value1": 0.0})) for _ in range(15)][-2:] == [0, 1]  # 0..14


@pytest.mark.parametrize(("edit", "message"), [
    (('BA_ "E2E_Profile" BO_ 16 5;', 'BA_ "E2E_Profile" BO_ 16 3;'), "is no E2E profile"),
    (("E2E_Counter : 16|8@1+", "E2E_Counter : 16|4@1+"), "lacks the E2E layout of profile 5"),
    (('BA_ "E2E_DataID" BO_ 17 200;', 'BA_ "E2E_DataID" BO_ 17 300;'), "is not a byte"),
    (('"E2E_DataIDMode" BO_ 18 "nibble"', '"E2E_DataIDMode" BO_ 18 "odd"'), "E2E_DataIDMode"),
])
def test_a_bad_profile_attribute_is_one_dbc_error(tmp_path, edit, message):
    path = tmp_path / "bad.dbc"
    path.write_text(DBC.replace(*edit))
    with pytest.raises(DbcError, match=message):
        MatrixCodec(path)
