"""LSS (CiA 305) in every emulated device: two transducers of one type, unconfigured on one bus,
get their node IDs from ``canopen``'s LSS master, by fast scan and by selective switch.

The LSS master is canopen's ``network.lss`` on a network whose frames pass to the devices
within the call (:class:`~hydrahil.devices.config_exchange.DirectExchange`), so its answer
timeout can be short: every answer has arrived when the request returns.
"""
from __future__ import annotations

import configparser
import os
import struct
import threading

import can
import canopen
import pytest
from canopen.lss import LssError
from test_canopen_slave import wait_for

from hydrahil.devices.canopen_master import RoutedNetwork
from hydrahil.devices.canopen_slave import CanopenSlave
from hydrahil.devices.cia402 import DriveDevice
from hydrahil.devices.cia404 import TransducerNode
from hydrahil.devices.cia406 import EncoderNode
from hydrahil.devices.cia408 import ValveDevice
from hydrahil.devices.config_exchange import DirectExchange
from hydrahil.devices.eds import eds_path, load_eds, shipped_eds
from hydrahil.devices.slave.lss import CONFIGURATION, UNCONFIGURED, WAITING
from hydrahil.drives import PUMP_CYLINDER, VALVE_CYLINDER
from hydrahil.errors import ConfigError
from hydrahil.runtime.realtime import run_realtime

VENDOR, PRODUCT, REVISION = 0, 0x404, 0x00010000
#: Serial numbers: the first differs from the second in bit 0 and bit 9 only.
SERIALS = {"pressure-a": 0x0000_0A01, "pressure-b": 0x0000_0800}
WAITING_STATE, CONFIGURATION_STATE = 0, 1


def pressures(now):
    return {"PressureA": 120.0, "PressureB": 40.0}


class RecordingNetwork(RoutedNetwork):
    """The LSS master's network; keeps every frame it sends and hears."""

    def __init__(self):
        super().__init__()
        self.frames: list[tuple[int, bytes]] = []

    def send_message(self, can_id, data, remote=False):
        self.frames.append((can_id, bytes(data)))
        super().send_message(can_id, data, remote)

    def notify(self, can_id, data, timestamp):
        self.frames.append((can_id, bytes(data)))
        super().notify(can_id, data, timestamp)


class Bus:
    """Devices (default: two unconfigured transducers of one type) and canopen's LSS master."""

    def __init__(self, devices=None):
        self.exchange = DirectExchange()
        self.devices = devices or {name: TransducerNode(pressures, name[-1].upper(), UNCONFIGURED, serial)
                                   for name, serial in SERIALS.items()}
        for tap in self.exchange.attach(self.devices).values():
            tap.start(0.0, lambda msg: None)
        self.network = RecordingNetwork()
        self.network.route = self.exchange.open(self.network)
        self.lss = self.network.lss
        self.lss.RESPONSE_TIMEOUT = 0.02
        self.frames = self.network.frames

    def boot_ups(self):
        return [can_id - 0x700 for can_id, data in self.frames if 0x700 < can_id < 0x780 and data == b"\x00"]


@pytest.fixture
def bus():
    return Bus()


def test_unconfigured_devices_answer_only_lss(bus):
    a = bus.devices["pressure-a"]
    assert a.node_id == UNCONFIGURED and a.nmt_state == "INITIALISING" and bus.boot_ups() == []
    bus.network.send_message(0x000, [0x01, 0])                       # NMT start all
    bus.network.send_message(0x600 + 0x7F, [0x40, 0x00, 0x10, 0, 0, 0, 0, 0])   # an SDO to any node
    for tick in range(1, 20):
        a.on_tick(tick * 1e-3)
    assert a.nmt_state == "INITIALISING" and a.counts["frames_sent"] == 0
    bus.lss.send_switch_state_global(CONFIGURATION_STATE)
    assert bus.lss.inquire_node_id() == UNCONFIGURED                 # both answer; the first is taken
    assert bus.lss.inquire_lss_address(0x5B) == PRODUCT
    assert {d.lss.state for d in bus.devices.values()} == {CONFIGURATION}


def test_fast_scan_finds_each_transducer_and_gives_it_a_node_id(bus):
    found = []
    for node_id in (21, 22):
        ok, address = bus.lss.fast_scan()
        assert ok
        found.append(address)
        bus.lss.configure_node_id(node_id)
        bus.lss.store_configuration()
        bus.lss.send_switch_state_global(WAITING_STATE)             # it boots with its node ID
    assert bus.lss.fast_scan() == (False, None)                     # no unconfigured device left
    # the lowest LSS address first: serial 0x800, then 0xA01
    assert found == [[VENDOR, PRODUCT, REVISION, 0x800], [VENDOR, PRODUCT, REVISION, 0xA01]]
    a, b = bus.devices["pressure-a"], bus.devices["pressure-b"]
    assert (b.node_id, a.node_id) == (21, 22) and bus.boot_ups() == [21, 22]
    assert a.nmt_state == b.nmt_state == "PRE-OPERATIONAL"
    assert a.integer(0x1800, 1) == 0x180 + 22 and a.integer(0x1014) == 0x80 + 22   # $NODEID COB-IDs follow
    assert (a.lss.stored, b.lss.stored) == ((22, 1000), (21, 1000))


def test_selective_switch_configures_the_one_serial_number(bus):
    _no_answer_to_an_unknown_serial(bus)
    for serial, node_id in ((0xA01, 30), (0x800, 31)):
        assert bus.lss.send_switch_state_selective(VENDOR, PRODUCT, REVISION, serial)
        assert bus.lss.inquire_lss_address(0x5D) == serial           # only that one is in configuration
        assert bus.lss.inquire_node_id() == UNCONFIGURED
        bus.lss.configure_node_id(node_id)
        bus.lss.configure_bit_timing(3)                             # 250 kbit/s
        bus.lss.store_configuration()
        bus.lss.send_switch_state_global(WAITING_STATE)
    a, b = bus.devices["pressure-a"], bus.devices["pressure-b"]
    assert (a.node_id, b.node_id) == (30, 31) and bus.boot_ups() == [30, 31]
    assert a.lss.stored == (30, 250) and a.lss.active_bit_rate_kbit == 1000   # not activated
    bus.lss.send_switch_state_selective(VENDOR, PRODUCT, REVISION, 0xA01)
    assert bus.lss.inquire_node_id() == 30


def _no_answer_to_an_unknown_serial(bus):
    """A selective switch to a serial number nobody has: no answer (LssError), both stay waiting."""
    with pytest.raises(LssError, match="No LSS response"):
        bus.lss.send_switch_state_selective(VENDOR, PRODUCT, REVISION, 0x999)
    assert {d.lss.state for d in bus.devices.values()} == {WAITING}


def test_configuration_answers_refuse_what_the_device_cannot_take(bus):
    bus.lss.send_switch_state_selective(VENDOR, PRODUCT, REVISION, 0x800)
    with pytest.raises(LssError, match="LSS Error: 1"):
        bus.lss.configure_node_id(0)                                 # node IDs are 1..127 (or 0xFF)
    with pytest.raises(LssError, match="LSS Error: 1"):
        bus.lss.configure_bit_timing(5)                             # 100 kbit/s: not in its EDS
    bus.lss.configure_bit_timing(2)
    bus.lss.activate_bit_timing(10)
    b = bus.devices["pressure-b"]
    assert b.lss.active_bit_rate_kbit == 500 and b.lss.pending_node_id == UNCONFIGURED


def test_identify_non_configured_and_remote_slave(bus):
    answers = _lss_answers(bus, lambda: bus.lss.send_identify_non_configured_remote_slave())
    assert answers == [0x50, 0x50]
    bus.lss.send_switch_state_selective(VENDOR, PRODUCT, REVISION, 0x800)
    bus.lss.configure_node_id(50)                                    # pending: no longer "non-configured"
    answers = _lss_answers(bus, lambda: bus.lss.send_identify_non_configured_remote_slave())
    assert answers == [0x50]
    answers = _lss_answers(bus, lambda: bus.lss.send_identify_remote_slave(VENDOR, PRODUCT, REVISION, REVISION,
                                                                            0x900, 0xFFFF))
    assert answers == [0x4F]                                         # serial 0xA01 only


def _lss_answers(bus, request):
    before = len(bus.frames)
    request()
    return [data[0] for can_id, data in bus.frames[before:] if can_id == 0x7E4]


def test_stored_configuration_is_what_the_next_power_on_starts_with(bus):
    a, b = bus.devices["pressure-a"], bus.devices["pressure-b"]
    bus.lss.send_switch_state_selective(VENDOR, PRODUCT, REVISION, 0xA01)
    bus.lss.configure_node_id(40)
    bus.lss.store_configuration()
    bus.lss.send_switch_state_global(WAITING_STATE)
    bus.lss.send_switch_state_selective(VENDOR, PRODUCT, REVISION, 0x800)
    bus.lss.configure_node_id(41)                                    # not stored
    bus.lss.send_switch_state_global(WAITING_STATE)
    assert (a.node_id, b.node_id) == (40, 41)
    sent = []
    for device in (a, b):                                            # switched off and on again
        device.start(1.0, sent.append)
    assert (a.node_id, b.node_id) == (40, UNCONFIGURED)
    assert [(m.arbitration_id, bytes(m.data)) for m in sent] == [(0x700 + 40, b"\x00")]


def test_a_configured_device_takes_its_new_node_id_at_reset_communication():
    valve = ValveDevice(VALVE_CYLINDER.make_plant(), 16)
    bus = Bus({"valve": valve})
    bus.lss.send_switch_state_global(CONFIGURATION_STATE)
    assert bus.lss.inquire_node_id() == 16 and bus.lss.inquire_lss_address(0x5B) == 0x408
    bus.lss.configure_node_id(12)
    bus.lss.send_switch_state_global(WAITING_STATE)
    assert valve.node_id == 16                                       # still: it was configured
    bus.network.send_message(0x000, [0x82, 16])                      # NMT reset communication
    assert valve.node_id == 12 and valve.nmt_state == "PRE-OPERATIONAL"
    assert valve.integer(0x1400, 1) & 0x7FF == 0x200 + 12
    bus.network.send_message(0x600 + 12, list(struct.pack("<BHB4x", 0x40, 0x1018, 2)))
    assert (0x580 + 12, bytes([0x43, 0x18, 0x10, 2]) + struct.pack("<L", 0x408)) in bus.frames


def test_node_ids_outside_the_range_are_refused():
    with pytest.raises(ConfigError, match="0xFF"):
        CanopenSlave(load_eds("cia404_pressure"), 0, 1e-3)
    with pytest.raises(ConfigError, match="port A or B"):
        TransducerNode(pressures, "C", 5, 1)


@pytest.mark.parametrize("name", shipped_eds())
def test_every_shipped_eds_says_its_device_speaks_lss(name):
    info = configparser.ConfigParser()
    info.read_string(eds_path(name).read_text(encoding="ascii"))
    assert info.getint("DeviceInfo", "LSS_Supported") == 1


def test_lss_in_real_time_over_a_python_can_bus():
    """The same over python-can's virtual bus, each transducer on its own wall-clock thread."""
    channel = f"hydrahil-lss-{os.getpid()}"
    devices = {serial: TransducerNode(pressures, port, UNCONFIGURED, serial)
               for port, serial in zip("AB", SERIALS.values(), strict=True)}
    network = canopen.Network()
    network.connect(interface="virtual", channel=channel, receive_own_messages=False)
    buses = [can.Bus(interface="virtual", channel=channel) for _ in devices]
    stop = threading.Event()
    threads = [threading.Thread(target=run_realtime, args=(device, bus, None, stop), kwargs={"spin_s": 0.0})
               for device, bus in zip(devices.values(), buses, strict=True)]
    for thread in threads:
        thread.start()
    network.lss.RESPONSE_TIMEOUT = 0.25                              # answers come within a tick or two
    try:
        wait_for(lambda: all(d.integer(0x9130, 1) > 0 for d in devices.values()), timeout=10.0)       # ticking: powered on
        ok, address = network.lss.fast_scan()
        assert ok and address == [VENDOR, PRODUCT, REVISION, 0x800]
        network.lss.configure_node_id(23)
        network.lss.store_configuration()
        network.lss.send_switch_state_global(WAITING_STATE)
        assert network.lss.send_switch_state_selective(VENDOR, PRODUCT, REVISION, 0xA01)
        network.lss.configure_node_id(24)
        network.lss.send_switch_state_global(WAITING_STATE)
        wait_for(lambda: all(d.nmt_state == "PRE-OPERATIONAL" for d in devices.values()), timeout=10.0)
        assert {serial: d.node_id for serial, d in devices.items()} == {0xA01: 24, 0x800: 23}
        node = network.add_node(24, load_eds("cia404_pressure", 24))
        assert node.sdo[0x1018][4].raw == 0xA01 and node.sdo[0x6131][1].raw == 0x004E0000
    finally:
        stop.set()
        for thread in threads:
            thread.join(5)
        network.disconnect()
        for bus in buses:
            bus.shutdown()


def test_every_emulated_device_can_start_unconfigured_and_get_its_node_id():
    plant, pump = VALVE_CYLINDER.make_plant(), PUMP_CYLINDER.make_plant()
    devices = {"valve": ValveDevice(plant, UNCONFIGURED), "drive": DriveDevice(PUMP_CYLINDER, pump, UNCONFIGURED),
               "encoder": EncoderNode(lambda now: None, UNCONFIGURED, 1e-3)}
    bus = Bus(devices)
    assert bus.boot_ups() == [] and {d.nmt_state for d in devices.values()} == {"INITIALISING"}
    for product, node_id in ((0x408, 16), (0x402, 32), (0x406, 17)):   # each the only one of its product
        assert bus.lss.send_switch_state_selective(0, product, 0x00010000, 1)
        bus.lss.configure_node_id(node_id)
        bus.lss.send_switch_state_global(WAITING_STATE)
    assert bus.boot_ups() == [16, 32, 17]
    for device in devices.values():
        assert device.nmt_state == "PRE-OPERATIONAL"
        assert device.integer(0x1800, 1) & 0x7FF == 0x180 + device.node_id


def test_a_short_lss_request_is_counted_and_the_next_one_answered():
    from hydrahil.devices.slave.lss import LssSlave

    replies = []
    slave = LssSlave(lambda: (1, 2, 3, 4), UNCONFIGURED, {1000}, 1000, replies.append, lambda node_id: None)
    slave.on_request(b"\x04\x01")                           # switch state global, cut short
    assert slave.counts["malformed"] == 1 and slave.state == WAITING and replies == []
    slave.on_request(bytes([0x04, 0x01, 0, 0, 0, 0, 0, 0]))  # the same, whole: configuration state
    assert slave.state == CONFIGURATION and slave.counts["requests"] == 1
