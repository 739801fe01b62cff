"""The CiA 408 valve's faults and resets, driven frame by frame and tick by tick (no bus)."""
from __future__ import annotations

import math
import struct

import can
import pytest

from hydrahil.devices.cia408 import ValveDevice
from hydrahil.drives import VALVE_CYLINDER

NODE_ID, PERIOD = 16, 1e-3


class Bench:
    """A started valve; frames handed in by hand, its frames collected, time in ticks."""

    def __init__(self, **params):
        self.plant = VALVE_CYLINDER.make_plant(params or None)
        self.valve = ValveDevice(self.plant, NODE_ID, PERIOD)
        self.sent: list[can.Message] = []
        self.t = 0.0
        self.valve.start(0.0, self.sent.append)

    def frame(self, can_id, data):
        self.valve.on_frame(can.Message(arbitration_id=can_id, data=data, is_extended_id=False), self.t + PERIOD / 2)

    def sdo_write(self, index, value, fmt, subindex=0):
        """Expedited download; (accepted, abort code)."""
        size = struct.calcsize(fmt)
        command = 0x23 | ((4 - size) << 2)          # expedited download, size indicated
        self.frame(0x600 + NODE_ID, struct.pack("<BHB", command, index, subindex)
                   + struct.pack(fmt, value).ljust(4, b"\0"))
        answer = self.sent[-1]
        assert answer.arbitration_id == 0x580 + NODE_ID
        return answer.data[0] == 0x60, struct.unpack_from("<L", answer.data, 4)[0]

    def rpdo(self, word, setpoint):
        self.frame(0x200 + NODE_ID, struct.pack("<Hh", word, setpoint))

    def ticks(self, n, each=None):
        for _ in range(n):
            if each is not None:
                each()
            self.t += PERIOD
            self.valve.on_tick(self.t)

    def emcy_codes(self):
        return [struct.unpack_from("<H", m.data)[0] for m in self.sent if m.arbitration_id == 0x80 + NODE_ID]

    @property
    def state(self):
        return self.valve.profile.state.name


@pytest.fixture
def bench():
    b = Bench()
    b.frame(0x000, bytes([0x01, NODE_ID]))
    return b


def test_command_timeout_after_its_time_without_a_command(bench):
    assert bench.sdo_write(0x2103, 10, "<H") == (True, 0)
    bench.ticks(30, each=lambda: bench.rpdo(0x07, 4096))
    assert bench.state == "ACTIVE" and bench.plant.xv_cmd > 0
    bench.ticks(9)
    assert bench.state == "ACTIVE" and not bench.emcy_codes()
    bench.ticks(1)                                   # the 10th tick without a command
    assert bench.state == "FAULT_REACTION" and bench.emcy_codes() == [0x8250]
    assert bench.plant.xv_cmd == 0.0
    bench.ticks(1)
    assert bench.state == "FAULT_HOLD"
    bench.ticks(5, each=lambda: bench.rpdo(0x07, 4096))
    assert bench.state == "FAULT_HOLD" and bench.plant.xv_cmd == 0.0 and bench.emcy_codes() == [0x8250]
    assert bench.valve.summary()["control_words_refused"] == 5
    assert bench.valve.value(0x1001) == 0x11
    bench.ticks(3, each=lambda: bench.rpdo(0x0F, 4096))   # one reset edge
    assert bench.state == "ACTIVE" and bench.plant.xv_cmd > 0
    assert bench.emcy_codes() == [0x8250, 0x0000] and bench.valve.value(0x1001) == 0


def test_command_timeout_is_a_time_when_ticks_are_skipped(bench):
    bench.sdo_write(0x2103, 10, "<H")
    bench.rpdo(0x07, 4096)
    bench.ticks(1)
    for gap in (4, 4):                               # a busy host: one deadline in four kept
        bench.t += (gap - 1) * PERIOD
        bench.ticks(1)
    assert bench.state == "ACTIVE"                   # 8 ms since the command
    bench.t += 3 * PERIOD
    bench.ticks(1)                                   # 12 ms
    assert bench.state == "FAULT_REACTION" and bench.emcy_codes() == [0x8250]


def test_timeout_off_and_only_in_active(bench):
    bench.sdo_write(0x2103, 0, "<H")
    bench.rpdo(0x07, 4096)
    bench.ticks(200)
    assert bench.state == "ACTIVE" and not bench.emcy_codes()
    bench.sdo_write(0x2103, 5, "<H")
    bench.rpdo(0x03, 0)                              # HOLD needs no command
    bench.ticks(50)
    assert bench.state == "HOLD" and not bench.emcy_codes()


def test_non_finite_plant_state_is_a_fault_no_reset_clears(bench):
    bench.sdo_write(0x2103, 0, "<H")
    bench.rpdo(0x07, 4096)
    bench.ticks(5)
    bench.plant.state[2] = math.nan
    bench.ticks(2)
    assert bench.emcy_codes() == [0x6100]
    assert bench.state == "FAULT_DISABLED"
    assert bench.valve.sample(bench.t) is None
    assert bench.valve.summary()["fault"]
    bench.rpdo(0x07, 0)
    bench.rpdo(0x0F, 0)
    bench.ticks(3)
    assert bench.state == "FAULT_DISABLED"


def test_heartbeat_loss_of_the_master_closes_the_spool(bench):
    bench.sdo_write(0x2103, 0, "<H")
    assert bench.sdo_write(0x1016, (1 << 16) | 20, "<L", subindex=1) == (True, 0)   # node 1, 20 ms
    bench.rpdo(0x07, 4096)
    bench.ticks(10, each=lambda: bench.frame(0x701, b"\x05"))
    assert bench.state == "ACTIVE"
    bench.ticks(30)
    assert 0x8130 in bench.emcy_codes()
    assert bench.state == "FAULT_HOLD" and bench.plant.xv_cmd == 0.0
    bench.ticks(2, each=lambda: bench.frame(0x701, b"\x05"))
    bench.rpdo(0x0F, 4096)                           # the master is back: reset
    bench.ticks(1)
    assert bench.state == "ACTIVE"


def test_closed_loop_reports_the_control_deviation():
    b = Bench(tau_v=0.01)                            # a spool that lags its setpoint
    b.frame(0x000, bytes([0x01, NODE_ID]))
    assert b.sdo_write(0x6043, 2, "<b") == (True, 0)
    b.sdo_write(0x2103, 0, "<H")
    b.rpdo(0x07, 8192)
    words = []
    b.ticks(100, each=lambda: words.append(b.valve.value(0x6041)))
    assert words[2] & 0x800                          # far off the setpoint at first
    assert not words[-1] & 0x800                     # settled within 1 %
    assert all(w & 0xF == 0xF for w in words[1:])


def test_open_loop_never_reports_a_deviation():
    b = Bench(tau_v=0.01)
    b.frame(0x000, bytes([0x01, NODE_ID]))
    b.sdo_write(0x2103, 0, "<H")
    b.rpdo(0x07, 8192)
    words = []
    b.ticks(100, each=lambda: words.append(b.valve.value(0x6041)))
    assert not any(w & 0x800 for w in words)


def test_setpoint_beyond_full_scale_is_clipped_and_flagged(bench):
    bench.sdo_write(0x2103, 0, "<H")
    bench.rpdo(0x07, 20000)
    bench.ticks(2)
    assert bench.valve.value(0x6041) & 0x400
    assert bench.valve.value(0x6301) == 16384
    assert bench.valve.summary()["setpoint_clipped_ticks"] == 2
    bench.rpdo(0x07, 100)
    bench.ticks(2)
    assert not bench.valve.value(0x6041) & 0x400


def test_reset_node_restarts_the_state_machine_the_plant_runs_on(bench):
    bench.sdo_write(0x2103, 0, "<H")
    bench.rpdo(0x07, 4096)
    bench.ticks(20)
    x = bench.plant.state[0]
    bench.frame(0x000, bytes([0x81, NODE_ID]))
    assert bench.state == "INIT" and bench.valve.value(0x6041) == 0x08
    assert bench.valve.value(0x2103) == 50           # back to its default
    assert bench.sent[-1].arbitration_id == 0x700 + NODE_ID and bytes(bench.sent[-1].data) == b"\x00"
    bench.ticks(5)
    assert bench.plant.xv_cmd == 0.0 and bench.plant.state[0] >= x


def test_mode_writes_refused_while_the_loop_runs(bench):
    bench.sdo_write(0x2103, 0, "<H")
    bench.rpdo(0x03, 0)
    assert bench.sdo_write(0x6043, 2, "<b") == (False, 0x08000022)
    assert bench.sdo_write(0x6042, 1, "<b") == (False, 0x08000022)
    bench.rpdo(0x01, 0)
    assert bench.sdo_write(0x6043, 2, "<b") == (True, 0)
    assert bench.sdo_write(0x6042, 2, "<b") == (False, 0x06090031)   # only setpoint via bus


def test_plant_runs_in_every_nmt_state():
    b = Bench()                                      # PRE-OPERATIONAL: SDO only
    b.sdo_write(0x2103, 0, "<H")
    b.sdo_write(0x6300, 4096, "<h")
    b.sdo_write(0x6040, 0x07, "<H")
    b.ticks(10)
    x = b.plant.state[0]
    assert b.valve.nmt_state == "PRE-OPERATIONAL" and b.state == "ACTIVE" and x > 0
    b.frame(0x000, bytes([0x02, NODE_ID]))           # STOPPED: the spool stays where the valve holds it
    b.ticks(10)
    assert b.valve.nmt_state == "STOPPED" and b.plant.state[0] > x


def test_command_timeout_in_stopped_closes_the_spool_without_an_emcy_frame(bench):
    bench.sdo_write(0x2103, 5, "<H")
    bench.ticks(3, each=lambda: bench.rpdo(0x07, 4096))
    bench.frame(0x000, bytes([0x02, NODE_ID]))
    bench.ticks(10, each=lambda: bench.rpdo(0x07, 4096))   # RPDOs are not taken in STOPPED
    assert bench.state == "FAULT_HOLD" and bench.plant.xv_cmd == 0.0
    assert not bench.emcy_codes() and bench.valve.summary()["emcy_suppressed"] == 1
    assert bench.valve.value(0x1001) == 0x11
