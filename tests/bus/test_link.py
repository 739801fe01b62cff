"""Modelled CAN link: exact frame lengths, arbitration, timing, jitter, drops, corruption."""
from __future__ import annotations

import math

import can
import numpy as np
import pytest
from crccheck.crc import Crc15Can

from hydrahil.bus.busload import frame_bits_worst_case
from hydrahil.bus.link import CanLink, crc15, frame_bits, frame_bits_fd, frame_time
from hydrahil.errors import ConfigError
from hydrahil.matrix.e2e import E2EReceiver, Verdict, protect


def std(can_id: int, data: bytes = b"", **kw) -> can.Message:
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=False, **kw)


def ext(can_id: int, data: bytes = b"", **kw) -> can.Message:
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=True, **kw)


# -- an independent reference: the frame as a string of '0'/'1', CRC bit by bit --------

def crc15_bitwise(bits: str) -> int:
    """CRC-15 as ISO 11898-1 writes it: one shift-register step per bit."""
    crc = 0
    for bit in bits:
        feedback = int(bit) ^ (crc >> 14)
        crc = (crc << 1) & 0x7FFF
        if feedback:
            crc ^= 0x4599
    return crc


def count_stuff_bits(bits: str, trailing: bool = True) -> int:
    """Stuff bits a transmitter inserts into ``bits`` (stuff bits join the next run).

    ``trailing``: also the one after a run of 5 that ends ``bits`` (classic CAN's CRC).
    """
    sent = ""
    stuffed = 0
    for bit in bits:
        if sent[-5:] in ("00000", "11111"):
            sent += "1" if sent[-1] == "0" else "0"
            stuffed += 1
        sent += bit
    if trailing and sent[-5:] in ("00000", "11111"):
        stuffed += 1
    return stuffed


def reference_frame_bits(can_id: int, extended: bool, data: bytes, remote: bool = False, dlc=None) -> int:
    dlc = len(data) if dlc is None else dlc
    rtr = "1" if remote else "0"
    if extended:
        header = "0" + f"{can_id >> 18:011b}" + "11" + f"{can_id & 0x3FFFF:018b}" + rtr + "00"
    else:
        header = "0" + f"{can_id:011b}" + rtr + "00"
    sequence = header + f"{dlc:04b}" + "".join(f"{b:08b}" for b in data)
    stuffable = sequence + f"{crc15_bitwise(sequence):015b}"
    return len(stuffable) + count_stuff_bits(stuffable) + 1 + 2 + 7 + 3


# -- CRC-15 -------------------------------------------------------------------------

def test_crc15_matches_bitwise_register_and_crccheck():
    rng = np.random.default_rng(7)
    for _ in range(300):
        nbits = int(rng.integers(1, 120))
        value = int.from_bytes(rng.bytes(16), "big") >> (128 - nbits)
        bits = f"{value:0{nbits}b}"
        assert crc15(value, nbits) == crc15_bitwise(bits)
        # leading zeros leave a zero-initialised CRC unchanged: byte padding is exact
        assert crc15(value, nbits) == Crc15Can.calc(value.to_bytes((nbits + 7) // 8, "big"))


# -- classic frame length -----------------------------------------------------------

def test_hand_worked_frame_0x080_four_bytes():
    # ID 0x080, data 01 02 03 04, fields SOF..data (51 bits):
    #   0 00010000000 0 0 0 0100 00000001 00000010 00000011 00000100
    #   SOF ID        R I r DLC  data
    # CRC-15 over them: 101001000011101 (0x521D). Stuffed SOF..CRC, [x] = stuff bit:
    #   0000100000[1]00000[1]0100000[1]0000100000[1]0100000[1]001100000[1]100101001000011101
    # 51 + 15 + 6 stuff = 72, + CRC delimiter 1 + ACK 2 + EOF 7 = 82, + IFS 3 = 85.
    fields = "0" "00010000000" "000" "0100" "00000001" "00000010" "00000011" "00000100"
    assert crc15_bitwise(fields) == 0b101001000011101
    assert count_stuff_bits(fields + "101001000011101") == 6
    assert frame_bits(std(0x080, bytes([1, 2, 3, 4]))) == 85


def test_hand_worked_frame_0x100_eight_bytes():
    # ID 0x100, data 11 22 33 44 55 66 77 88, fields SOF..data (83 bits):
    #   0 00100000000 000 1000 00010001 00100010 00110011 01000100 01010101 01100110 01110111 10001000
    # CRC-15: 111001011010001 (0x72D1). Stuffed (runs of 5 only up to the first data byte):
    #   000100000[1]00000[1]0100000[1]01000100100010001100110100010001010101011001100111011110001000111001011010001
    # 83 + 15 + 3 stuff = 101, + 10 = 111, + IFS 3 = 114.
    fields = "0" "00100000000" "000" "1000" + "".join(f"{b:08b}" for b in bytes.fromhex("1122334455667788"))
    assert crc15_bitwise(fields) == 0b111001011010001
    assert count_stuff_bits(fields + "111001011010001") == 3
    assert frame_bits(std(0x100, bytes.fromhex("1122334455667788"))) == 114


def test_all_zero_frame_has_many_stuff_bits():
    # SOF, ID 0, RTR/IDE/r0 and 64 data bits are all 0: a stuff bit after every 5 zeros.
    # 98 bits SOF..CRC (CRC 001010001011011) + 16 stuff bits + 13 = 127 (worst case 135).
    assert frame_bits(std(0, bytes(8))) == 98 + 16 + 13
    assert frame_bits(std(0, bytes(8))) - frame_bits(std(0x555, b"\x55" * 8)) >= 10


def test_final_crc_run_is_stuffed_before_the_delimiter():
    # the first empty frame whose stuffed CRC sequence ends in a run of 5 equal bits
    for can_id in range(2048):
        sequence = "0" + f"{can_id:011b}" + "000" + "0000"
        stuffable = sequence + f"{crc15_bitwise(sequence):015b}"
        if count_stuff_bits(stuffable) > count_stuff_bits(stuffable, trailing=False):
            break
    else:
        pytest.fail("no such ID")
    assert frame_bits(std(can_id)) == len(stuffable) + count_stuff_bits(stuffable) + 13


def test_random_frames_match_reference_and_never_exceed_worst_case():
    rng = np.random.default_rng(2024)
    for k in range(1500):
        extended = bool(k & 1)
        can_id = int(rng.integers(0, 1 << (29 if extended else 11)))
        n = int(rng.integers(0, 9))
        # AND of random bytes favours long runs of zeros, where stuffing happens
        data = (rng.integers(0, 256, n) & rng.integers(0, 256, n) & rng.integers(0, 256, n)).astype(np.uint8).tobytes()
        msg = can.Message(arbitration_id=can_id, data=data, is_extended_id=extended)
        bits = frame_bits(msg)
        assert bits == reference_frame_bits(can_id, extended, data)
        assert bits <= frame_bits_worst_case(n, extended)


def test_remote_frame_carries_dlc_but_no_data():
    msg = can.Message(arbitration_id=0x123, is_extended_id=False, is_remote_frame=True, dlc=8)
    assert frame_bits(msg) == reference_frame_bits(0x123, False, b"", remote=True, dlc=8)
    assert frame_bits(msg) < frame_bits(std(0x123, bytes(8)))


@pytest.mark.parametrize("msg", [
    std(0x800), ext(1 << 29), std(0x100, bytes(9)),
    can.Message(is_error_frame=True),
])
def test_invalid_frames_are_refused(msg):
    with pytest.raises(ValueError):
        frame_bits(msg)


# -- CAN FD -------------------------------------------------------------------------

def test_fd_frames_without_dynamic_stuffing_match_iso_field_counts():
    # 0x555 / 0x15555555 and 0x55 data alternate: no dynamic stuff bits. The counts are
    # the ISO 11898-1:2015 field lengths (Linux can/length.h: 579 and 598 for 64 bytes):
    # SOF..BRS 17 (36 extended), ESI+DLC 5, data 512, stuff count 4, CRC-21 21, fixed
    # stuff bits 7, CRC delimiter 1, ACK 2, EOF 7, IFS 3.
    assert frame_bits_fd(std(0x555, b"\x55" * 64, is_fd=True)) == (579, 0)
    assert frame_bits_fd(ext(0x15555555, b"\x55" * 64, is_fd=True)) == (598, 0)
    # with bit-rate switch: nominal SOF..BRS + ACK..IFS, data ESI..CRC delimiter
    assert frame_bits_fd(std(0x555, b"\x55" * 64, is_fd=True, bitrate_switch=True)) == (17 + 12, 579 - 29)


def test_fd_crc17_up_to_16_bytes_crc21_above():
    bits16 = sum(frame_bits_fd(std(0x555, b"\x55" * 16, is_fd=True)))
    bits20 = sum(frame_bits_fd(std(0x555, b"\x55" * 20, is_fd=True)))
    # 4 more data bytes, CRC 17 -> 21, fixed stuff bits 6 -> 7
    assert bits20 - bits16 == 32 + 4 + 1


def test_fd_payload_padded_to_next_length():
    # 13 bytes travel as 16; the 24 zero bits of padding after ...01 add 4 stuff bits
    assert frame_bits_fd(std(0x555, b"\x55" * 13, is_fd=True)) == (frame_bits_fd(std(0x555, b"\x55" * 16, is_fd=True))[0] + 4, 0)


def test_fd_time_splits_nominal_and_data_phase():
    msg = std(0x555, b"\x55" * 64, is_fd=True, bitrate_switch=True)
    assert frame_time(msg, 500_000, 2_000_000) == pytest.approx(29 / 500_000 + 550 / 2_000_000)
    with pytest.raises(ValueError):
        frame_time(msg, 500_000)


# -- the link: arbitration and timing -----------------------------------------------

BITS_0x080 = 85   # hand-worked above
BITS_0x100 = 114


def test_two_frames_contending_at_125_kbit():
    link = CanLink(125_000)
    link.add_node("a")
    link.add_node("b")
    link.add_node("listener")
    link.submit("a", std(0x100, bytes.fromhex("1122334455667788")), 0.0)
    link.submit("b", std(0x080, bytes([1, 2, 3, 4])), 0.0)
    deliveries = link.advance(0.01)
    first_end = 85 / 125_000                 # 680 us
    second_end = first_end + 114 / 125_000   # 680 + 912 = 1592 us
    by_receiver = {(d.sender, d.receiver): d for d in deliveries}
    assert set(by_receiver) == {("b", "a"), ("b", "listener"), ("a", "b"), ("a", "listener")}
    low = by_receiver["b", "listener"]
    high = by_receiver["a", "listener"]
    assert low.msg.arbitration_id == 0x080 and high.msg.arbitration_id == 0x100
    assert (low.tx_start, low.tx_end, low.time) == (0.0, first_end, first_end)
    assert (high.tx_start, high.tx_end, high.time) == (first_end, second_end, second_end)
    assert math.isclose(second_end, 0.001592, abs_tol=1e-15)
    assert [d.time for d in deliveries] == sorted(d.time for d in deliveries)
    assert link.sent == {"a": 1, "b": 1, "listener": 0}
    assert link.busy_time_s == pytest.approx((BITS_0x080 + BITS_0x100) / 125_000)


def test_frame_submitted_while_bus_busy_waits_for_idle():
    # lockstep at 0.5 ms: 0x100 is on the wire 0..912 us when 0x080 is submitted at 500 us
    link = CanLink(125_000, latency_s=20e-6)
    for name in ("a", "b", "rx"):
        link.add_node(name)
    link.submit("a", std(0x100, bytes.fromhex("1122334455667788")), 0.0)
    assert link.advance(0.0005) == []
    link.submit("b", std(0x080, bytes([1, 2, 3, 4])), 0.0005)
    first_end = BITS_0x100 / 125_000
    assert [(d.sender, d.time) for d in link.advance(0.001)] == [
        ("a", first_end + 20e-6), ("a", first_end + 20e-6)]      # to rx and to b
    waited = [d for d in link.advance(0.01) if d.receiver == "rx"]
    assert [(d.sender, d.tx_start, d.tx_end) for d in waited] == [
        ("b", first_end, first_end + BITS_0x080 / 125_000)]


def test_deliveries_after_t_until_stay_pending():
    link = CanLink(125_000)
    link.add_node("rx")
    link.submit("tx", std(0x080, bytes([1, 2, 3, 4])), 0.0)
    end = BITS_0x080 / 125_000
    assert link.advance(end * 0.99) == []
    assert link.next_event_time() == end
    (delivery,) = link.advance(end)
    assert delivery.time == end and delivery.receiver == "rx"
    assert link.next_event_time() == math.inf


def test_standard_beats_extended_with_same_base_id():
    link = CanLink(500_000)
    link.add_node("rx")
    base = 0x123
    link.submit("e", ext((base << 18) | 0x00000, bytes(2)), 0.0)   # lowest extension
    link.submit("r", std(base, is_remote_frame=True, dlc=2), 0.0)  # remote
    link.submit("s", std(base, bytes(2)), 0.0)
    link.submit("l", ext(((base - 1) << 18) | 0x3FFFF, bytes(2)), 0.0)  # lower base ID wins
    order = [d.sender for d in link.advance(1.0) if d.receiver == "rx"]
    assert order == ["l", "s", "r", "e"]


def test_node_queues_fifo_or_by_id():
    for by_id, expected in ((False, [0x300, 0x200, 0x100]), (True, [0x100, 0x200, 0x300])):
        link = CanLink(1_000_000)
        link.add_node("ecu", by_id=by_id)
        link.add_node("rx")
        for can_id in (0x300, 0x200, 0x100):
            link.submit("ecu", std(can_id, bytes(8)), 0.0)
        assert [d.msg.arbitration_id for d in link.advance(1.0)] == expected


def test_interleaved_lockstep_equals_one_run():
    rng = np.random.default_rng(3)
    frames = [(float(t), node, int(i), rng.bytes(8)) for t, node, i in zip(
        np.sort(rng.uniform(0, 0.05, 200)).round(4), rng.choice(["p", "c", "x"], 200),
        rng.integers(0, 0x7FF, 200), strict=False)]

    def run(step_s):
        link = CanLink(250_000, seed=5, latency_s=30e-6, jitter_s=50e-6)
        for name in "pcx":
            link.add_node(name)
        out, k, t = [], 0, 0.0
        while k < len(frames) or link.next_event_time() < math.inf:
            t += step_s
            while k < len(frames) and frames[k][0] <= t:   # everything due before the step
                t_sub, node, can_id, data = frames[k]
                link.submit(node, std(can_id, data), t_sub)
                k += 1
            out += link.advance(t)
        return [(d.receiver, d.sender, d.msg.arbitration_id, bytes(d.msg.data), d.tx_start, d.time)
                for d in out]

    assert run(1e-3) == run(1e-4) == run(0.02)


# -- determinism, jitter, drops, corruption ----------------------------------------

def _traffic(link: CanLink, n: int = 400) -> list:
    link.add_node("rx")
    out = []
    for k in range(n):
        t = k * 1e-3
        link.submit("plant", std(0x100 + k % 3, bytes([k & 0xFF] * 8)), t)
        link.submit("ctrl", std(0x080, bytes([1, k & 0xFF])), t)
        out += link.advance((k + 1) * 1e-3)
    return [(d.receiver, d.sender, d.msg.arbitration_id, bytes(d.msg.data), d.tx_start, d.tx_end, d.time)
            for d in out]


def test_same_seed_same_run_other_seed_changes_jitter_only():
    a = _traffic(CanLink(500_000, seed=1, latency_s=1e-4, jitter_s=2e-4))
    b = _traffic(CanLink(500_000, seed=1, latency_s=1e-4, jitter_s=2e-4))
    c = _traffic(CanLink(500_000, seed=2, latency_s=1e-4, jitter_s=2e-4))
    assert a == b
    assert sorted(row[:6] for row in a) == sorted(row[:6] for row in c)   # schedule, content
    assert [row[6] for row in a] != [row[6] for row in c]     # arrival times
    for row in a:
        assert row[5] + 1e-4 <= row[6] <= row[5] + 3e-4 + 1e-12


def test_zero_jitter_keeps_schedule_for_any_seed():
    runs = [_traffic(CanLink(500_000, seed=s, latency_s=1e-4)) for s in (1, 2)]
    assert runs[0] == runs[1]
    assert all(row[6] == row[5] + 1e-4 for row in runs[0])
    jittered = _traffic(CanLink(500_000, seed=1, latency_s=1e-4, jitter_s=3e-4))
    assert sorted(row[:6] for row in jittered) == sorted(row[:6] for row in runs[0])


def test_arrivals_at_a_receiver_keep_bus_order_under_jitter():
    rows = _traffic(CanLink(1_000_000, seed=4, jitter_s=2e-3))
    for receiver in ("rx", "plant", "ctrl"):
        mine = [row for row in rows if row[0] == receiver]
        assert [row[4] for row in mine] == sorted(row[4] for row in mine)
        assert [row[6] for row in mine] == sorted(row[6] for row in mine)


def _within_binomial(count: int, n: int, p: float, sigmas: float = 4.5) -> bool:
    return abs(count - n * p) <= sigmas * math.sqrt(n * p * (1 - p))


def test_drop_and_corruption_rates_over_10k_frames():
    n, drop, corrupt = 10_000, 0.05, 0.02
    link = CanLink(1_000_000, seed=11, drop=drop, corrupt=corrupt)
    link.add_node("rx")
    receiver = E2EReceiver(data_id=0x42, length=8)
    verdicts = {v: 0 for v in Verdict}
    for k in range(n):
        payload = bytearray(8)
        payload[2:] = bytes([k & 0xFF] * 6)
        protect(payload, k % 16, 0x42)
        link.submit("tx", std(0x100, bytes(payload)), k * 1e-3)
        for d in link.advance((k + 1) * 1e-3):
            sent = bytes(payload)
            diff = int.from_bytes(bytes(a ^ b for a, b in zip(sent, d.msg.data, strict=False)), "big")
            assert bin(diff).count("1") == (1 if d.corrupted else 0)
            verdict = receiver.check(d.msg.data)
            assert (verdict is Verdict.CRC) == d.corrupted
            verdicts[verdict] += 1
    delivered = n - link.dropped
    assert _within_binomial(link.dropped, n, drop)
    assert _within_binomial(link.corrupted, delivered, corrupt)
    assert verdicts[Verdict.CRC] == link.corrupted
    assert link.sent == {"rx": 0, "tx": n}   # dropped frames still took the bus
    assert len(link.busy_intervals()) == n


def test_ideal_link_delivers_at_submit_time():
    link = CanLink(None)
    link.add_node("ctrl")
    link.submit("plant", std(0x101, bytes(8)), 0.0123)
    link.submit("plant", std(0x100, bytes(8)), 0.0123)
    deliveries = link.advance(0.0123)
    assert [(d.msg.arbitration_id, d.time, d.tx_start, d.tx_end) for d in deliveries] == [
        (0x101, 0.0123, 0.0123, 0.0123), (0x100, 0.0123, 0.0123, 0.0123)]
    assert link.busy_time_s == 0.0


@pytest.mark.parametrize("bitrate", [0, 100_000, 124_999, 1_000_001, 5_000_000, -1])
def test_bitrate_out_of_range_is_refused(bitrate):
    with pytest.raises(ConfigError, match="bit rate"):
        CanLink(bitrate)


@pytest.mark.parametrize("kwargs", [
    {"drop": 1.5}, {"corrupt": -0.1}, {"latency_s": -1e-3}, {"jitter_s": math.nan},
    {"data_bitrate": 100_000},
])
def test_impairments_out_of_range_are_refused(kwargs):
    with pytest.raises(ValueError):
        CanLink(500_000, **kwargs)


def test_accepted_bitrates_and_fd_data_phase():
    for bitrate in (125_000, 250_000, 500_000, 1_000_000):
        CanLink(bitrate)
    link = CanLink(500_000, data_bitrate=2_000_000)
    link.add_node("rx")
    link.submit("tx", std(0x555, b"\x55" * 64, is_fd=True, bitrate_switch=True), 0.0)
    (d,) = link.advance(1.0)
    assert d.tx_end == pytest.approx(29 / 500_000 + 550 / 2_000_000)
    assert d.msg.is_fd and d.msg.bitrate_switch


def test_time_must_not_run_backwards():
    link = CanLink(500_000)
    link.advance(0.01)
    with pytest.raises(ValueError, match="before link time"):
        link.submit("a", std(1), 0.005)
    with pytest.raises(ValueError, match="before link time"):
        link.advance(0.005)
    link.submit("a", std(1), 0.01 - 1e-15)  # rounding is tolerated


def test_sent_frame_is_copied_at_submit():
    link = CanLink(500_000)
    link.add_node("rx")
    msg = std(0x10, bytearray(b"\x01\x02"))
    link.submit("tx", msg, 0.0)
    msg.data[0] = 0xFF
    (d,) = link.advance(1.0)
    assert bytes(d.msg.data) == b"\x01\x02" and d.msg is not msg and d.msg.is_rx


def test_load_timeline_adds_up_to_busy_time():
    link = CanLink(125_000)
    link.add_node("rx")
    for k in range(10):   # one 912 us frame per ms
        link.submit("tx", std(0x100, bytes.fromhex("1122334455667788")), k * 1e-3)
    link.advance(0.01)
    t, load = link.load_timeline(1e-3)
    assert len(t) == 10 and t[0] == 0.0
    assert load == pytest.approx(np.full(10, BITS_0x100 / 125_000 / 1e-3))
    t, load = link.load_timeline(0.25e-3)
    assert np.sum(load) * 0.25e-3 == pytest.approx(link.busy_time_s)
    assert load[:4] == pytest.approx([1.0, 1.0, 1.0, (0.912e-3 - 0.75e-3) / 0.25e-3])
    assert link.busy_intervals().shape == (10, 2)


@pytest.mark.parametrize("bitrate", [None, 250_000], ids=["ideal", "250k"])
def test_delivering_through_equals_advancing_event_by_event(bitrate):
    """Handing arrivals over inside the link (as lockstep does) changes no time, order or frame,
    also when a handler answers at once (its frame arbitrates from the next event on)."""
    rng = np.random.default_rng(11)
    frames = [(float(t), str(node), int(i), rng.bytes(int(n))) for t, node, i, n in zip(
        np.sort(rng.uniform(0, 0.03, 150)).round(4), rng.choice(["p", "c"], 150),
        rng.integers(0x100, 0x7FF, 150), rng.integers(0, 9, 150), strict=False)]

    class Clock:
        now = 0.0

    def run(inside: bool):
        link = CanLink(bitrate, seed=4, latency_s=20e-6, jitter_s=40e-6, drop=0.1, corrupt=0.1, tx_queue_depth=4)
        link.add_node("p")
        link.add_node("c", by_id=True)
        link.add_node("e")
        clock, out = Clock(), []

        def handler(name):
            def on_frame(msg, now):
                assert now == clock.now == msg.timestamp
                out.append((name, msg.arbitration_id, bytes(msg.data), now))
                if name == "e" and msg.arbitration_id & 1:  # the echo node answers at once
                    link.submit("e", std(msg.arbitration_id >> 4, msg.data[:2]), now)
            return on_frame

        handlers = {name: handler(name) for name in "pce"}
        k = 0
        for step in range(1, 80):
            horizon = step * 5e-4
            while k < len(frames) and frames[k][0] <= horizon:
                t_sub, node, can_id, data = frames[k]
                link.submit(node, std(can_id, data), t_sub)
                k += 1
            if inside:
                link.deliver_through(horizon, handlers, clock)
                continue
            t_event = link.next_event_time()
            while t_event <= horizon:
                for d in link.advance(t_event):
                    clock.now = d.time
                    handlers[d.receiver](d.msg, clock.now)
                t_event = link.next_event_time()
        return out, link.busy_intervals().tolist(), link.sent, link.dropped, link.corrupted, link.tx_overflow

    inside, stepped = run(True), run(False)
    assert len(inside[0]) > 150 and inside[3] and inside[4]
    assert inside[5] or bitrate is None  # a slow bus fills the transmit queues
    assert inside == stepped
