"""The CiA 408 valve on a python-can ``virtual`` bus in real time, driven by a ``canopen`` master.

The valve and its CiA 406 encoder run in threads (``run_realtime``); the master is a
``canopen.RemoteNode`` made from the shipped EDS. Waits poll with generous limits: no
timing goal is asserted here.
"""
from __future__ import annotations

import itertools
import threading
import time

import can
import canopen
import pytest
from canopen.sdo import SdoAbortedError

from hydrahil.devices.cia408 import ValveDevice, build_valve_devices
from hydrahil.devices.eds import eds_path
from hydrahil.drives import EHA, VALVE_CYLINDER
from hydrahil.runtime.realtime import run_realtime

NODE_ID, ENCODER_ID = 16, 17
#: Limit for the devices' boot-up [s]: an empty numba cache compiles their physics first.
BOOT_S = 120.0
_channels = itertools.count()


def wait_until(condition, timeout=5.0, step=0.005):
    """Poll ``condition()`` until it is true; its last value."""
    end = time.monotonic() + timeout
    while not (value := condition()) and time.monotonic() < end:
        time.sleep(step)
    return value


class Rig:
    """Valve + encoder threads on one virtual channel, a canopen master on it; frames logged."""

    def __init__(self, drive=VALVE_CYLINDER):
        self.channel = f"cia408-test-{next(_channels)}"
        self.plant = drive.make_plant()
        self.nodes = build_valve_devices(drive, self.plant, NODE_ID, ENCODER_ID)
        self.valve = self.nodes["valve"]
        self.network = canopen.Network()
        self.network.connect(interface="virtual", channel=self.channel)
        self.frames: list[can.Message] = []
        self.network.notifier.add_listener(self.frames.append)
        self.node = self.network.add_node(NODE_ID, str(eds_path("cia408_valve")))
        self.encoder = self.network.add_node(ENCODER_ID, str(eds_path("cia406_encoder")))
        self.stop = threading.Event()
        self.buses = [can.Bus(interface="virtual", channel=self.channel) for _ in self.nodes]
        self.threads = [threading.Thread(target=run_realtime, args=(n, b, None, self.stop), daemon=True)
                        for n, b in zip(self.nodes.values(), self.buses, strict=False)]
        for thread in self.threads:
            thread.start()
        # as a master does: no request before the boot-up (a node loads its compiled physics
        # first, which takes seconds on an empty numba cache)
        booted = wait_until(lambda: all(self.seen(0x700 + i, b"\x00") for i in (NODE_ID, ENCODER_ID)), BOOT_S)
        assert booted, f"no boot-up of nodes {NODE_ID} and {ENCODER_ID} within {BOOT_S} s"

    def close(self):
        self.stop.set()
        for thread in self.threads:
            thread.join(5.0)
        self.network.disconnect()
        for bus in self.buses:
            bus.shutdown()

    def seen(self, can_id, data=None):
        return [m for m in list(self.frames) if m.arbitration_id == can_id and (data is None or bytes(m.data) == data)]

    def status(self):
        return self.node.sdo[0x6041].raw

    def operational_and_active(self, setpoint=0, check=True):
        self.node.nmt.send_command(0x01)
        self.node.sdo[0x6300].raw = setpoint
        self.node.sdo[0x6040].raw = 0x07
        assert not check or self.status() & 0xF == 0xF


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def test_boot_up_identity_and_heartbeat(rig):
    assert wait_until(lambda: rig.seen(0x700 + NODE_ID, b"\x00"))
    assert rig.node.sdo[0x1000].raw & 0xFFFF == 408
    assert rig.node.sdo[0x1018][2].raw == 0x408
    assert rig.node.sdo[0x1008].raw.startswith("hydrahil emulated CiA 408")   # segmented upload
    assert wait_until(lambda: rig.seen(0x700 + NODE_ID, b"\x7f"))              # heartbeat, pre-operational
    assert rig.status() == 0x08                                                  # INIT


def test_enable_command_the_spool_and_see_the_piston_move(rig):
    rig.node.sdo[0x2103].raw = 500         # command timeout [ms]: room for a loaded host
    rig.node.nmt.send_command(0x01)
    rig.node.tpdo.read(from_od=True)
    rig.node.rpdo.read(from_od=True)
    rpdo = rig.node.rpdo[1]
    rpdo["Control word"].raw = 0x07
    rpdo["Spool position setpoint"].raw = 4096          # 25 %
    rpdo.start(0.005)
    try:
        assert wait_until(lambda: rig.status() == 0x0F)
        assert wait_until(lambda: rig.node.sdo[0x6301].raw == 4096)
        x0 = rig.encoder.sdo[0x6004].raw
        rig.network.sync.start(0.01)
        tpdo = rig.node.tpdo[1]
        assert tpdo.wait_for_reception(2.0)
        assert tpdo["Status word"].raw == 0x0F
        assert tpdo["Spool position actual value"].raw == 4096
        assert tpdo["Port A pressure actual value"].raw > 0
        assert wait_until(lambda: rig.encoder.sdo[0x6004].raw > x0 + 1000)   # > 1 mm more [um]
    finally:
        rpdo.stop()
        rig.network.sync.stop()


def test_hold_holds_the_hold_setpoint(rig):
    rig.node.sdo[0x6314].raw = 1024
    rig.node.sdo[0x2103].raw = 0           # no command timeout: SDO commands only
    rig.operational_and_active(setpoint=4096)
    assert wait_until(lambda: rig.node.sdo[0x6301].raw == 4096)
    rig.node.sdo[0x6040].raw = 0x03
    assert rig.status() == 0x0B
    assert wait_until(lambda: rig.node.sdo[0x6301].raw == 1024)
    rig.node.sdo[0x6300].raw = 8000        # ignored in HOLD
    time.sleep(0.02)
    assert rig.node.sdo[0x6301].raw == 1024
    rig.node.sdo[0x6040].raw = 0x01        # DISABLED: spool closed
    assert rig.status() == 0x09
    assert wait_until(lambda: rig.node.sdo[0x6301].raw == 0)


def test_command_timeout_sends_emcy_and_closes_the_spool(rig):
    rig.node.sdo[0x2103].raw = 20          # ms
    rig.operational_and_active(setpoint=4096)
    emcy = wait_until(lambda: [e for e in rig.node.emcy.log if e.code == 0x8250])
    assert emcy and emcy[0].register & 0x11 == 0x11
    assert wait_until(lambda: rig.status() & 0xF == 0b0011)    # FAULT_REACTION for a tick, then FAULT_HOLD
    assert rig.node.sdo[0x1001].raw & 0x10
    assert rig.node.sdo[0x1003][1].raw & 0xFFFF == 0x8250
    assert wait_until(lambda: rig.node.sdo[0x6301].raw == 0)
    # refused as the profile says: the word is taken, the state is not raised
    rig.node.sdo[0x6040].raw = 0x07
    assert rig.status() & 0xF == 0b0011
    rig.node.sdo[0x2103].raw = 0           # no second timeout while the spool opens again
    rig.node.sdo[0x6040].raw = 0x0F        # reset edge, the command is back: to HOLD and on to ACTIVE
    assert rig.status() == 0x0F
    assert wait_until(lambda: rig.node.sdo[0x6301].raw == 4096)


def test_end_stop_sends_emcy_and_closes_the_spool(rig):
    rig.node.sdo[0x2103].raw = 0
    rig.operational_and_active(setpoint=-4096, check=False)   # the piston starts at the end x = 0
    assert wait_until(lambda: [e for e in rig.node.emcy.log if e.code == 0xFF01])
    assert wait_until(lambda: rig.status() & 0xF == 0b0011)   # after a tick of FAULT_REACTION
    assert wait_until(lambda: rig.node.sdo[0x6301].raw == 0)
    rig.node.sdo[0x6300].raw = 4096
    rig.node.sdo[0x6040].raw = 0x0F                      # the reset is taken: away from the stop
    assert rig.status() == 0x0F
    assert wait_until(lambda: rig.valve.sample(0.0)["PistonPosition"] > 1e-3)
    assert rig.valve.emcy_sent["end_stop"] == 1


def test_bad_sdo_requests_get_abort_codes(rig):
    with pytest.raises(SdoAbortedError) as exc:
        rig.node.sdo[0x6043].raw = 5           # no such control mode here
    assert exc.value.code == 0x06090031
    with pytest.raises(SdoAbortedError) as exc:
        rig.node.sdo[0x6301].raw = 1           # actual value is read-only
    assert exc.value.code == 0x06010002
    rig.node.sdo[0x6043].raw = 2               # closed loop, while not in HOLD/ACTIVE
    rig.node.sdo[0x2103].raw = 0
    rig.operational_and_active()
    with pytest.raises(SdoAbortedError) as exc:
        rig.node.sdo[0x6043].raw = 1           # the loop runs: refused in this state
    assert exc.value.code == 0x08000022
    assert rig.node.sdo[0x6043].raw == 2
    assert rig.valve.summary()["sdo_aborts"] == 3


def test_eha_valve():
    r = Rig(EHA)
    try:
        r.node.sdo[0x2103].raw = 0
        r.operational_and_active(setpoint=8192)       # 50 %: 5 V
        assert wait_until(lambda: abs(r.node.sdo[0x6301].raw - 8192) <= 16)   # the servo valve's lag
        assert r.plant.voltage == pytest.approx(5.0)
        assert r.node.sdo[0x2101].raw == 0                                      # no port pressures in its model
    finally:
        r.close()


def test_valve_refuses_a_drive_without_a_spool():
    from hydrahil.drives import PUMP_CYLINDER
    from hydrahil.errors import ConfigError
    with pytest.raises(ConfigError, match="one spool"):
        ValveDevice(PUMP_CYLINDER.make_plant(), drive=PUMP_CYLINDER)
