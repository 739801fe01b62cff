"""J1939-73 diagnostics and Commanded Address: DTC layout, DM1 timing, DM2/DM3/DM11, moving a node.

The DTC layout and DM1 parsing are checked against ``can-j1939``'s (an independent
implementation); in real time its controller application reads our DM1 by BAM,
requests DM2 (answered by RTS/CTS to it) and commands our node to another address.
"""
import itertools
import os
import threading
import time

import can
import pytest

from hydrahil.bus import j1939_diagnostics as dm
from hydrahil.bus.j1939 import GLOBAL_ADDRESS, PGN_ADDRESS_CLAIMED, PGN_REQUEST, ClaimState, J1939Id, Name, make_id
from hydrahil.bus.j1939_diagnostics import Dtc, Lamps
from hydrahil.bus.j1939_ecu import PGN_COMMANDED_ADDRESS, J1939Ecu
from hydrahil.bus.j1939_transport import AbortReason
from hydrahil.bus.link import CanLink
from hydrahil.bus.transport import open_bus
from hydrahil.faults import KINDS
from hydrahil.runtime.lockstep import drive_nodes
from hydrahil.runtime.realtime import run_realtime

NODE, TESTER = 0x52, 0x21
_channels = itertools.count()


class Faulty(J1939Ecu):
    """An ECU whose DTCs follow a script of (time [s], SPN, FMI, active)."""

    def __init__(self, script=(), address=NODE):
        super().__init__(Name(identity_number=0x1234, manufacturer_code=77), address, 0.01)
        self.script = sorted(script)

    def device_tick(self, now):
        while self.script and self.script[0][0] <= now:
            _, spn, fmi, active = self.script.pop(0)
            self.diagnostics.set(spn, fmi, active)


class Requester(J1939Ecu):
    """Sends scripted frames (time, pgn, data, destination) and keeps the groups it hears."""

    def __init__(self, script=()):
        super().__init__(Name(identity_number=1), TESTER, 0.01)
        self.script, self.heard = sorted(script), []

    def device_tick(self, now):
        while self.script and self.script[0][0] <= now:
            _, pgn, data, destination = self.script.pop(0)
            self.send_pg(pgn, data, now, destination)

    def on_message(self, message):
        self.heard.append(message)


def test_dtc_layout_is_the_one_of_can_j1939():
    lib = pytest.importorskip("j1939")
    for spn, fmi, oc in [(0, 0, 0), (639, 9, 1), (520192 + 16 * 3 + 4, 13, 126), (0x7FFFF, 31, 127)]:
        theirs = lib.DTC(spn=spn, fmi=fmi, oc=oc).dtc
        assert Dtc(spn, fmi, oc).to_bytes() == theirs.to_bytes(4, "little")
        assert Dtc.from_bytes(theirs.to_bytes(4, "little")) == Dtc(spn, fmi, oc)
    with pytest.raises(ValueError, match="not a J1939 DTC"):
        Dtc(1 << 19, 0)


def test_log_counts_occurrences_and_clears():
    log = dm.DiagnosticLog()
    log.set(639, 9, True)
    log.set(639, 9, True)                       # still active: no new occurrence
    assert list(log.active.values()) == [Dtc(639, 9, 1)] and log.changed
    log.set(639, 9, False)
    log.set(639, 9, True)                       # comes back: second occurrence
    assert list(log.active.values()) == [Dtc(639, 9, 2)]
    log.clear_active()
    assert not log.active and list(log.previous.values()) == [Dtc(639, 9, 2)]
    assert dm.parse_dm(log.dm2()) == (Lamps(), [Dtc(639, 9, 2)])
    assert dm.parse_dm(log.dm1()) == (Lamps(), []) and len(log.dm1()) == 8
    log.clear_previous()
    assert not log.previous


def test_every_fault_kind_has_an_spn_and_fmi():
    assert set(dm.FAULT_DTCS) == set(KINDS)
    assert dm.fault_dtc("stuck-spool", 2) == (520192 + 32 + 1, 7)
    assert dm.fault_dtc("bad-crc", 2) == (639, 19)
    codes = {dm.fault_dtc(kind, 1) for kind in KINDS}
    assert all(Dtc(spn, fmi) for spn, fmi in codes)
    with pytest.raises(ValueError, match="no DTC for fault kind"):
        dm.fault_dtc("meteor")


def _frames():
    frames = []

    class Recorder(can.Listener):
        def on_message_received(self, msg):
            frames.append(msg)

    return frames, Recorder()


def test_lockstep_dm1_each_second_and_on_change_multi_packet_by_bam():
    node = Faulty([(0.3, 639, 9, True), (2.5, 520193, 7, True), (4.2, 639, 9, False)])
    tester = Requester()
    frames, recorder = _frames()
    drive_nodes({"node": node, "tester": tester}, CanLink(250_000), 5.5, logger=recorder)
    dm1 = [(m.time, dm.parse_dm(m.data)) for m in tester.heard if m.pgn == dm.PGN_DM1 and m.source == NODE]
    ids = [(J1939Id.parse(f.arbitration_id), f) for f in frames]
    starts = [f.timestamp for i, f in ids if i.source == NODE and (
        i.pgn == dm.PGN_DM1 or (i.pgn == 0xEC00 and int.from_bytes(f.data[5:8], "little") == dm.PGN_DM1))]
    times = [round(t, 2) for t in starts]   # a single frame or the BAM that announces a longer DM1
    # at start, on each change (0.3, 2.5, 4.2), else a second after the last one
    assert times == [0.01, 0.3, 1.3, 2.3, 2.5, 3.5, 4.2, 5.2], times
    counts = [len(dtcs) for _, (_, dtcs) in dm1]
    assert counts == [0, 1, 1, 1, 2, 2, 1, 1]
    assert dm1[1][1] == (Lamps(amber_warning=True), [Dtc(639, 9, 1)])
    assert dm1[-1][1] == (Lamps(amber_warning=True), [Dtc(520193, 7, 1)])
    two = [f for i, f in ids if i.pgn == 0xEC00 and f.data[0] == 32]
    assert two and all(int.from_bytes(f.data[5:8], "little") == dm.PGN_DM1 for f in two)   # BAM of DM1
    assert int.from_bytes(two[0].data[1:3], "little") == 10                                # 2 lamp bytes + 2 DTCs


def test_lockstep_requests_for_dm2_dm3_dm11_and_an_unknown_pgn():
    pgn = lambda value: value.to_bytes(3, "little")   # noqa: E731
    node = Faulty([(0.05, 639, 9, True), (0.06, 520197, 12, True), (0.2, 639, 9, False), (0.2, 520197, 12, False)])
    tester = Requester([(0.5, PGN_REQUEST, pgn(dm.PGN_DM2), NODE),           # 2 DTCs: RTS/CTS to the tester
                     (1.5, PGN_REQUEST, pgn(dm.PGN_DM3), NODE),
                     (1.6, PGN_REQUEST, pgn(dm.PGN_DM2), GLOBAL_ADDRESS),  # now none: one frame
                     (1.7, PGN_REQUEST, pgn(0xFEE5), NODE)])                # not served: NACK
    drive_nodes({"node": node, "tester": tester}, CanLink(250_000), 2.0)
    dm2 = [m for m in tester.heard if m.pgn == dm.PGN_DM2]
    assert [round(m.time, 1) for m in dm2] == [0.5, 1.6]
    assert dm2[0].destination == TESTER and dm.parse_dm(dm2[0].data)[1] == [Dtc(639, 9, 1), Dtc(520197, 12, 1)]
    assert dm.parse_dm(dm2[1].data)[1] == [] and len(dm2[1].data) == 8
    assert node.transport.completed["rts sent"] == 1
    acks = [(m.data[0], m.data[4], int.from_bytes(m.data[5:8], "little")) for m in tester.heard
            if m.pgn == dm.PGN_ACKNOWLEDGEMENT]
    assert acks == [(0, TESTER, dm.PGN_DM3), (1, TESTER, 0xFEE5)]


def test_dm11_clears_the_active_dtcs_into_previously_active():
    node = Faulty([(0.05, 639, 9, True)])
    tester = Requester([(0.5, PGN_REQUEST, dm.PGN_DM11.to_bytes(3, "little"), GLOBAL_ADDRESS)])
    drive_nodes({"node": node, "tester": tester}, CanLink(250_000), 1.0)
    assert not node.diagnostics.active and list(node.diagnostics.previous) == [(639, 9)]
    last = [m for m in tester.heard if m.pgn == dm.PGN_DM1][-1]
    assert 0.5 < last.time <= 0.52 and dm.parse_dm(last.data) == (Lamps(), [])   # the change, a tick later


def test_lockstep_commanded_address_by_bam_moves_the_node_which_claims_again():
    name = Name(identity_number=0x1234, manufacturer_code=77)
    command = name.to_bytes() + bytes([0x63])
    other = Name(identity_number=0x999).to_bytes() + bytes([0x64])     # another node's NAME: ignored
    node = Faulty([(0.05, 639, 9, True)])
    tester = Requester([(0.3, PGN_COMMANDED_ADDRESS, other, GLOBAL_ADDRESS),
                     (0.8, PGN_COMMANDED_ADDRESS, command, GLOBAL_ADDRESS)])
    frames, recorder = _frames()
    drive_nodes({"node": node, "tester": tester}, CanLink(250_000), 2.5, logger=recorder)
    assert node.address == 0x63 and node.claim.state == ClaimState.CLAIMED and len(node.moves) == 1
    ids = [(J1939Id.parse(f.arbitration_id), f) for f in frames]
    claims = [(i.source, f.timestamp) for i, f in ids if i.pgn == PGN_ADDRESS_CLAIMED and i.source in (NODE, 0x63)]
    assert [s for s, _ in claims] == [NODE, 0x63]
    moved_at = claims[1][1]
    assert 0.8 + 2 * 0.055 < moved_at < 1.2                            # after the BAM's two packets
    dm1_sources = {i.source for i, f in ids if i.pgn == dm.PGN_DM1 and f.timestamp > moved_at}
    assert dm1_sources == {0x63, TESTER}                               # DM1 from the new address only
    assert not any(i.source == NODE for i, f in ids if f.timestamp > moved_at)


def _peer(lib, channel):
    ecu = lib.ElectronicControlUnit()
    ecu.connect(interface="virtual", channel=channel)
    ca = lib.ControllerApplication(lib.Name(identity_number=TESTER, manufacturer_code=0, industry_group=0,
                                            vehicle_system_instance=0, vehicle_system=0, function=0xFF,
                                            function_instance=0, ecu_instance=0, arbitrary_address_capable=0),
                                   TESTER, bypass_address_claim=True)
    ecu.add_ca(controller_application=ca)
    return ecu, ca


def test_real_time_can_j1939_reads_dm1_by_bam_dm2_by_rts_cts_and_moves_the_node():
    lib = pytest.importorskip("j1939")
    from j1939.diagnostic_messages import Dm1
    channel = f"hydrahil-j1939dm-{os.getpid()}-{next(_channels)}"
    ecu, ca = _peer(lib, channel)
    dm1_seen, dm2_seen = [], []
    Dm1(ca).subscribe(lambda sa, lamps, dtcs, ts: dm1_seen.append((sa, lamps["awl"], dtcs)))
    ca.subscribe(lambda priority, pgn, sa, ts, data: dm2_seen.append(bytes(data)) if pgn == dm.PGN_DM2 else None)
    node = Faulty([(0.0, 639, 9, True), (0.0, 520195, 2, True), (0.1, 520195, 2, False), (0.1, 520200, 18, True)])
    bus = open_bus("virtual", channel)
    stop = threading.Event()
    runner = threading.Thread(target=run_realtime, args=(node, bus, None, stop))

    def wait_for(condition):
        deadline = time.monotonic() + 30.0   # the driver's spinning thread holds the GIL: no wall-clock script
        while not condition() and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.15)   # a BAM's two packets

    try:
        runner.start()
        wait_for(lambda: node.dm1_sent >= 2)
        ca.send_request(0, dm.PGN_DM2, NODE)
        wait_for(lambda: node.requests_answered >= 1)
        ca.send_pgn(0, 0xFE, 0xD8, 6, [*node.claim.name.to_bytes(), 0x66])   # commanded address, by BAM
        wait_for(lambda: node.moves)
        sent = node.dm1_sent
        wait_for(lambda: node.dm1_sent > sent)
    finally:
        stop.set()
        runner.join()
        ecu.disconnect()
        bus.shutdown()
    active = [{(d["spn"], d["fmi"]) for d in dtcs} for sa, awl, dtcs in dm1_seen if sa in (NODE, 0x66)]
    assert {(639, 9), (520200, 18)} in active                 # two DTCs: BAM, reassembled by the peer
    assert all(awl == lib.DtcLamp.ON for sa, awl, dtcs in dm1_seen)
    assert any(sa == 0x66 for sa, _, _ in dm1_seen)           # DM1 from the commanded address
    assert dm2_seen and dm.parse_dm(dm2_seen[0])[1] == [Dtc(520195, 2, 1)]
    assert node.address == 0x66 and node.claim.state == ClaimState.CLAIMED
    assert node.transport.completed["bam sent"] >= 2
    assert {reason for _, reason in node.transport.aborted} <= {AbortReason.RESOURCES}   # a BAM cut by the move


def test_a_request_to_another_address_is_not_answered():
    node = Faulty()
    sent = []
    node.start(0.0, sent.append)
    node.on_tick(0.01)
    sent.clear()
    request = can.Message(arbitration_id=make_id(6, PGN_REQUEST, TESTER, 0x77), is_extended_id=True,
                          data=dm.PGN_DM2.to_bytes(3, "little"))
    node.on_frame(request, 0.02)
    assert sent == [] and node.requests_answered == 0
    node.on_frame(can.Message(arbitration_id=make_id(6, PGN_REQUEST, TESTER, NODE), is_extended_id=True,
                              data=dm.PGN_DM2.to_bytes(3, "little")), 0.03)
    assert len(sent) == 1 and node.requests_answered == 1
