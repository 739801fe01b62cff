"""The CiA 408 valve in lockstep: the same spool and piston response as the native plant node.

A scripted CANopen master (NMT start, then RPDO1 and SYNC every millisecond) and a
scripted native controller (the drive's command frame every millisecond) send the same
command sequence; the plant behind the CiA 408 valve and behind the native PlantNode must
move alike, within the INTEGER16 resolution of the spool setpoint. For the valve-cylinder
and the EHA (spool commanded by a valve voltage).
"""
from __future__ import annotations

import struct

import can
import numpy as np
import pytest

from hydrahil.bus.link import CanLink
from hydrahil.bus.node import TickedNode
from hydrahil.devices.cia408 import build_valve_devices, spool_input
from hydrahil.drives import EHA, VALVE_CYLINDER
from hydrahil.nodes.base import Node
from hydrahil.nodes.factory import build_plant_node, load_matrix
from hydrahil.runtime.lockstep import drive_nodes

NODE_ID, PERIOD = 16, 1e-3
FULL = 16384
#: (until [s], control word, spool setpoint [increments], native command [%]); HOLD with the
#: default hold setpoint 0 is the native command 0 %.
SCRIPT = [(0.04, 0x07, 4096, 25.0), (0.08, 0x07, -2048, -12.5), (0.12, 0x03, 8192, 0.0),
          (0.16, 0x07, 6144, 37.5)]
DURATION = SCRIPT[-1][0]


def step_at(t):
    return next((row for row in SCRIPT if t < row[0] - 1e-9), SCRIPT[-1])


class ScriptedCanopenMaster(TickedNode):
    """NMT start (all nodes) at start, then RPDO1 (control word, spool setpoint) and SYNC every tick;
    keeps the valve's TPDO1 spool actual values and the encoder's positions."""

    period_s = PERIOD

    def __init__(self, encoder_id):
        self.encoder_id = encoder_id
        self.spool_actual: list[tuple[float, int]] = []
        self.positions: list[tuple[float, int]] = []
        self.emcy: list[bytes] = []

    def start(self, now, send, clock=None):
        self.send = send
        send(can.Message(arbitration_id=0x000, data=bytes([0x01, 0]), is_extended_id=False, timestamp=now))

    def on_tick(self, now):
        _, word, setpoint, _ = step_at(now)
        self.send(can.Message(arbitration_id=0x200 + NODE_ID, data=struct.pack("<Hh", word, setpoint),
                              is_extended_id=False, timestamp=now))
        self.send(can.Message(arbitration_id=0x080, data=b"", is_extended_id=False, timestamp=now))

    def on_frame(self, msg, now):
        if msg.arbitration_id == 0x180 + NODE_ID:
            self.spool_actual.append((now, struct.unpack_from("<Hh", msg.data)[1]))
        elif msg.arbitration_id == 0x180 + self.encoder_id:
            self.positions.append((now, struct.unpack_from("<I", msg.data)[0]))
        elif msg.arbitration_id == 0x080 + NODE_ID:
            self.emcy.append(bytes(msg.data))

    def stop(self, now):
        pass

    def on_send_error(self, exc):
        raise exc


class ScriptedNativeController(Node):
    """The same command sequence in the drive's command frame, every tick."""

    def __init__(self, drive, codec):
        super().__init__(codec, list(drive.command_messages), [], PERIOD)
        self.signal, self.per_percent = spool_input(drive)

    def on_frame(self, msg, now):
        pass

    def on_tick(self, now):
        self.emit(self.tx[0], {self.signal: step_at(now)[3] * self.per_percent}, now)
        self.ticks += 1


def canopen_run(drive, record=True):
    plant = drive.make_plant()
    devices = build_valve_devices(drive, plant, NODE_ID, record=record)
    master = ScriptedCanopenMaster(devices["encoder"].node_id)
    frames = []

    class Log(can.Listener):
        def on_message_received(self, msg):
            frames.append((msg.timestamp, msg.arbitration_id, bytes(msg.data)))

    drive_nodes({"master": master, **devices}, CanLink(1_000_000, seed=0), DURATION, logger=Log())
    return devices["valve"], master, frames


def native_run(drive):
    codec = load_matrix(drive)
    plant = build_plant_node(drive, codec=codec)
    drive_nodes({"controller": ScriptedNativeController(drive, codec), "plant": plant},
                 CanLink(1_000_000, seed=0), DURATION)
    return plant


def full_scale(drive):
    """(spool at 100 % [m], held command at 100 % [its SI unit]) of the drive's plant."""
    params = drive.make_params()
    if drive is EHA:
        return params.rated_opening, params.u_max
    return params.xv_max, params.xv_max


@pytest.fixture(scope="module", params=[VALVE_CYLINDER, EHA], ids=lambda d: d.name)
def runs(request):
    return request.param, canopen_run(request.param), native_run(request.param)


def test_plant_response_equals_the_native_one(runs):
    drive, (valve, master, _), native = runs
    assert valve.summary()["device_state"] == "ACTIVE"
    assert not master.emcy
    ours, theirs = valve.trace, native.trace
    assert ours.names() == theirs.names()
    assert len(ours) == len(theirs) == round(DURATION / PERIOD)
    np.testing.assert_array_equal(ours.time, theirs.time)
    spool_m, command = full_scale(drive)
    np.testing.assert_allclose(ours["xv"], theirs["xv"], rtol=0, atol=spool_m / FULL)   # one increment
    held = ours.names("input")[0]
    np.testing.assert_allclose(ours[held], theirs[held], rtol=0, atol=command / FULL)
    # the piston integrates the flow of a spool within one increment: a 1/16384 share of its travel
    travel = np.ptp(theirs["x"])
    assert travel > 5e-3
    np.testing.assert_allclose(ours["x"], theirs["x"], rtol=0, atol=travel / FULL)
    for name in ours.names("state")[1:]:
        np.testing.assert_allclose(ours[name], theirs[name], rtol=1e-6, atol=np.ptp(theirs[name]) / FULL)


def test_hold_and_active_phases_reach_the_plant(runs):
    drive, (valve, _, _), _ = runs
    t, cmd = valve.trace.time, valve.trace[valve.trace.names("input")[0]]
    command = full_scale(drive)[1]
    for until, word, setpoint, _ in SCRIPT:
        row = np.searchsorted(t, until - 2e-3)      # inside each phase
        expected = setpoint / FULL * command if word == 0x07 else 0.0
        assert cmd[row] == pytest.approx(expected, abs=1e-12)


def test_tpdo_and_encoder_values_follow_the_plant(runs):
    _, (valve, master, _), _ = runs
    trace = valve.trace
    assert len(master.spool_actual) >= round(DURATION / PERIOD) - 2
    ticks = np.round(trace.time, 9)
    spool, position = dict(zip(ticks, trace["SpoolPosition"], strict=False)), dict(zip(ticks, trace["x"], strict=False))

    def tick_of(arrival):   # a TPDO carries the values of the tick it went out at
        return np.round(np.floor(arrival / PERIOD + 1e-6) * PERIOD, 9)

    checked = [abs(value - spool[tick_of(t)] / 100.0 * FULL) for t, value in master.spool_actual
               if tick_of(t) in spool]
    assert len(checked) > 100 and max(checked) <= 0.5 + 1e-9           # INT16 rounding
    checked = [abs(value * 1e-6 - position[tick_of(t)]) for t, value in master.positions if tick_of(t) in position]
    assert len(checked) > 100 and max(checked) <= 0.5e-6 + 1e-12        # 1 um steps


def test_lockstep_runs_are_deterministic(runs):
    drive, (valve, _, frames), _ = runs
    again, _, frames_again = canopen_run(drive)
    assert frames == frames_again
    np.testing.assert_array_equal(valve.trace.to_numpy(), again.trace.to_numpy())


def test_without_record_no_trace_but_running_figures(runs):
    drive, (valve, _, _), _ = runs
    streaming, _, _ = canopen_run(drive, record=False)
    assert len(streaming.trace) == 0
    figures, recorded = streaming.summary(), valve.summary()
    assert figures["piston_max_m"] == pytest.approx(valve.trace["x"].max())
    assert figures["piston_min_m"] == pytest.approx(valve.trace["x"].min())
    assert figures["spool_peak_pct"] == pytest.approx(np.abs(valve.trace["SpoolPosition"]).max())
    assert figures["state_ticks"] == recorded["state_ticks"]
    assert figures["state_ticks"]["HOLD"] == pytest.approx(40, abs=1)
