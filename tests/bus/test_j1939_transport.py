"""J1939-21 transport protocol: BAM and RTS/CTS in lockstep, in real time against ``can-j1939``.

``can-j1939`` (the ``j1939`` package) is the independent peer: its ECU sends multi-packet
messages to ours (BAM to all, RTS/CTS to our address, one packet per CTS as it grants)
and receives ours, on python-can's in-process bus on wall-clock time.
"""
import itertools
import os
import threading
import time

import can
import pytest

from hydrahil.bus import j1939_transport as tp
from hydrahil.bus.j1939 import GLOBAL_ADDRESS, J1939Id, Name, make_id
from hydrahil.bus.j1939_diagnostics import PGN_DM1
from hydrahil.bus.j1939_ecu import J1939Ecu
from hydrahil.bus.j1939_transport import AbortReason, TransportProtocol
from hydrahil.bus.link import CanLink
from hydrahil.bus.transport import open_bus
from hydrahil.runtime.lockstep import drive_nodes
from hydrahil.runtime.realtime import run_realtime

OURS, PEER = 0x41, 0x80
PGN_PROPRIETARY_B, PGN_PROPRIETARY_A = 0xFF42, 0xEF00
_channels = itertools.count()


class Scripted(J1939Ecu):
    """An ECU that sends the parameter groups of its script when due and keeps what it hears."""

    def __init__(self, address, script=(), period_s=0.01, cts_window=16):
        super().__init__(Name(identity_number=address), address, period_s, cts_window=cts_window)
        self.script = sorted(script)
        self.heard = []

    def device_tick(self, now):
        while self.script and self.script[0][0] <= now:
            _, pgn, data, destination = self.script.pop(0)
            assert self.send_pg(pgn, data, now, destination)

    def on_message(self, message):
        self.heard.append(message)


def _recorder():
    frames = []

    class Recorder(can.Listener):
        def on_message_received(self, msg):
            frames.append(msg)

    return frames, Recorder()


def _payload(n, seed=0):
    return bytes((seed + 7 * k) & 0xFF for k in range(n))


def test_lockstep_bam_and_rts_cts_between_two_nodes_at_250_kbit():
    long_bam, long_rts = _payload(40), _payload(100, 3)   # 6 packets by BAM, 15 by RTS/CTS in windows of 4
    a = Scripted(OURS, [(0.3, PGN_PROPRIETARY_B, long_bam, GLOBAL_ADDRESS),   # after the peer's 250 ms veto
                        (0.31, PGN_PROPRIETARY_A, long_rts, PEER)])
    b = Scripted(PEER, cts_window=4)
    frames, recorder = _recorder()
    drive_nodes({"a": a, "b": b}, CanLink(250_000), 1.5, logger=recorder)
    got = {(m.pgn, m.destination): m.data for m in b.heard if m.pgn != PGN_DM1}
    assert got == {(PGN_PROPRIETARY_B, GLOBAL_ADDRESS): long_bam, (PGN_PROPRIETARY_A, PEER): long_rts}
    assert a.transport.completed == {"bam sent": 1, "rts sent": 1}
    assert b.transport.completed == {"bam received": 1, "rts received": 1} and not b.transport.aborted
    ids = [(J1939Id.parse(f.arbitration_id), f) for f in frames]
    bam_dt = [f.timestamp for i, f in ids if i.pgn == tp.PGN_TP_DT and i.destination == GLOBAL_ADDRESS]
    assert len(bam_dt) == 6
    gaps = [later - earlier for earlier, later in itertools.pairwise(bam_dt)]
    assert all(0.05 <= gap <= 0.2 for gap in gaps), gaps   # J1939-21: 50..200 ms
    cts = [f for i, f in ids if i.pgn == tp.PGN_TP_CM and f.data[0] == tp.CTS]
    assert [(f.data[1], f.data[2]) for f in cts] == [(4, 1), (4, 5), (4, 9), (3, 13)]   # windows of 4 packets
    eom = [f for i, f in ids if i.pgn == tp.PGN_TP_CM and f.data[0] == tp.END_OF_MESSAGE_ACK]
    assert len(eom) == 1 and int.from_bytes(eom[0].data[1:3], "little") == 100 and eom[0].data[3] == 15
    assert all(i.priority == tp.TP_PRIORITY for i, _ in ids if i.pgn in (tp.PGN_TP_CM, tp.PGN_TP_DT))


class _Wire:
    """Frames one TransportProtocol sends, by control byte, and the messages it delivers."""

    def __init__(self, address=OURS, **kwargs):
        self.sent, self.delivered = [], []
        self.tp = TransportProtocol(address, self.sent.append, self.delivered.append, **kwargs)

    def controls(self):
        return [(J1939Id.parse(m.arbitration_id).pgn, m.data[0], m.data[1]) for m in self.sent]


def _cm(source, destination, data):
    return can.Message(arbitration_id=make_id(7, tp.PGN_TP_CM, source, destination), data=bytes(data),
                       is_extended_id=True)


def _dt(source, destination, sequence, chunk=b"\x11" * 7):
    return can.Message(arbitration_id=make_id(7, tp.PGN_TP_DT, source, destination),
                       data=bytes([sequence]) + chunk, is_extended_id=True)


def _rts(size, packets, per_cts=0xFF, pgn=PGN_PROPRIETARY_A):
    return [tp.RTS, size & 0xFF, size >> 8, packets, per_cts, *pgn.to_bytes(3, "little")]


def test_sender_without_cts_aborts_after_t3_and_a_held_connection_waits_t4():
    wire = _Wire()
    assert wire.tp.send(PGN_PROPRIETARY_A, _payload(20), 0.0, PEER)
    assert not wire.tp.send(PGN_PROPRIETARY_A, _payload(20), 0.1, PEER)   # one session per destination
    wire.tp.poll(tp.T3 - 1e-3)
    assert wire.controls() == [(tp.PGN_TP_CM, tp.RTS, 20)]
    wire.tp.poll(tp.T3)
    assert wire.controls()[-1] == (tp.PGN_TP_CM, tp.ABORT, AbortReason.TIMEOUT)
    assert wire.tp.aborted == {("sent", AbortReason.TIMEOUT): 1} and not wire.tp.busy(PEER)
    held = _Wire()
    held.tp.send(PGN_PROPRIETARY_A, _payload(20), 0.0, PEER)
    held.tp.on_frame(_cm(PEER, OURS, [tp.CTS, 0, 1, 0xFF, 0xFF, 0x00, 0xEF, 0x00]), 1.0)   # hold
    held.tp.poll(1.0 + tp.T4 - 1e-3)
    assert held.tp.busy(PEER)
    held.tp.poll(1.0 + tp.T4)
    assert held.controls()[-1] == (tp.PGN_TP_CM, tp.ABORT, AbortReason.TIMEOUT)


def test_receiver_aborts_on_timeout_busy_and_bad_sequence():
    wire = _Wire(cts_window=2)
    wire.tp.on_frame(_cm(PEER, OURS, _rts(20, 3)), 0.0)
    assert wire.controls() == [(tp.PGN_TP_CM, tp.CTS, 2)]   # window of 2 from packet 1
    wire.tp.on_frame(_cm(PEER, OURS, _rts(20, 3)), 0.1)
    assert wire.controls()[-1] == (tp.PGN_TP_CM, tp.ABORT, AbortReason.BUSY)
    wire.tp.on_frame(_dt(PEER, OURS, 1), 0.2)
    wire.tp.poll(0.2 + tp.T1 - 1e-3)
    assert wire.tp.next_due == pytest.approx(0.2 + tp.T1)
    wire.tp.poll(0.2 + tp.T1)
    assert wire.controls()[-1] == (tp.PGN_TP_CM, tp.ABORT, AbortReason.TIMEOUT)
    wire.tp.on_frame(_cm(PEER, OURS, _rts(20, 3)), 2.0)
    wire.tp.on_frame(_dt(PEER, OURS, 2), 2.1)   # packet 1 missing
    assert wire.controls()[-1] == (tp.PGN_TP_CM, tp.ABORT, AbortReason.BAD_SEQUENCE)
    wire.tp.on_frame(_cm(PEER, OURS, _rts(20, 3)), 3.0)
    wire.tp.poll(3.0 + tp.T2)   # no packet after the CTS
    assert wire.controls()[-1] == (tp.PGN_TP_CM, tp.ABORT, AbortReason.TIMEOUT)
    assert wire.tp.aborted == {("received", AbortReason.BUSY): 1, ("received", AbortReason.TIMEOUT): 2,
                               ("received", AbortReason.BAD_SEQUENCE): 1}
    assert not wire.delivered


def test_bam_receiver_drops_a_broadcast_whose_packets_stop_or_skip():
    wire = _Wire()
    bam = [tp.BAM, 20, 0, 3, 0xFF, 0x42, 0xFF, 0x00]
    wire.tp.on_frame(_cm(PEER, GLOBAL_ADDRESS, bam), 0.0)
    wire.tp.on_frame(_dt(PEER, GLOBAL_ADDRESS, 1), 0.05)
    wire.tp.poll(0.05 + tp.T1)
    wire.tp.on_frame(_cm(PEER, GLOBAL_ADDRESS, bam), 1.0)
    wire.tp.on_frame(_dt(PEER, GLOBAL_ADDRESS, 2), 1.05)
    assert not wire.sent and not wire.delivered   # no frame answers a broadcast
    assert wire.tp.aborted == {("received", AbortReason.TIMEOUT): 1, ("received", AbortReason.BAD_SEQUENCE): 1}
    wire.tp.on_frame(_cm(PEER, GLOBAL_ADDRESS, bam), 2.0)
    for k in (1, 2, 3):
        wire.tp.on_frame(_dt(PEER, GLOBAL_ADDRESS, k, bytes([k]) * 7), 2.0 + 0.05 * k)
    (message,) = wire.delivered
    assert message.data == b"\x01" * 7 + b"\x02" * 7 + b"\x03" * 6 and message.pgn == 0xFF42


def _peer(lib, channel):
    ecu = lib.ElectronicControlUnit()
    ecu.connect(interface="virtual", channel=channel)
    ca = lib.ControllerApplication(lib.Name(identity_number=PEER, manufacturer_code=0, industry_group=0,
                                            vehicle_system_instance=0, vehicle_system=0, function=0xFF,
                                            function_instance=0, ecu_instance=0, arbitrary_address_capable=0),
                                   PEER, bypass_address_claim=True)
    ecu.add_ca(controller_application=ca)
    heard = []
    ca.subscribe(lambda priority, pgn, sa, timestamp, data: heard.append((pgn, sa, bytes(data))))
    return ecu, ca, heard


def test_real_time_both_ways_against_can_j1939():
    lib = pytest.importorskip("j1939")
    channel = f"hydrahil-j1939tp-{os.getpid()}-{next(_channels)}"
    ecu, ca, peer_heard = _peer(lib, channel)
    to_all, to_peer = _payload(23, 1), _payload(30, 2)
    ours = Scripted(OURS, [(0.05, PGN_PROPRIETARY_B, to_all, GLOBAL_ADDRESS), (0.1, PGN_PROPRIETARY_A, to_peer, PEER)])
    bus = open_bus("virtual", channel)
    stop = threading.Event()
    runner = threading.Thread(target=run_realtime, args=(ours, bus, None, stop))
    from_peer_all, from_peer_to_us = list(_payload(33, 5)), list(_payload(17, 6))

    def wait_for(condition):
        deadline = time.monotonic() + 30.0   # the driver's spinning thread holds the GIL: wait on events
        while not condition() and time.monotonic() < deadline:
            time.sleep(0.01)

    try:
        runner.start()
        wait_for(lambda: ours.transport.completed["bam sent"])   # the driver flushes what came before its start
        assert ca.send_pgn(0, 0xFF, 0x43, 6, from_peer_all)            # BAM to all
        assert ca.send_pgn(0, 0xEF, OURS, 6, from_peer_to_us)          # RTS/CTS to us
        wait_for(lambda: sum(ours.transport.completed.values()) == 4 and {
            (PGN_PROPRIETARY_B, OURS, to_all), (PGN_PROPRIETARY_A, OURS, to_peer)} <= set(peer_heard))
    finally:
        stop.set()
        runner.join()
        ecu.disconnect()
        bus.shutdown()
    assert (PGN_PROPRIETARY_B, OURS, to_all) in peer_heard        # our BAM, reassembled by the peer
    assert (PGN_PROPRIETARY_A, OURS, to_peer) in peer_heard       # our RTS/CTS, one packet per peer CTS
    got = {(m.pgn, m.source, m.destination): m.data for m in ours.heard if m.pgn != PGN_DM1}
    assert got == {(0xFF43, PEER, GLOBAL_ADDRESS): bytes(from_peer_all), (0xEF00, PEER, OURS): bytes(from_peer_to_us)}
    assert ours.transport.completed == {"bam sent": 1, "rts sent": 1, "bam received": 1, "rts received": 1}
    assert not ours.transport.aborted


def test_a_new_address_ends_the_sessions_of_the_old_one():
    wire = _Wire()
    wire.tp.send(PGN_PROPRIETARY_B, _payload(20), 0.0)
    wire.tp.on_frame(_cm(PEER, OURS, _rts(20, 3)), 0.01)
    wire.tp.move_to(0x42)
    assert not wire.tp.busy() and wire.tp.next_due is None
    assert wire.tp.aborted == {("sent", AbortReason.RESOURCES): 1, ("received", AbortReason.RESOURCES): 1}
    wire.tp.poll(1.0)
    wire.tp.on_frame(_dt(PEER, OURS, 1), 1.0)        # for the old address: not ours any more
    assert len(wire.sent) == 2 and not wire.delivered  # the BAM and the CTS sent before the move
    assert wire.tp.send(PGN_PROPRIETARY_B, _payload(20), 1.1)
    assert J1939Id.parse(wire.sent[-1].arbitration_id).source == 0x42
