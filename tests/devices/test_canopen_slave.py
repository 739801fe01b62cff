"""The generic CANopen slave against a master built with ``canopen``, and in lockstep.

The real-time tests run the slave with ``run_realtime`` in a thread on python-can's
in-process bus; the master is a ``canopen.Network`` with a ``RemoteNode`` on its own
end of the same channel. The slave's dictionary is the shipped encoder EDS plus an
RPDO and a few manufacturer objects, the master's a copy of the same.
"""
from __future__ import annotations

import itertools
import os
import struct
import threading
import time
from contextlib import contextmanager

import can
import canopen
import pytest
from canopen import objectdictionary as odt
from canopen.sdo import SdoAbortedError, SdoCommunicationError

from hydrahil.bus.link import CanLink
from hydrahil.bus.node import TickedNode
from hydrahil.devices.canopen_slave import CanopenSlave, decoded_integer
from hydrahil.devices.eds import load_eds
from hydrahil.errors import EdsError
from hydrahil.runtime.lockstep import drive_nodes
from hydrahil.runtime.realtime import run_realtime

NODE = 5
PERIOD_S = 0.001
COUNTER, SETPOINT, WIDE, LIMITED = 0x2000, 0x2001, 0x2002, 0x2003
_channels = itertools.count()


def _var(name, index, subindex, data_type, access, default, mappable=False, high=None):
    var = odt.ODVariable(name, index, subindex)
    var.data_type, var.access_type, var.default, var.pdo_mappable, var.max = (
        data_type, access, default, mappable, high)
    return var


def _record(name, index, members):
    record = odt.ODRecord(name, index)
    for member in members:
        record.add_member(member)
    return record


def device_od() -> canopen.ObjectDictionary:
    """The encoder EDS plus RPDO1 (0x1400/0x1600) and manufacturer objects 0x2000-0x2003."""
    od = load_eds("cia406_encoder", NODE)
    od.add_object(_record("RPDO1 communication parameter", 0x1400, [
        _var("Highest sub-index supported", 0x1400, 0, odt.UNSIGNED8, "const", 2),
        _var("COB-ID used by RPDO", 0x1400, 1, odt.UNSIGNED32, "rw", 0x200 + NODE),
        _var("Transmission type", 0x1400, 2, odt.UNSIGNED8, "rw", 255)]))
    od.add_object(_record("RPDO1 mapping parameter", 0x1600, [
        _var("Number of mapped objects", 0x1600, 0, odt.UNSIGNED8, "rw", 2),
        _var("Mapped object 1", 0x1600, 1, odt.UNSIGNED32, "rw", SETPOINT << 16 | 0x10),
        _var("Mapped object 2", 0x1600, 2, odt.UNSIGNED32, "rw", WIDE << 16 | 0x20),
        *(_var(f"Mapped object {k}", 0x1600, k, odt.UNSIGNED32, "rw", 0) for k in range(3, 9))]))
    od.add_object(_var("Tick counter", COUNTER, 0, odt.UNSIGNED16, "ro", 0, mappable=True))
    od.add_object(_var("Setpoint", SETPOINT, 0, odt.INTEGER16, "rw", 0, mappable=True))
    od.add_object(_var("Wide setpoint", WIDE, 0, odt.INTEGER32, "rw", 0, mappable=True))
    od.add_object(_var("Limited value", LIMITED, 0, odt.UNSIGNED16, "rw", 10, high=100))
    return od


class Device(CanopenSlave):
    """A slave that counts its ticks into 0x2000 and records its hooks."""

    def __init__(self, od=None):
        super().__init__(od or device_od(), NODE, PERIOD_S, "device")
        self.calls: list[tuple] = []
        self.raise_emcy = threading.Event()
        self.ticks = 0
        self.rpdo_times: list[float] = []

    def device_tick(self, now):
        self.ticks += 1
        self.set_value(COUNTER, 0, self.ticks & 0xFFFF)
        if self.raise_emcy.is_set():
            self.raise_emcy.clear()
            self.emcy(0x8110, 0x10, b"\x2a")

    def on_sync(self, now):
        self.calls.append(("sync", self.value(SETPOINT)))

    def on_rpdo(self, number, now):
        self.calls.append(("rpdo", number, self.value(SETPOINT), self.value(WIDE)))
        self.rpdo_times.append(now)

    def on_nmt_state(self, old, new):
        self.calls.append(("nmt", old, new))

    def on_reset_node(self):
        self.calls.append(("reset node",))


class Frames(can.Listener):
    """Every frame the master's end of the bus receives, with its arrival time."""

    def __init__(self):
        self.frames: list[can.Message] = []

    def on_message_received(self, msg):
        self.frames.append(msg)

    def with_id(self, can_id):
        return [m for m in list(self.frames) if m.arbitration_id == can_id]


@contextmanager
def master_and_slave(slave: CanopenSlave, master_od=None):
    """A ``canopen`` master (network, RemoteNode with ``master_od``, frame recorder) and
    ``slave`` running in real time; yields once the slave's boot-up arrived."""
    channel = f"hydrahil-coslave-{os.getpid()}-{next(_channels)}"
    frames = Frames()
    network = canopen.Network()
    network.listeners.append(frames)
    network.connect(interface="virtual", channel=channel, receive_own_messages=False)
    node = network.add_node(slave.node_id, master_od or device_od())
    bus = can.Bus(interface="virtual", channel=channel)
    stop = threading.Event()
    thread = threading.Thread(target=run_realtime, args=(slave, bus, None, stop), kwargs={"spin_s": 0.0})
    thread.start()
    try:
        wait_for(lambda: frames.with_id(0x700 + slave.node_id))
        yield network, node, frames
    finally:
        stop.set()
        thread.join(5)
        network.disconnect()
        bus.shutdown()


def wait_for(condition, timeout=2.0):
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            raise AssertionError("condition not met in time")
        time.sleep(0.005)
    return condition()


def abort_code(call) -> int:
    """The abort code ``call`` (an SDO request) raised.

    Not ``pytest.raises``: canopen's segmented-download stream sends a closing segment
    when it is collected, and holding the traceback would let that happen in the middle
    of a later request.
    """
    try:
        call()
    except SdoAbortedError as exc:
        return exc.code
    raise AssertionError("the request was not aborted")


# --- real time, against canopen's master ------------------------------------------------------
def test_boot_up_identity_and_a_segmented_device_name():
    slave = Device()
    with master_and_slave(slave) as (_, node, frames):
        assert bytes(frames.with_id(0x700 + NODE)[0].data) == b"\x00"   # boot-up
        assert node.sdo[0x1000].raw & 0xFFFF == 406
        identity = [node.sdo[0x1018][k].raw for k in range(1, 5)]
        assert identity == [0, 0x406, 0x00010000, 1]
        name = node.sdo[0x1008].raw
        responses = frames.with_id(0x580 + NODE)
    assert name == "hydrahil emulated CiA 406 linear encoder"
    init = next(r for r in responses if r.data[0] & 0xE0 == 0x40 and r.data[1:3] == b"\x08\x10")
    assert not init.data[0] & 0x02 and struct.unpack_from("<L", init.data, 4)[0] == len(name)  # segmented
    assert slave.nmt_state == "PRE-OPERATIONAL" and slave.summary()["boot_ups"] == 1


def test_nmt_start_stop_pre_operational_and_the_heartbeat_state():
    slave = Device()
    with master_and_slave(slave) as (_, node, _frames):
        node.sdo[0x1017].raw = 10
        for command, state in (("OPERATIONAL", "OPERATIONAL"), ("STOPPED", "STOPPED"),
                               ("PRE-OPERATIONAL", "PRE-OPERATIONAL"), ("OPERATIONAL", "OPERATIONAL")):
            node.nmt.state = command
            wait_for(lambda state=state: slave.nmt_state == state)
            node.nmt.wait_for_heartbeat(1.0)
            assert node.nmt.state == state   # the heartbeat's state byte
        node.nmt.state = "STOPPED"
        wait_for(lambda: slave.nmt_state == "STOPPED")
        with pytest.raises(SdoCommunicationError):   # no SDO in STOPPED
            _ = node.sdo[0x1000].raw
        node.nmt.state = "PRE-OPERATIONAL"
        wait_for(lambda: slave.nmt_state == "PRE-OPERATIONAL")
        assert node.sdo[0x1000].raw & 0xFFFF == 406
    assert [c[1:] for c in slave.calls if c[0] == "nmt"][:2] == [("INITIALISING", "PRE-OPERATIONAL"),
                                                                  ("PRE-OPERATIONAL", "OPERATIONAL")]


def test_reset_communication_restores_communication_objects_and_reset_node_every_object():
    slave = Device()
    with master_and_slave(slave) as (_, node, frames):
        node.sdo[0x1017].raw = 20
        node.sdo[LIMITED].raw = 55
        node.nmt.state = "RESET COMMUNICATION"
        wait_for(lambda: len(frames.with_id(0x700 + NODE)) and slave.summary()["boot_ups"] == 2)
        assert node.sdo[0x1017].raw == 100 and node.sdo[LIMITED].raw == 55
        assert ("reset node",) not in slave.calls
        node.nmt.state = "RESET"
        wait_for(lambda: slave.summary()["boot_ups"] == 3)
        assert node.sdo[LIMITED].raw == 10
        boot_ups = [m for m in frames.with_id(0x700 + NODE) if bytes(m.data) == b"\x00"]
    assert len(boot_ups) == 3 and ("reset node",) in slave.calls
    assert slave.nmt_state == "PRE-OPERATIONAL"


def test_heartbeat_producer_follows_0x1017():
    slave = Device()
    with master_and_slave(slave) as (_, node, frames):
        node.sdo[0x1017].raw = 20
        start = len(frames.with_id(0x700 + NODE))
        time.sleep(0.3)
        beats = frames.with_id(0x700 + NODE)[start:]
        node.sdo[0x1017].raw = 0
        time.sleep(0.05)
        silent_from = len(frames.with_id(0x700 + NODE))
        time.sleep(0.15)
        after_off = frames.with_id(0x700 + NODE)[silent_from:]
    assert 5 <= len(beats) <= 20 and all(bytes(b.data) == b"\x7f" for b in beats)
    assert after_off == []


def test_tpdo_on_every_sync_and_every_second_sync_with_the_masters_mapping():
    slave = Device()
    with master_and_slave(slave) as (network, node, frames):
        node.tpdo.read()
        tpdo = node.tpdo[1]
        tpdo.clear()
        tpdo.add_variable(COUNTER)
        tpdo.add_variable(0x1001)
        tpdo.trans_type = 1
        tpdo.enabled = True
        tpdo.save()
        node.tpdo[2].read()
        node.tpdo[2].trans_type = 2
        node.tpdo[2].enabled = True
        node.tpdo[2].save()
        node.nmt.state = "OPERATIONAL"
        wait_for(lambda: slave.nmt_state == "OPERATIONAL")
        for _ in range(6):
            network.sync.transmit()
            time.sleep(0.01)
        wait_for(lambda: slave.summary()["sync"] == 6)
        time.sleep(0.05)
        first, second = frames.with_id(0x180 + NODE), frames.with_id(0x280 + NODE)
    assert len(first) == 6 and len(second) == 3
    counts = [struct.unpack("<HB", bytes(m.data)) for m in first]
    assert all(len(m.data) == 3 for m in first) and all(register == 0 for _, register in counts)
    assert all(b > a for (a, _), (b, _) in itertools.pairwise(counts))   # the tick counter, live
    assert all(len(m.data) == 4 for m in second) and slave.summary()["sync"] == 6


def test_master_remaps_a_tpdo_by_sdo_and_sees_the_new_layout():
    slave = Device()
    with master_and_slave(slave) as (_network, node, frames):
        node.sdo[0x1800][5].raw = 5
        node.tpdo.read()
        tpdo = node.tpdo[1]
        tpdo.clear()
        tpdo.add_variable(SETPOINT)
        tpdo.add_variable(WIDE)
        tpdo.save()
        node.sdo[SETPOINT].raw = -1234
        node.sdo[WIDE].raw = 70000
        node.nmt.state = "OPERATIONAL"
        assert tpdo.wait_for_reception(1.0) is not None
        values = [var.raw for var in tpdo]
        layout = [(var.index, var.offset, var.length) for var in tpdo]
    assert values == [-1234, 70000]
    assert layout == [(SETPOINT, 0, 16), (WIDE, 16, 32)]
    assert all(len(m.data) == 6 for m in frames.with_id(0x180 + NODE))


def test_invalid_cob_id_silences_a_tpdo():
    slave = Device()
    with master_and_slave(slave) as (_, node, frames):
        node.sdo[0x1800][1].raw = 0x80000180 + NODE
        node.nmt.state = "OPERATIONAL"
        time.sleep(0.1)
        assert frames.with_id(0x180 + NODE) == []
        node.sdo[0x1800][1].raw = 0x180 + NODE   # valid again, event timer 1 ms
        wait_for(lambda: len(frames.with_id(0x180 + NODE)) > 10)


def test_rpdo_writes_its_objects_then_calls_on_rpdo():
    slave = Device()
    with master_and_slave(slave) as (_, node, _frames):
        node.rpdo.read()
        node.nmt.state = "OPERATIONAL"
        wait_for(lambda: slave.nmt_state == "OPERATIONAL")
        node.rpdo[1][0].raw = -300
        node.rpdo[1][1].raw = -2_000_000
        node.rpdo[1].transmit()
        wait_for(lambda: any(c[0] == "rpdo" for c in slave.calls))
        assert node.sdo[SETPOINT].raw == -300 and node.sdo[WIDE].raw == -2_000_000
    assert ("rpdo", 1, -300, -2_000_000) in slave.calls and slave.summary()["rpdo"] == 1


def test_bad_sdo_requests_get_their_abort_codes():
    slave = Device()
    with master_and_slave(slave) as (_, node, _frames):
        sdo = node.sdo
        codes = {
            "no object": abort_code(lambda: sdo.upload(0x2FFF, 0)),
            "no subindex": abort_code(lambda: sdo.upload(0x1018, 9)),
            "read-only": abort_code(lambda: sdo.download(0x1000, 0, b"\x00\x00\x00\x00")),
            "read-only, segmented": abort_code(lambda: sdo.download(0x1008, 0, b"a longer name")),
            "length": abort_code(lambda: sdo.download(0x1017, 0, b"\x01\x02\x03\x04")),
            "too high": abort_code(lambda: sdo.download(LIMITED, 0, struct.pack("<H", 101))),
            "mapping a valid PDO": abort_code(lambda: sdo.download(0x1A00, 0, b"\x00")),
        }
        sdo.download(0x1800, 1, struct.pack("<L", 0x80000180 + NODE))   # TPDO1 invalid
        codes["mapping before 0 entries"] = abort_code(lambda: sdo.download(0x1A00, 1, struct.pack("<L", 0x60040020)))
        sdo.download(0x1A00, 0, b"\x00")
        codes |= {
            "unmappable": abort_code(lambda: sdo.download(0x1A00, 1, struct.pack("<L", 0x10080020))),
            "mapped too long": abort_code(lambda: [sdo.download(0x1A00, k, struct.pack("<L", 0x60040020))
                                                   for k in (1, 2, 3)] and sdo.download(0x1A00, 0, b"\x03")),
            "history not cleared to 0": abort_code(lambda: sdo.download(0x1003, 0, b"\x01")),
        }
        sdo.download(0x1400, 1, struct.pack("<L", 0x80000200 + NODE))   # RPDO1 invalid, 0 entries
        sdo.download(0x1600, 0, b"\x00")
        codes["read-only into an RPDO"] = abort_code(lambda: sdo.download(0x1600, 1, struct.pack("<L", 0x20000010)))
        assert sdo.upload(0x1017, 0) == b"\x64\x00"   # still answering
    assert codes == {"no object": 0x06020000, "no subindex": 0x06090011, "read-only": 0x06010002,
                     "read-only, segmented": 0x06010002, "length": 0x06070010, "too high": 0x06090031,
                     "mapping a valid PDO": 0x08000022, "mapping before 0 entries": 0x08000022,
                     "unmappable": 0x06040041, "mapped too long": 0x06040042,
                     "read-only into an RPDO": 0x06040041, "history not cleared to 0": 0x06090030}
    assert slave.summary()["sdo_aborts"] >= len(codes)   # canopen's client sends a segment after an abort


def test_emcy_frame_error_register_and_history():
    slave = Device()
    with master_and_slave(slave) as (_, node, _frames):
        slave.raise_emcy.set()
        error = node.emcy.wait(0x8110, 1.0)
        assert error is not None and error.register == 0x11 and error.data == b"\x2a\x00\x00\x00\x00"
        assert node.sdo[0x1001].raw == 0x11
        assert node.sdo[0x1003][0].raw == 1 and node.sdo[0x1003][1].raw == 0x8110
        node.sdo[0x1003][0].raw = 0
        assert node.sdo[0x1003][0].raw == 0
    assert slave.summary()["emcy"] == 1


# --- direct calls and lockstep ----------------------------------------------------------------
def message(can_id, data):
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=False)


def test_malformed_frames_are_counted_and_dropped():
    slave, sent = Device(), []
    slave.start(0.0, sent.append)
    for frame in (message(0x600 + NODE, b"\x40\x00"), message(0x000, b"\x01"), message(0x000, b"\x07\x05"),
                  message(0x080, b"\x01\x02"), message(0x600 + NODE, b"\x60" + bytes(7)),
                  message(0x600 + NODE, b"\xe0" + bytes(7))):
        slave.on_frame(frame, 0.001)
    slave.on_frame(message(0x000, b"\x01\x05"), 0.002)
    slave.on_frame(message(0x200 + NODE, b"\x01\x02"), 0.003)   # RPDO shorter than its mapping
    summary = slave.summary()
    assert summary["malformed"] == 5 and summary["rpdo"] == 0 and summary["emcy"] == 1
    aborts = [struct.unpack_from("<L", m.data, 4)[0] for m in sent if m.arbitration_id == 0x580 + NODE]
    assert aborts == [0x05040001, 0x05040001]     # a segment without a transfer, an unknown command
    emcy = next(m for m in sent if m.arbitration_id == 0x080 + NODE)
    assert bytes(emcy.data[:3]) == b"\x10\x82\x11"  # PDO length error, communication error


class ScriptedMaster(TickedNode):
    """A node that sends scripted frames at given times [s] and keeps nothing it receives."""

    period_s = 0.0005

    def __init__(self, script):
        self.script = sorted(script, key=lambda item: item[0])

    def start(self, now, send, clock=None):
        self._send = send

    def on_frame(self, msg, now):
        pass

    def on_tick(self, now):
        while self.script and self.script[0][0] <= now + 1e-9:
            _, can_id, data = self.script.pop(0)
            self._send(message(can_id, data))

    def stop(self, now):
        pass

    def on_send_error(self, exc):
        pass


class SentFrames:
    """A stage that keeps every frame the slave hands to the bus, stamped when it was sent."""

    def __init__(self):
        self.frames = []

    def wrap_send(self, send):
        def recorded(msg):
            self.frames.append((round(msg.timestamp, 9), msg.arbitration_id, bytes(msg.data)))
            send(msg)
        return recorded

    def before_tick(self, node, now):
        pass


def run_scripted(script, duration=0.2, slave=None):
    """The bus as it was logged, and the slave's frames as it sent them."""
    frames, sent = Frames(), SentFrames()
    slave = slave or Device()
    slave.stages.append(sent)
    drive_nodes({"master": ScriptedMaster(script), "device": slave}, CanLink(1_000_000, seed=1), duration,
                 logger=frames)
    return slave, [(round(m.timestamp, 9), m.arbitration_id, bytes(m.data)) for m in frames.frames], sent.frames


SCRIPT = [(0.0100, 0x600 + NODE, bytes([0x2B, 0x17, 0x10, 0, 10, 0, 0, 0])),     # heartbeat 10 ms
          (0.0105, 0x600 + NODE, bytes([0x2B, 0x00, 0x18, 0x05, 5, 0, 0, 0])),   # TPDO1 event timer 5 ms
          (0.0110, 0x600 + NODE, bytes([0x2F, 0x01, 0x18, 0x02, 1, 0, 0, 0])),   # TPDO2 ... type 1
          (0.0115, 0x600 + NODE, bytes([0x23, 0x01, 0x18, 0x01, 0x85, 0x02, 0, 0])),  # ... valid
          (0.0118, 0x600 + NODE, bytes([0x2F, 0x00, 0x14, 0x02, 1, 0, 0, 0])),   # RPDO1 synchronous
          (0.0120, 0x600 + NODE, bytes([0x40, 0x08, 0x10, 0, 0, 0, 0, 0])),
          (0.0125, 0x600 + NODE, bytes([0x60, 0, 0, 0, 0, 0, 0, 0])),
          (0.0130, 0x600 + NODE, bytes([0x70, 0, 0, 0, 0, 0, 0, 0])),
          (0.0200, 0x000, bytes([0x01, 0])),
          *((0.0300 + 0.01 * k, 0x080, b"") for k in range(10)),
          (0.0455, 0x200 + NODE, struct.pack("<hl", 77, -5)),                     # applied at the next SYNC
          (0.1500, 0x000, bytes([0x82, NODE]))]


def test_lockstep_runs_are_identical_and_keep_the_configured_timing():
    slave, frames, own = run_scripted(SCRIPT)
    _, again, _ = run_scripted(SCRIPT)
    assert frames == again and len(frames) > 60
    assert min(t for t, i, _ in own if i in (0x185, 0x285)) > 0.02   # PDOs only once OPERATIONAL
    assert max(t for t, i, _ in own if i in (0x185, 0x285)) < 0.15   # and not after reset communication
    beats = [t for t, i, d in own if i == 0x700 + NODE and d != b"\x00"]
    assert beats[0] == 0.02 and beats[-1] == 0.15 and {round(b - a, 6) for a, b in itertools.pairwise(beats)} == {0.01}
    event = [t for t, i, _ in own if i == 0x185 and t < 0.15]
    assert {round(b - a, 6) for a, b in itertools.pairwise(event)} == {0.005}
    assert len([1 for _, i, _ in own if i == 0x285]) == 10   # one per SYNC
    assert [i for _, i, d in own if d == b"\x00"] == [0x700 + NODE] * 2   # boot-up, and after reset comm
    rpdo_at = next(k for k, c in enumerate(slave.calls) if c[0] == "rpdo")
    assert slave.calls[rpdo_at - 1] == ("sync", 0) and slave.calls[rpdo_at] == ("rpdo", 1, 77, -5)
    assert 0.05 < slave.rpdo_times[0] < 0.0501   # received at 0.0455, applied at the next SYNC


def test_heartbeat_starts_at_its_period_after_boot_up():
    _, frames, _ = run_scripted([], duration=0.35)
    beats = [t for t, i, _ in frames if i == 0x700 + NODE]
    assert len(beats) == 4 and [round(t - beats[0], 6) for t in beats] == [0.0, 0.1, 0.2, 0.3]


class Watcher(Device):
    def on_heartbeat_lost(self, producer_id, now):
        self.calls.append(("lost", producer_id, round(now, 6)))


def test_heartbeat_consumer_raises_emcy_once_when_the_master_falls_silent():
    consumer = struct.pack("<L", 1 << 16 | 25)   # node 1, 25 ms
    script = [(0.005, 0x600 + NODE, bytes([0x23, 0x16, 0x10, 0x01]) + consumer),
              *((0.010 + 0.01 * k, 0x701, b"\x05") for k in range(5)),     # last one at 0.05
              *((0.150 + 0.01 * k, 0x701, b"\x05") for k in range(3)),     # back, then silent from 0.17
              (0.180, 0x701, b"\x05\x00")]                                   # malformed: not a heartbeat
    slave, _, sent = run_scripted(script, 0.3, Watcher())
    lost = [c for c in slave.calls if c[0] == "lost"]
    assert [c[1] for c in lost] == [1, 1] and 0.075 < lost[0][2] <= 0.077 and 0.195 < lost[1][2] <= 0.197
    emcy = [d for _, i, d in sent if i == 0x080 + NODE]
    assert emcy == [struct.pack("<HB5s", 0x8130, 0x11, b"\x01")] * 2
    assert slave.summary()["heartbeats_lost"] == 2


def _expedited_write(index, subindex, value: int, size: int) -> can.Message:
    command = 0x23 | (4 - size) << 2
    return message(0x600 + NODE, bytes([command]) + struct.pack("<HBL", index, subindex, value))


def test_event_hook_type_0_tpdo_and_a_moved_sync_cob_id():
    slave, sent = Device(), []
    slave.start(0.0, sent.append)
    for index, subindex, value, size in ((0x1800, 5, 0, 2),                    # TPDO1: no event timer
                                         (0x1801, 2, 0, 1), (0x1801, 1, 0x285, 4),   # TPDO2: acyclic sync
                                         (0x1005, 0, 0x81, 4)):                # SYNC now on 0x081
        slave.on_frame(_expedited_write(index, subindex, value, size), 0.001)
    slave.on_frame(message(0x000, bytes([0x01, NODE])), 0.002)

    def tpdos(t0):
        return [m.arbitration_id for m in sent if m.timestamp > t0 and m.arbitration_id in (0x185, 0x285)]

    slave.on_tick(0.003)                    # entering OPERATIONAL sends the event-driven TPDO once
    assert tpdos(0.002) == [0x185]
    slave.on_tick(0.004)
    slave.mark_changed(COUNTER)             # mapped by neither
    slave.on_tick(0.005)
    assert tpdos(0.003) == []
    slave.mark_changed(0x6004)              # position: in both
    slave.on_tick(0.006)
    slave.on_frame(message(0x080, b""), 0.0065)   # the old SYNC COB-ID: nothing
    slave.on_frame(message(0x081, b""), 0.007)
    slave.on_frame(message(0x081, b""), 0.008)    # nothing changed since the last SYNC
    assert tpdos(0.005) == [0x185, 0x285] and slave.summary()["sync"] == 2
    assert [m.timestamp for m in sent if m.arbitration_id == 0x285] == [0.007]


def test_a_minimal_dictionary_uses_the_predefined_connection_set():
    od = canopen.ObjectDictionary()
    od.add_object(_var("Device type", 0x1000, 0, odt.UNSIGNED32, "ro", 0x00000196))
    od.add_object(_var("Error register", 0x1001, 0, odt.UNSIGNED8, "ro", 0))
    slave, sent = CanopenSlave(od, NODE, PERIOD_S), []
    slave.start(0.0, sent.append)
    slave.on_frame(message(0x600 + NODE, bytes([0x40, 0x00, 0x10, 0, 0, 0, 0, 0])), 0.001)
    slave.on_frame(message(0x000, bytes([0x01, 0])), 0.002)   # all nodes
    slave.on_frame(message(0x080, b""), 0.003)
    for k in range(1, 1001):
        slave.on_tick(k * PERIOD_S)
    slave.emcy(0x5000, 0)
    assert [(m.arbitration_id, bytes(m.data)) for m in sent] == [
        (0x700 + NODE, b"\x00"), (0x580 + NODE, bytes([0x43, 0x00, 0x10, 0, 0x96, 0x01, 0, 0])),
        (0x080 + NODE, bytes([0x00, 0x50, 0x01, 0, 0, 0, 0, 0]))]   # no heartbeat, no PDO
    assert slave.value(0x1001) == 1 and slave.summary()["sync"] == 1


def test_error_history_keeps_the_newest_first_up_to_its_depth():
    slave = Device()
    slave.start(0.0, lambda msg: None)
    for code in (0x1000, 0x2310, 0x3210, 0x4210, 0x5000):
        slave.emcy(code, 0)
    assert [slave.value(0x1003, k) for k in range(5)] == [4, 0x5000, 0x4210, 0x3210, 0x2310]
    slave.clear_emcy()
    assert slave.value(0x1001) == 0 and slave.value(0x1003, 0) == 4   # an error reset keeps the history


def test_sync_cob_id_and_heartbeat_consumer_follow_writes_after_first_use():
    """Both settings are read once and kept: a later write of 0x1005 or 0x1016 must take effect."""
    slave, sent = Device(), []
    slave.start(0.0, sent.append)
    slave.on_frame(message(0x000, bytes([0x01, NODE])), 0.001)
    slave.on_frame(message(0x080, b""), 0.002)            # SYNC at the default COB-ID: counted
    slave.on_frame(_expedited_write(0x1005, 0, 0x81, 4), 0.003)
    slave.on_frame(message(0x080, b""), 0.004)            # the old COB-ID: not a SYNC any more
    assert slave.summary()["sync"] == 1
    slave.on_frame(message(0x081, b""), 0.005)
    assert slave.summary()["sync"] == 2
    slave.on_frame(message(0x701, b"\x05"), 0.005)        # a heartbeat nobody consumes yet
    slave.on_frame(_expedited_write(0x1016, 1, 1 << 16 | 5, 4), 0.006)   # consume node 1, 5 ms
    slave.on_frame(message(0x701, b"\x05"), 0.006)
    for k in range(1, 12):
        slave.on_tick(0.006 + k * PERIOD_S)
    assert slave.summary()["heartbeats_lost"] == 1


def test_an_integer_object_decodes_to_its_number_and_another_type_is_refused():
    counts = odt.ODVariable("Event timer", 0x1400, 5)
    counts.data_type = odt.UNSIGNED16
    assert decoded_integer(counts, struct.pack("<H", 250)) == 250
    real = odt.ODVariable("Gain", 0x2000)
    real.data_type = odt.REAL32
    with pytest.raises(EdsError, match=r"0x2000 sub 0 \(Gain\) holds 1.5, not an integer"):
        decoded_integer(real, struct.pack("<f", 1.5))
