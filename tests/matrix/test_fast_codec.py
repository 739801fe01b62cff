"""The precompiled codec path is bit-exact with cantools' generic path.

Every message of every DBC in ``dbc/`` (globbed: new DBCs are covered without edits),
of its ``matrix_variant`` with doubles (None) and with resolutions x10 and x0.5, and of
a synthetic matrix here (Motorola fields, float32/float64 of both byte orders, integer
scales, negative scale, choices, 64-bit fields, CAN FD, a multiplexed fallback):

* encode == cantools ``Message.encode`` of the values saturated at the DBC range, then
  the counter and CRC of the message's E2E profile (``cantools.autosar``'s
  ``compute_profile2_crc`` or ``compute_profile5_crc``), both computed here
  independently; saturation counts and exceptions match too;
* accept/decode of random payloads (valid CRC patched in) == cantools ``decode``,
  same types and same float bits.
"""
from __future__ import annotations

import math
import struct
from collections import Counter
from functools import cache
from pathlib import Path

import cantools
import pytest
from cantools.autosar import compute_profile2_crc, compute_profile5_crc
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hydrahil.matrix.codec import FrameInbox, MatrixCodec, NonFiniteSignal
from hydrahil.matrix.crc import profile2_crc
from hydrahil.matrix.e2e import E2EReceiver, Verdict, protect
from hydrahil.matrix.e2e_profiles import COUNTER_MODULO
from hydrahil.matrix.variants import matrix_variant

DBC_DIR = Path(__file__).resolve().parents[2] / "dbc"
#: Shipped matrices of standard messages, without E2E fields (their own tests check their codec).
STANDARD_MATRICES = {"iso11783_aux_valves.dbc"}
DBCS = sorted(p for p in DBC_DIR.glob("*.dbc") if p.name not in STANDARD_MATRICES)
VARIANTS = {"dbc": False, "ideal": None, "x10": 10.0, "x0.5": 0.5}

SYNTHETIC_DBC = """VERSION ""

NS_ :

BS_:

BU_: A B

BO_ 512 Motorola: 8 A
 SG_ E2E_CRC : 0|8@1+ (1,0) [0|255] "" B
 SG_ E2E_Counter : 8|4@1+ (1,0) [0|15] "" B
 SG_ Mode : 12|4@1+ (1,0) [0|15] "" B
 SG_ BeOffset : 23|12@0+ (0.5,-100) [-100|1947.5] "bar" B
 SG_ BeSigned : 27|12@0- (0.01,0) [-20.48|20.47] "m" B
 SG_ LeIntScale : 40|8@1- (2,-3) [-259|251] "" B
 SG_ BeRaw : 55|16@0+ (1,0) [0|65535] "" B

BO_ 513 Float32s: 8 A
 SG_ E2E_CRC : 0|8@1+ (1,0) [0|255] "" B
 SG_ E2E_Counter : 8|4@1+ (1,0) [0|15] "" B
 SG_ NegScale : 16|16@1+ (-0.5,10) [-32757.5|10] "V" B
 SG_ LeFloat : 32|32@1- (1,0) [-1E+39|1E+39] "N" B

BO_ 514 BeFloat32: 8 A
 SG_ E2E_CRC : 0|8@1+ (1,0) [0|255] "" B
 SG_ E2E_Counter : 8|4@1+ (1,0) [0|15] "" B
 SG_ BeFloat : 23|32@0- (0.5,1) [-1000|1000] "N" B
 SG_ Tail : 48|15@1- (3,1) [-49151|49151] "" B

BO_ 515 FdFrame: 64 A
 SG_ E2E_CRC : 0|8@1+ (1,0) [0|255] "" B
 SG_ E2E_Counter : 8|4@1+ (1,0) [0|15] "" B
 SG_ LeDouble : 16|64@1- (1,0) [-1E+300|1E+300] "m" B
 SG_ BeDouble : 87|64@0- (2,0.5) [-1E+12|1E+12] "m" B
 SG_ BigUnsigned : 152|64@1+ (1,0) [0|1.8446744073709552E+19] "" B
 SG_ BigSigned : 223|64@0- (1,0) [-9.2E+18|9.2E+18] "" B
 SG_ Odd : 290|7@1+ (0.1,0) [0|12.7] "" B

BO_ 516 Choices: 8 A
 SG_ E2E_CRC : 0|8@1+ (1,0) [0|255] "" B
 SG_ E2E_Counter : 8|4@1+ (1,0) [0|15] "" B
 SG_ Gear : 16|4@1- (1,0) [-2|6] "" B
 SG_ Scaled : 20|12@1+ (0.25,-10) [-10|1013.75] "" B

BO_ 517 Muxed: 8 A
 SG_ E2E_CRC : 0|8@1+ (1,0) [0|255] "" B
 SG_ E2E_Counter : 8|4@1+ (1,0) [0|15] "" B
 SG_ Page M : 12|4@1+ (1,0) [0|15] "" B
 SG_ PageZero m0 : 16|16@1+ (0.1,0) [0|6553.5] "" B
 SG_ PageOne m1 : 16|16@1- (0.01,0) [-327.68|327.67] "" B

BA_DEF_ BO_ "E2E_DataID" INT 0 255;
BA_DEF_ BO_ "VFrameFormat" ENUM "StandardCAN","ExtendedCAN","reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved","reserved","StandardCAN_FD","ExtendedCAN_FD";
BA_DEF_DEF_ "E2E_DataID" 0;
BA_DEF_DEF_ "VFrameFormat" "StandardCAN";
BA_ "E2E_DataID" BO_ 512 1;
BA_ "E2E_DataID" BO_ 513 2;
BA_ "E2E_DataID" BO_ 514 255;
BA_ "E2E_DataID" BO_ 515 0;
BA_ "E2E_DataID" BO_ 516 77;
BA_ "E2E_DataID" BO_ 517 78;
BA_ "VFrameFormat" BO_ 515 14;
VAL_ 516 Gear -2 "ReverseFast" -1 "Reverse" 0 "Neutral" 1 "First" ;
VAL_ 516 Scaled 0 "Zero" 4095 "Invalid" ;
SIG_VALTYPE_ 513 LeFloat : 1;
SIG_VALTYPE_ 514 BeFloat : 1;
SIG_VALTYPE_ 515 LeDouble : 2;
SIG_VALTYPE_ 515 BeDouble : 2;
"""


def _matrix(source: str, variant: str) -> MatrixCodec:
    """A fresh codec (counters at 0) of a DBC of ``dbc/`` or of the synthetic matrix."""
    if source == "synthetic":
        database = cantools.database.load_string(SYNTHETIC_DBC, database_format="dbc", strict=True)
        return MatrixCodec(Path("synthetic.dbc"), database=database)
    base = MatrixCodec(DBC_DIR / source)
    return base if VARIANTS[variant] is False else matrix_variant(base, VARIANTS[variant])


@cache
def _shared(source: str, variant: str) -> MatrixCodec:
    return _matrix(source, variant)


CASES = [(path.name, variant, name) for path in DBCS for variant in VARIANTS
         for name in _shared(path.name, variant).by_name]
CASES += [("synthetic", "dbc", name) for name in _shared("synthetic", "dbc").by_name]
IDS = [f"{source}-{variant}-{name}" for source, variant, name in CASES]

EXAMPLES = settings(max_examples=40, deadline=None, derandomize=False,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _physical(signal) -> st.SearchStrategy:
    """Physical values inside, at, between steps of and far outside the DBC range."""
    low = signal.minimum if signal.minimum is not None else -1e6
    high = signal.maximum if signal.maximum is not None else 1e6
    span = float(high - low) or 1.0
    scale, offset = signal.scale, signal.offset
    return st.one_of(
        st.floats(low, high),
        st.floats(low - span, high + span, allow_nan=False, allow_infinity=False),
        st.sampled_from([low, high, (low + high) / 2]),
        st.integers(-(2 ** 20), 2 ** 20).map(lambda k: offset + (k + 0.5) * scale),  # rounding ties
        st.integers(-(2 ** 20), 2 ** 20).map(lambda k: offset + k * scale),
        st.integers(int(max(low, -1e18)) - 3, int(min(high, 1e18)) + 3),
        st.floats(allow_nan=False, allow_infinity=False),
    )


def _with_crc(codec, payload: bytearray, counter: int | None = None) -> bytearray:
    """``payload`` with ``counter`` (None: as it is) and cantools' CRC of the message's profile."""
    if codec.profile == 5:
        if counter is not None:
            payload[2] = counter
        crc = compute_profile5_crc(bytes(payload), codec.data_id)
        payload[0], payload[1] = crc & 0xFF, crc >> 8
    else:
        if counter is not None:
            payload[1] = (payload[1] & 0xF0) | counter
        payload[0] = compute_profile2_crc(bytes(payload), codec.data_id)
    return payload


def _expected_encode(codec: MatrixCodec, values: dict, counter: int):
    """The cantools path, written out here: saturate, encode, counter, CRC."""
    message = codec.message
    data = {codec.crc_name: 0, codec.counter_name: 0}
    saturations = Counter()
    for signal in message.signals:
        if signal.name in data:
            continue
        value = values[signal.name]
        if signal.minimum is not None and value < signal.minimum:
            value = signal.minimum
            saturations[signal.name] += 1
        elif signal.maximum is not None and value > signal.maximum:
            value = signal.maximum
            saturations[signal.name] += 1
        data[signal.name] = value
    payload = _with_crc(codec, bytearray(message.encode(data, scaling=True, strict=True)), counter)
    return bytes(payload), saturations


def _same(a, b) -> bool:
    """Equal values of the same type; floats bit for bit (any NaN matches any NaN)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return (math.isnan(a) and math.isnan(b)) or struct.pack("<d", a) == struct.pack("<d", b)
    return a == b


def _assert_same_decoded(ours: dict, theirs: dict) -> None:
    assert list(ours) == list(theirs)
    for name in theirs:
        assert _same(ours[name], theirs[name]), (name, ours[name], theirs[name])


_fresh: dict = {}


def _fresh_codec(source: str, variant: str, name: str):
    """A codec of its own for each encode case and the alive counter it must be at."""
    key = (source, variant, name)
    if key not in _fresh:
        _fresh[key] = [_matrix(source, variant).by_name[name], 0]
    return _fresh[key]


@pytest.mark.parametrize(("source", "variant", "name"), CASES, ids=IDS)
@EXAMPLES
@given(data=st.data())
def test_encode_is_bit_exact_with_cantools(source, variant, name, data):
    state = _fresh_codec(source, variant, name)
    codec = state[0]
    signals = [s for s in codec.message.signals if s.name in codec.signal_names]
    values = {s.name: data.draw(_physical(s), label=s.name) for s in signals}
    codec.saturations.clear()
    counter = (state[1] + 1) % COUNTER_MODULO[codec.profile]
    try:
        expected, saturations = _expected_encode(codec, values, counter)
    except Exception as exc:  # cantools refuses: so must we, with the same error type
        with pytest.raises(type(exc)):
            codec.encode(values)
        return
    assert codec.encode(values) == expected
    state[1] = counter
    assert codec.saturations == saturations


@pytest.mark.parametrize(("source", "variant", "name"), CASES, ids=IDS)
@EXAMPLES
@given(data=st.data())
def test_decode_is_bit_exact_with_cantools(source, variant, name, data):
    codec = _shared(source, variant).by_name[name]
    payload = _with_crc(codec, bytearray(data.draw(st.binary(min_size=codec.length, max_size=codec.length))))
    try:
        expected = codec.message.decode(bytes(payload), decode_choices=False, scaling=True)
    except Exception as exc:  # e.g. an unknown multiplexer page: refused alike
        with pytest.raises(type(exc)):
            codec.decode(payload)
        return
    accepted = FrameInbox([codec]).accept(codec.frame_id, codec.is_extended_id, payload)
    assert accepted is not None and accepted[0] is codec
    _assert_same_decoded(accepted[1], expected)
    _assert_same_decoded(codec.decode(bytes(payload)), expected)


def _special_payloads(codec):
    """All zeros, all ones and every float field at -0.0 (the rest zero)."""
    yield bytes(codec.length)
    yield b"\xff" * codec.length
    raws = {s.name: (-0.0 if s.is_float else 0) for s in codec.message.signals}
    try:
        yield codec.message.encode(raws, scaling=False, strict=False)
    except Exception:  # a multiplexed message wants one page: zeros and ones suffice
        pass


@pytest.mark.parametrize(("source", "variant", "name"), CASES, ids=IDS)
def test_decode_of_special_payloads_is_bit_exact(source, variant, name):
    codec = _shared(source, variant).by_name[name]
    for raw in _special_payloads(codec):
        payload = _with_crc(codec, bytearray(raw))
        try:
            expected = codec.message.decode(bytes(payload), decode_choices=False, scaling=True)
        except Exception as exc:
            with pytest.raises(type(exc)):
                codec.decode(payload)
            continue
        _assert_same_decoded(codec.decode(payload), expected)


@settings(max_examples=300, deadline=None)
@given(payload=st.binary(max_size=64), data_id=st.integers(0, 255))
def test_crc_table_equals_cantools(payload, data_id):
    assert profile2_crc(payload, data_id) == compute_profile2_crc(payload, data_id)
    assert profile2_crc(bytearray(payload), data_id) == compute_profile2_crc(payload, data_id)


def test_crc_refuses_data_ids_that_are_not_bytes_like_cantools():
    with pytest.raises(ValueError):
        compute_profile2_crc(b"\x00\x01\x02", 256)
    with pytest.raises(ValueError):
        profile2_crc(b"\x00\x01\x02", 256)


def test_project_matrices_use_the_precompiled_path():
    for path in DBCS:
        for variant in VARIANTS:
            for codec in _shared(path.name, variant).by_name.values():
                assert codec.fallback_reason is None, (path.name, variant, codec.name)
    synthetic = _shared("synthetic", "dbc").by_name
    assert [n for n, c in synthetic.items() if c.fallback_reason is not None] == ["Muxed"]
    assert "multiplexed" in synthetic["Muxed"].fallback_reason


def test_multiplexed_message_keeps_the_cantools_path():
    codec = _matrix("synthetic", "dbc").by_name["Muxed"]
    raw = {"E2E_CRC": 0, "E2E_Counter": 0, "Page": 1, "PageOne": -3.5}
    payload = bytearray(codec.message.encode(raw))
    protect(payload, 1, codec.data_id)
    _, decoded = FrameInbox([codec]).accept(codec.frame_id, codec.is_extended_id, bytes(payload))
    assert decoded == {"E2E_CRC": payload[0], "E2E_Counter": 1, "Page": 1, "PageOne": -3.5}
    with pytest.raises(cantools.database.EncodeError):  # strict cantools wants one page's signals
        codec.encode({"Page": 0, "PageZero": 1.0, "PageOne": 1.0})


@pytest.mark.parametrize(("source", "variant", "name"), CASES, ids=IDS)
def test_non_finite_is_refused_before_counting_or_advancing(source, variant, name):
    codec = _matrix(source, variant).by_name[name]
    signals = [s for s in codec.message.signals if s.name in codec.signal_names]
    good = {s.name: s.minimum for s in signals}
    for bad in (math.nan, math.inf, -math.inf):
        values = dict(good, **{signals[-1].name: bad})
        if len(signals) > 1:  # an earlier signal saturates (and is counted) before the refusal
            values[signals[0].name] = signals[0].maximum + abs(signals[0].maximum) + 1
        with pytest.raises(NonFiniteSignal, match=rf"{name}\.{signals[-1].name} is "):
            codec.encode(values)
    assert codec.saturations[signals[0].name] == (3 if len(signals) > 1 else 0)
    if codec.fallback_reason is None:  # (strict cantools cannot encode the multiplexed one)
        assert codec.counter_of(codec.encode(good)) == 1  # the refused frames did not advance the counter


def _first_codec():
    return next(iter(_matrix(DBCS[0].name, "dbc").by_name.values()))


def test_decode_of_other_lengths_keeps_cantools_behaviour():
    codec = _first_codec()
    payload = codec.encode({n: 0 for n in codec.signal_names})
    longer = payload + b"\x55"
    assert codec.decode(longer) == codec.message.decode(longer, decode_choices=False, scaling=True)
    with pytest.raises(cantools.database.DecodeError):
        codec.decode(payload[:-1])


def test_saturation_counter_may_be_replaced():
    codec = _first_codec()
    codec.saturations = Counter()
    name = codec.signal_names[-1]
    signal = codec.message.get_signal_by_name(name)
    codec.encode({n: (signal.maximum + 1 if n == name else 0) for n in codec.signal_names})
    assert codec.saturations == {name: 1}


def test_protect_and_receiver_use_the_same_crc_as_cantools():
    payload = bytearray(b"\x00\x30\x11\x22\x33\x44\x55\x66")
    protect(payload, 7, 200)
    assert payload[1] == 0x37 and payload[0] == compute_profile2_crc(bytes(payload), 200)
    receiver = E2EReceiver(200, 8)
    assert receiver.check(bytes(payload)) is Verdict.INITIAL  # the first frame heard
    payload[5] ^= 0x10
    assert receiver.check(bytes(payload)) is Verdict.CRC
    assert E2EReceiver(200, 1).check(b"\x00") is Verdict.CRC  # too short for profile 2
