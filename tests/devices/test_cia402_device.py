"""The CiA 402 drive as a CANopen device, driven by canopen's own 402 master (BaseNode402)
over a python-can virtual bus, the drive and its encoder in threads of the real-time loop."""
from __future__ import annotations

import itertools
import threading
import time
import uuid
from types import SimpleNamespace

import can
import canopen
import numpy as np
import pytest
from canopen.profiles.p402 import BaseNode402
from canopen.sdo import SdoAbortedError

from hydrahil.devices.cia402 import DriveDevice, build_drive_devices, encoder_position
from hydrahil.devices.cia402_profile import DriveState
from hydrahil.devices.eds import eds_path
from hydrahil.drives import get_drive
from hydrahil.plants.pump_cylinder import RPM_PER_RAD_S
from hydrahil.runtime.inprocess import run_nodes

DRIVE_ID, ENCODER_ID = 32, 33
SYNC_S = 0.01


def wait_until(condition, timeout=5.0, step=0.005):
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(step)
    return True


@pytest.fixture
def rig():
    """Drive and encoder running; a canopen master with the drive as BaseNode402, set up
    over SDO, OPERATIONAL, SYNC every 10 ms and RPDO1 sent every 10 ms."""
    channel = f"cia402-{uuid.uuid4().hex}"
    drive = get_drive("pump-cylinder")
    plant = drive.make_plant()
    devices = build_drive_devices(drive, plant, node_id=DRIVE_ID)
    network = canopen.Network()
    network.connect(interface="virtual", channel=channel, receive_own_messages=False)
    node = BaseNode402(DRIVE_ID, str(eds_path("cia402_drive")))
    for name in ("TIMEOUT_SWITCH_STATE_FINAL", "TIMEOUT_SWITCH_STATE_SINGLE", "TIMEOUT_CHECK_TPDO"):
        setattr(node, name, 5.0)  # a loaded host; no timing is judged here
    encoder = canopen.RemoteNode(ENCODER_ID, str(eds_path("cia406_encoder")))
    network.add_node(node)
    network.add_node(encoder)
    stop = threading.Event()
    runner = threading.Thread(target=run_nodes, args=(devices, None, "virtual", channel), kwargs={"stop": stop})
    runner.start()
    try:
        assert wait_until(lambda: devices["drive"].nmt_state == "PRE-OPERATIONAL")
        node.nmt.state = "PRE-OPERATIONAL"
        node.setup_402_state_machine()
        network.sync.start(SYNC_S)
        node.nmt.state = "OPERATIONAL"
        encoder.nmt.state = "OPERATIONAL"
        node.rpdo[1].start(SYNC_S)

        def halt():
            stop.set()
            runner.join()
        yield SimpleNamespace(node=node, encoder=encoder, device=devices["drive"], halt=halt)
    finally:
        halt()
        network.sync.stop()
        node.rpdo[1].stop()
        network.disconnect()


def velocity_actual(node) -> float:
    """Velocity actual value of the last TPDO1 [rpm]."""
    return node.tpdo_values[0x606C] * 0.1


def test_canopen_402_master_enables_commands_and_quick_stops(rig):
    node, encoder, device = rig.node, rig.encoder, rig.device
    assert node.sdo[0x1000].raw & 0xFFFF == 402
    assert node.op_mode == "PROFILED VELOCITY"
    node.sdo[0x6085].raw = 2000  # quick stop deceleration [rpm/s]: slow enough to watch
    node.state = "OPERATION ENABLED"
    assert node.state == "OPERATION ENABLED" and device.profile.state is DriveState.OPERATION_ENABLED

    position_before = encoder.sdo[0x6004].raw
    node.rpdo[1]["Target velocity"].phys = 600.0  # rpm
    assert wait_until(lambda: abs(velocity_actual(node) - 600.0) < 1.0)
    assert wait_until(lambda: node.statusword & 0x400)  # target reached
    assert wait_until(lambda: encoder.sdo[0x6004].raw - position_before > 1000)  # the piston moves out: 1 mm
    assert encoder.sdo[0x6004].raw * 1e-6 == pytest.approx(
        encoder_position(device.plant.state[0], device.plant.params.L / 2), abs=0.01)

    speeds = []
    node.tpdo[1].add_callback(lambda pdo: speeds.append((velocity_actual(node), node.state)))
    node.controlword = 0x02  # quick stop
    assert wait_until(lambda: node.state == "SWITCH ON DISABLED")  # quick stop option code 2
    stopping = [v for v, state in speeds if state == "QUICK STOP ACTIVE"]
    assert len([v for v in stopping if 0.0 < v < 590.0]) >= 5  # 600 rpm at 2000 rpm/s: 0.3 s of SYNCs
    assert all(b <= a for a, b in itertools.pairwise(stopping))
    assert velocity_actual(node) == 0.0
    rig.halt()
    t, rpm = device.trace["t"], device.trace["w_cmd"] * RPM_PER_RAD_S
    peak = np.flatnonzero(rpm > 599.9)[-1]
    ramp = slice(peak + 1, peak + 1 + np.flatnonzero(rpm[peak + 1:] == 0.0)[0])
    assert (rpm[ramp][0] - rpm[ramp][-1]) / (t[ramp][-1] - t[ramp][0]) == pytest.approx(2000.0, rel=0.02)


def test_forbidden_transitions_and_values_are_refused(rig):
    node, device = rig.node, rig.device
    assert wait_until(lambda: node.state == "SWITCH ON DISABLED")
    for word in (0x0F, 0x07):  # enable operation, switch on: both need READY TO SWITCH ON first
        before = device.profile.refused
        node.controlword = word
        assert wait_until(lambda word=word, before=before: device.profile.controlword == word
                          and device.profile.refused > before)
        node.check_statusword()
        assert node.state == "SWITCH ON DISABLED"
    for index, value in ((0x6060, 1), (0x605A, 3), (0x6083, 0)):  # profile position, current limit, no ramp
        with pytest.raises(SdoAbortedError) as refused:
            node.sdo[index].raw = value
        assert refused.value.code in (0x06090030, 0x06090032)
    assert node.sdo[0x6060].raw == 3 and node.sdo[0x605A].raw == 2
    node.state = "OPERATION ENABLED"  # still reachable the legal way
    assert node.state == "OPERATION ENABLED"


def test_emcy_and_fault_on_a_command_timeout(rig):
    node, device = rig.node, rig.device
    node.state = "OPERATION ENABLED"
    node.rpdo[1]["Target velocity"].phys = 300.0
    assert wait_until(lambda: velocity_actual(node) > 290.0)
    node.rpdo[1].stop()  # the master stops commanding; the deadline is 100 ms (0x1400 sub 5)
    error = node.emcy.wait(0x8250, timeout=5.0)
    assert error is not None and error.register & 0x11 == 0x11
    assert wait_until(lambda: node.state == "FAULT")
    assert node.sdo[0x603F].raw == 0x8250 and velocity_actual(node) == 0.0
    assert device.faults["command_timeout"] == 1
    node.rpdo[1].start(SYNC_S)
    node.reset_from_fault()  # fault reset, then on to OPERATION ENABLED
    assert node.state == "OPERATION ENABLED"
    assert wait_until(lambda: any(e.code == 0 for e in node.emcy.log))  # error reset EMCY
    assert node.sdo[0x1001].raw == 0


def test_device_refuses_to_move_unless_operation_enabled():
    """Lockstep-free check of the device alone: a target velocity moves nothing before
    OPERATION ENABLED, and the demand ramps with 0x6083 once there."""
    drive = get_drive("pump-cylinder")
    device = DriveDevice(drive, drive.make_plant(), period_s=1e-3)
    sent = []
    device.start(0.0, sent.append)
    device.local.set_data(0x60FF, 0, (6000).to_bytes(4, "little", signed=True))
    device.local.set_data(0x6083, 0, (100_000).to_bytes(4, "little"))  # 100 rpm per 1 ms tick
    for k in range(1, 20):
        device.on_tick(k * 1e-3)
    assert device.plant.w_cmd == 0.0 and abs(device.plant.state[0]) < 1e-5  # settling at rest only
    for word in (0x06, 0x07, 0x0F):
        device.local.set_data(0x6040, 0, word.to_bytes(2, "little"))
    device.on_tick(0.020)
    assert device.profile.demand == pytest.approx(100.0)
    for k in range(21, 30):
        device.on_tick(k * 1e-3)
    assert device.profile.demand == pytest.approx(600.0)
    assert device.trace["w_cmd"][-1] == pytest.approx(600.0 / 60 * 2 * 3.141592653589793)
    assert device.trace["PistonPosition"][-1] > 1e-4


def enabled_device(x0: float = 0.0, target_rpm: float = 0.0):
    """A drive device alone (frames into a list), OPERATION ENABLED at 2 ms, target velocity set."""
    drive = get_drive("pump-cylinder")
    device = DriveDevice(drive, drive.make_plant(x0=x0), period_s=1e-3)
    sent = []
    device.start(0.0, sent.append)
    device.on_tick(1e-3)  # initialised: SWITCH ON DISABLED
    device.local.set_data(0x60FF, 0, round(target_rpm * 10).to_bytes(4, "little", signed=True))
    for word in (0x06, 0x07, 0x0F):
        device.local.set_data(0x6040, 0, word.to_bytes(2, "little"))
    device.on_tick(2e-3)
    assert device.profile.state is DriveState.OPERATION_ENABLED
    return device, sent


def emcy_codes(sent, node_id=32):
    return [int.from_bytes(m.data[:2], "little") for m in sent if m.arbitration_id == 0x80 + node_id]


def ticks(device, start_s: float, seconds: float, dt: float = 1e-3):
    for k in range(1, round(seconds / dt) + 1):
        device.on_tick(start_s + k * dt)


def test_end_stop_gives_emcy_and_fault():
    device, sent = enabled_device(x0=0.14, target_rpm=1500.0)  # 10 mm before the extended end
    ticks(device, 2e-3, 0.5)
    assert emcy_codes(sent) == [0xFF01]
    assert device.profile.state is DriveState.FAULT and device.profile.error_code == 0xFF01
    assert device.faults["end_stop"] == 1 and device.plant.w_cmd == 0.0
    assert device.value(0x1001) & 0x81 == 0x81  # generic and manufacturer-specific error
    assert device.value(0x603F) == 0xFF01


def test_non_finite_state_gives_emcy_and_a_fault_no_reset_clears():
    device, sent = enabled_device(target_rpm=300.0)
    ticks(device, 2e-3, 0.02)
    device.plant.state[2] = float("nan")
    ticks(device, 0.022, 0.002)
    assert emcy_codes(sent) == [0x6100]
    assert device.profile.state is DriveState.FAULT and device.plant.w_cmd == 0.0
    assert device.sample(0.05) is None and "not finite" in device.fault_message
    for word in (0x00, 0x80):  # fault reset
        device.local.set_data(0x6040, 0, word.to_bytes(2, "little"))
    ticks(device, 0.024, 0.002)
    assert device.profile.state is DriveState.FAULT and emcy_codes(sent) == [0x6100]
    assert device.value(0x6041) & 0x4F == 0x08  # the status word says FAULT


def test_lost_master_heartbeat_faults_an_enabled_drive():
    device, sent = enabled_device(target_rpm=300.0)
    device.local.set_data(0x1016, 1, (1 << 16 | 50).to_bytes(4, "little"))  # watch node 1, 50 ms
    device.on_frame(can.Message(arbitration_id=0x701, data=[0x05], is_extended_id=False), 0.0015)
    ticks(device, 2e-3, 0.04)
    assert device.profile.state is DriveState.OPERATION_ENABLED  # 40 ms: still within 50 ms
    ticks(device, 0.042, 0.03)
    assert emcy_codes(sent) == [0x8130]
    assert device.profile.state in (DriveState.FAULT_REACTION_ACTIVE, DriveState.FAULT)
    assert device.profile.error_code == 0x8130 and device.faults["heartbeat_lost"] == 1
