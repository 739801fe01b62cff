"""hydrahil's CiA 402 master profile (Drive402Master) on canopen's BaseNode402: one control
word per cycle toward OPERATION ENABLED, the pump-cylinder's closed loop over CANopen in
lockstep, and QUICK STOP as its fail-safe."""
from __future__ import annotations

from dataclasses import replace

import can
import canopen
import numpy as np
import pytest
from test_canopen_master import RaiseEmcy

from hydrahil.devices.canopen_master import MasterState
from hydrahil.devices.cia402_master import LAYOUT, Drive402Master, next_control_word
from hydrahil.devices.cia402_profile import DriveProfile, DriveState
from hydrahil.devices.config_exchange import DirectExchange
from hydrahil.devices.eds import load_eds
from hydrahil.errors import ConfigError
from hydrahil.lockstep_run import run_canopen, run_lockstep
from hydrahil.metrics.report import tracking_summary
from hydrahil.run_spec import LinkSpec, RunSpec
from hydrahil.runtime.lockstep import drive_nodes

SPEC = RunSpec(model="pump-cylinder", clock="virtual", duration_s=1.0, reference="step:0.05", law="pid",
               link=LinkSpec(1_000_000), device="cia402")
DRIVE = 32
S = DriveState


@pytest.mark.parametrize("state", [s for s in S if s is not S.FAULT_REACTION_ACTIVE])
def test_next_control_word_walks_the_drive_to_operation_enabled(state):
    """From every state the master leaves by command, one word per cycle (held if the
    status word has not moved yet) reaches OPERATION ENABLED."""
    p = DriveProfile()
    p.quick_stop_option = 6  # QUICK STOP ACTIVE stays: left by enable operation (transition 16)
    if state is not S.NOT_READY_TO_SWITCH_ON:
        p.step(1e-3)
    for word in {S.READY_TO_SWITCH_ON: [6], S.SWITCHED_ON: [6, 7], S.OPERATION_ENABLED: [6, 7, 15],
                 S.QUICK_STOP_ACTIVE: [6, 7, 15, 2]}.get(state, []):
        p.command(word)
    word = 0x00
    if state is S.FAULT:  # the first reset edge came during the fault reaction and was lost
        p.fault(0x8250)
        word = 0x80
        p.command(word)
        p.step(1e-3)
    assert p.state is state
    refused, seen = p.refused, []
    for _ in range(10):
        seen.append(p.state)
        word = next_control_word(p.state.value, word)
        p.command(word)
        p.step(1e-3)
        if p.state is S.OPERATION_ENABLED:
            break
    assert p.state is S.OPERATION_ENABLED, seen
    assert p.refused == refused
    assert next_control_word("OPERATION ENABLED", 0x0F) == 0x0F


@pytest.fixture(scope="module")
def canopen_run():
    return run_canopen(SPEC)


def test_the_closed_loop_over_canopen_tracks_like_the_native_one(canopen_run):
    master, drive = canopen_run.master, canopen_run.devices["drive"]
    native = tracking_summary(run_lockstep(replace(SPEC, device="native"), compiled=False).controller, horizon_s=SPEC.duration_s)
    figures = tracking_summary(master, horizon_s=SPEC.duration_s)
    assert master.state is MasterState.RUNNING and master.fault_reactions == 0
    assert abs(figures["final_error"]) < 1e-4
    assert figures["itse"] / native["itse"] == pytest.approx(1.0, abs=0.05)
    assert master.enabled_at <= 5 * master.period_s  # SOD, READY, SWITCHED ON, OPERATION ENABLED
    assert drive.profile.state is S.OPERATION_ENABLED and drive.profile.refused == 0
    assert drive.summary()["emcy"] == 0 and drive.summary()["rpdo_refused"] == 0
    layout = master.pdo_layout()
    for name, kinds in LAYOUT.items():
        for kind, pdos in kinds.items():
            for number, (objects, trans_type) in pdos.items():
                mapped = ", ".join(f"0x{i:04X}:{s:02X}" for i, s in objects)
                assert any(line.startswith(f"{name} {kind.upper()}{number} ") and line.endswith(
                    f"type {trans_type}: {mapped}") for line in layout), (name, kind, number, layout)
    assert len(layout) == 4
    # the measured position is the drive's piston, from mid-stroke
    assert master.trace["PistonPosition"][-1] == pytest.approx(drive.plant.state[0], abs=1e-5)


def test_lockstep_runs_over_the_402_drive_are_deterministic(canopen_run):
    again = run_canopen(SPEC)
    assert np.array_equal(again.master.trace.to_numpy(), canopen_run.master.trace.to_numpy())
    assert np.array_equal(again.devices["drive"].trace.to_numpy(), canopen_run.devices["drive"].trace.to_numpy())
    assert again.master.summary() == canopen_run.master.summary()


def test_the_fail_safe_is_a_quick_stop_on_the_quick_stop_ramp():
    spec = replace(SPEC, reference="sine:0.03:1:0")  # the motor at full speed at 0.4 s
    exchange = DirectExchange()
    devices = spec.canopen_devices()
    devices["encoder"].stages.append(RaiseEmcy(0.4, 0xFF42))
    taps = exchange.attach(devices)
    master = spec.canopen_master(exchange)
    frames = can.BufferedReader()
    drive_nodes({**taps, "controller": master}, spec.link.build(), 0.6, logger=frames)
    frames = list(iter(lambda: frames.get_message(0.0), None))
    drive = devices["drive"]
    assert master.state is MasterState.FAULT and master.emcy_received == 1
    (at, _), = master.reactions
    words = {(int.from_bytes(f.data[:2], "little"), int.from_bytes(f.data[2:6], "little", signed=True))
             for f in frames if f.arbitration_id == 0x200 + DRIVE and f.timestamp > at + master.period_s}
    assert words == {(0x02, 0)}  # quick stop, zero target velocity, every cycle
    t, w = drive.trace["t"], drive.trace["w_cmd"] * 60 / (2 * np.pi)  # rpm
    before = w[t <= at][-1]
    assert abs(before) > 1000.0
    stopping = w[(t > at) & (np.abs(w) > 0)]
    ramp = drive.profile.quick_stop_deceleration * drive.period_s
    assert len(stopping) >= abs(before) / ramp - 2  # ramped down, not cut
    assert np.all(np.abs(np.diff(np.abs(stopping))) <= ramp * 1.001)
    assert drive.profile.state is S.SWITCH_ON_DISABLED  # quick stop option code 2: then off
    assert w[-1] == 0.0


def test_a_plain_remote_node_is_refused():
    network = canopen.Network()
    node = network.add_node(canopen.RemoteNode(DRIVE, load_eds("cia402_drive", DRIVE)))
    with pytest.raises(ConfigError, match="drives a canopen BaseNode402"):
        Drive402Master().configure({"drive": node, "encoder": node})
