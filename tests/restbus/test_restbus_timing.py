"""A rest bus sends what the DBC's attributes say, when they say it (lockstep: exactly).

The test DBC (``data/rest_bus.dbc``) has a cyclic 20 ms message, one of 50 ms starting
30 ms late (``GenMsgStartDelayTime``), an on-change message with a 40 ms
``GenMsgDelayTime``, a cyclic-if-active 10 ms message, and the ECU's own messages, which
the rest bus never sends.
"""
from __future__ import annotations

import cantools
import numpy as np
import pytest
from restbus_harness import DBC, Recorder, decoded, lockstep_frames, rest_bus

from hydrahil.bus.link import CanLink
from hydrahil.restbus.node import RestBusGroup
from hydrahil.runtime.lockstep import drive_nodes

DURATION_S = 1.0


def _times(frames):
    return np.array([t for t, _, _ in frames])


def test_a_node_per_sender_and_none_for_the_ecu():
    bus = rest_bus()
    assert {name: sorted(m.name for m in node.messages) for name, node in bus.nodes.items()} == {
        "ENGINE": ["BrakeE2E", "EngineData", "EngineLoad", "Gearbox"],
        "DISPLAY": ["DisplayHeartbeat", "DisplayLight", "DisplayRequest"]}
    assert bus.describe() == "rest bus from rest_bus.dbc: 2 nodes, 7 messages (ENGINE 4, DISPLAY 3)"


def test_cycle_times_and_start_delay_exact_in_lockstep():
    frames = lockstep_frames(rest_bus(), DURATION_S)
    assert np.allclose(_times(frames["EngineData"]), np.arange(0, DURATION_S + 1e-9, 0.020), atol=1e-12)
    assert np.allclose(_times(frames["EngineLoad"]), np.arange(0.030, DURATION_S + 1e-9, 0.050), atol=1e-12)
    assert np.allclose(_times(frames["DisplayHeartbeat"]), np.arange(0, DURATION_S + 1e-9, 0.100), atol=1e-12)
    assert "EcuCommand" not in frames and "EcuStatus" not in frames


def test_start_values_on_the_wire_are_gen_sig_start_value_scaled():
    frames = lockstep_frames(rest_bus(), 0.1)
    database = cantools.database.load_file(str(DBC))
    expected = {("EngineData", "EngineSpeed"): 6400, ("EngineData", "CoolantTemp"): 130,
                ("EngineLoad", "Load"): 50, ("BrakeE2E", "BrakePressure"): 1234,
                ("DisplayHeartbeat", "HeartbeatState"): 7}
    for (message, signal), raw in expected.items():
        dbc_signal = database.get_message_by_name(message).get_signal_by_name(signal)
        assert frames[message][0][1][signal] == pytest.approx(raw * dbc_signal.scale + dbc_signal.offset)
    assert frames["EngineData"][0][1]["EngineSpeed"] == 800.0 and frames["EngineData"][0][1]["CoolantTemp"] == 90


def test_constants_override_start_values():
    table = {"constants": {"EngineData.EngineSpeed": 1500, "EngineLoad.Load": 80}}
    frames = lockstep_frames(rest_bus(table), 0.1)
    assert {v["EngineSpeed"] for _, v, _ in frames["EngineData"]} == {1500.0}
    assert {v["Load"] for _, v, _ in frames["EngineLoad"]} == {80.0}


def test_on_change_sends_only_on_change_and_keeps_its_delay_time():
    frames = lockstep_frames(rest_bus(), DURATION_S)
    assert [(t, v["Request"]) for t, v, _ in frames["DisplayRequest"]] == [(0.0, 0)]   # its start value, once
    table = {"messages": {"DisplayRequest": {"hook": "rest_hooks.py:request_steps"}}}
    frames = lockstep_frames(rest_bus(table), DURATION_S)
    sent = [(round(t, 9), v["Request"]) for t, v, _ in frames["DisplayRequest"]]
    # 1 at 0.50 s; 2 from 0.52 s, held back until 40 ms (GenMsgDelayTime) after the last frame
    assert sent == [(0.0, 0), (0.5, 1), (0.54, 2)]


def test_cyclic_if_active_only_while_a_signal_is_active():
    frames = lockstep_frames(rest_bus(), DURATION_S)
    assert "DisplayLight" not in frames     # Light at its inactive value 0
    frames = lockstep_frames(rest_bus({"constants": {"DisplayLight.Light": 1}}), DURATION_S)
    assert np.allclose(_times(frames["DisplayLight"]), np.arange(0, DURATION_S + 1e-9, 0.010), atol=1e-12)


def test_hook_values_go_out_each_cycle():
    frames = lockstep_frames(rest_bus({"messages": {"EngineData": {"hook": "rest_hooks.py:speed_ramp"}}}), 0.2)
    speeds = [v["EngineSpeed"] for _, v, _ in frames["EngineData"]]
    assert speeds == pytest.approx([800 + 1000 * t for t in np.arange(0, 0.2 + 1e-9, 0.02)], abs=0.125)


def test_overrides_of_cycle_and_send_type_and_leaving_out():
    table = {"messages": {"EngineData": {"cycle_ms": 40}, "DisplayRequest": {"send_type": "cyclic", "cycle_ms": 30},
                          "Gearbox": {"leave_out": True}}, "leave_out": ["DISPLAY"]}
    bus = rest_bus(table)
    assert list(bus.nodes) == ["ENGINE"]
    frames = lockstep_frames(bus, DURATION_S)
    assert np.allclose(_times(frames["EngineData"]), np.arange(0, DURATION_S + 1e-9, 0.040), atol=1e-12)
    assert "Gearbox" not in frames
    only = rest_bus({"nodes": ["DISPLAY"], "messages": {"DisplayRequest": {"send_type": "cyclic", "cycle_ms": 30}}})
    frames = lockstep_frames(only, DURATION_S)
    assert np.allclose(_times(frames["DisplayRequest"]), np.arange(0, DURATION_S + 1e-9, 0.030), atol=1e-12)


def test_one_group_sends_what_the_nodes_send_one_by_one():
    separate = lockstep_frames(rest_bus(), DURATION_S)
    bus = rest_bus()
    recorder = Recorder()
    drive_nodes({"rest-bus": RestBusGroup(bus.nodes)}, CanLink(None), DURATION_S, logger=recorder)
    grouped = decoded(recorder.frames)
    assert {name: [(t, d) for t, _, d in frames] for name, frames in grouped.items()} == \
           {name: [(t, d) for t, _, d in frames] for name, frames in separate.items()}


def test_ticks_the_driver_skips_delay_one_frame_not_the_cycle():
    node = rest_bus({"nodes": ["ENGINE"]}).nodes["ENGINE"]
    sent = []
    node.start(0.0, lambda msg: sent.append((round(msg.timestamp, 9), msg.arbitration_id)))
    for now in (0.0, 0.01, 0.02, 0.097, 0.1, 0.11, 0.12):   # 0.03 .. 0.09 skipped, 0.097 a late tick
        node.on_tick(round(now / node.period_s) * node.period_s if now != 0.097 else now)
    engine_data = [t for t, frame_id in sent if frame_id == 256]
    assert engine_data == [0.0, 0.02, 0.097, 0.12]      # one frame for the skipped 0.04..0.08, then on cycle
