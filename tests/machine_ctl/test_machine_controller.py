"""The machine controller against ISO 11783-7 valve sections (their default lagged flow),
two joysticks and a test-only position source, in lockstep on a 250 kbit/s link."""
import math

import numpy as np
import pytest

from hydrahil.bus import j1939_diagnostics as dm
from hydrahil.bus.j1939 import ClaimState, J1939Id, Name
from hydrahil.bus.j1939_ecu import J1939Ecu
from hydrahil.bus.link import CanLink
from hydrahil.devices import aux_valve as av
from hydrahil.devices import joystick as js
from hydrahil.errors import ConfigError
from hydrahil.machine import controller as mc
from hydrahil.machine import controller_laws as laws
from hydrahil.machine.controller_reference import MachineReference
from hydrahil.plants.machine.presets import excavator
from hydrahil.runtime.lockstep import drive_nodes

PARAMS = excavator()
NAMES = PARAMS.names   # boom, arm, bucket, swing: sections 0..3


class PositionSource(J1939Ecu):
    """POSnn every 10 ms: each function's position integrated from its section's flow; PUMPS every 20 ms."""

    def __init__(self, valves, silent=(), flow_limited=()):
        super().__init__(Name(identity_number=0x8000), 0x80, 0.01, label="positions")
        self.listens = frozenset()
        self.valves, self.silent, self.flow_limited = valves, silent, flow_limited
        messages = av.matrix_messages()
        self.position_layout, self.pump_layout = av.RawLayout(messages["POS00"]), av.RawLayout(messages["PUMPS"])
        self.positions = {name: 0.5 for name in NAMES}
        self.k = 0

    def device_tick(self, now):
        self.k += 1
        for n, name in enumerate(NAMES):
            rate = self.valves[n].reading.extend_flow_percent * laws.rate_per_percent(PARAMS, name)
            self.positions[name] += rate * self.period_s
            if any(start <= now < end for start, end in self.silent):
                continue
            p = self.position_layout
            data = p.pack({"Position": p.raw("Position", self.positions[name]),
                           "Velocity": p.raw("Velocity", rate), "SensorStatus": 0})
            self.send_pg(mc.PGN_POSITION + n, data, now, priority=3)
        if self.k % 2 == 1:
            u = self.pump_layout
            limited = any(start <= now < end for start, end in self.flow_limited)
            self.send_pg(mc.PGN_PUMP_STATUS, u.pack({"PumpPressure": 0, "LSPressure": 0, "PumpFlow": 0,
                                                     "Displacement": 0, "FlowLimited": int(limited),
                                                     "PressureLimited": 0}), now, priority=3)


def _joystick(side, points, errors=()):
    times = tuple(p[0] for p in points)
    profile = js.OperatorProfile(times, tuple(p[1] for p in points), tuple(p[2] for p in points),
                                 tuple(js.AxisFault(*e) for e in errors))
    return js.JoystickNode(profile, address=mc.JOYSTICK_ADDRESSES[side])


def _run(nodes, duration):
    frames = []

    class Recorder:
        def on_message_received(self, msg):
            frames.append(msg)

    drive_nodes(nodes, CanLink(250_000), duration, logger=Recorder())
    return frames


def _commands(frames, section):
    out = []
    for f in frames:
        i = J1939Id.parse(f.arbitration_id)
        if i.pgn == av.PGN_COMMAND + section and i.source == mc.ADDRESS:
            out.append((f.timestamp, f.data[0] * 0.4, f.data[2] & 0x0F))
    return out


def test_deadband_and_common_scale():
    assert laws.deadband(4.9) == 0.0 and laws.deadband(-100.0) == -100.0
    assert laws.deadband(52.5) == pytest.approx(50.0)
    flows = {"a": (100.0, 50.0), "b": (100.0, 100.0)}
    assert laws.common_scale({"a": 50.0, "b": -40.0}, flows, 200.0) == 1.0
    assert laws.common_scale({"a": 150.0, "b": 30.0}, flows, 1000.0) == pytest.approx(100.0 / 150.0)
    assert laws.common_scale({"a": 100.0, "b": -100.0}, flows, 100.0) == pytest.approx(0.5)   # 200 l/min asked
    assert laws.wrapped(math.pi + 0.1) == pytest.approx(-math.pi + 0.1)
    assert laws.joystick_pattern(NAMES) == laws.ISO_EXCAVATOR


def test_operator_mode_maps_the_iso_pattern_with_deadband_and_repeats_every_100_ms():
    valves = [av.AuxValveNode(n) for n in range(4)]
    left = _joystick("left", [(0.0, -60.0, 50.0), (2.0, -60.0, 50.0)])    # swing retract, arm extend
    right = _joystick("right", [(0.0, 3.0, 80.0), (1.0, 3.0, 80.0), (1.2, 3.0, 0.0)])   # boom up, then neutral
    controller = mc.MachineController(PARAMS)
    frames = _run({"controller": controller, "left": left, "right": right,
                   **{f"valve{n}": v for n, v in enumerate(valves)}}, 2.0)
    assert valves[1].signed_command_percent == pytest.approx(47.2)            # (50 - 5) / 95, 0.4 %/bit
    assert valves[3].signed_command_percent == pytest.approx(-58.0)          # (60 - 5) / 95 -> 57.9 -> 145 bits
    assert valves[2].state == av.BLOCK and valves[2].commands >= 1           # 3 % is inside the deadband
    assert valves[0].state == av.BLOCK                                        # boom back to neutral
    arm = _commands(frames, 1)
    gaps = np.diff([t for t, _, _ in arm if t > 0.5])
    assert gaps.min() > 0.095 and gaps.max() < 0.125                          # 100 ms repetition while active
    boom = _commands(frames, 0)
    blocks = [t for t, _, state in boom if state == av.BLOCK]
    assert blocks and 1.1 < blocks[-1] < 1.25 and len([t for t in blocks if t > 1.1]) == 1   # block once, on change
    assert all(v.timeouts == 0 for v in valves) and controller.claim.state == ClaimState.CLAIMED


def test_an_axis_in_error_blocks_its_section_only_and_a_silent_joystick_blocks_all_of_its():
    valves = [av.AuxValveNode(n) for n in range(4)]
    left = _joystick("left", [(0.0, 40.0, 40.0), (3.0, 40.0, 40.0)], errors=[("y", 0.8, 1.2, "error")])
    controller = mc.MachineController(PARAMS)
    _run({"controller": controller, "left": left, **{f"valve{n}": v for n, v in enumerate(valves)}}, 1.0)
    assert valves[1].state == av.BLOCK and valves[3].state == av.EXTEND       # arm (left y) blocked, swing on
    assert controller.counts["axis_faults"] == 1
    assert any("axis y in error" in e for e in controller.summary()["events"])


def test_dm1_blocks_the_function_until_clear_and_a_timeout_is_unlatched_by_block():
    valves = [av.AuxValveNode(n) for n in range(4)]
    left = _joystick("left", [(0.0, 0.0, 60.0), (5.0, 0.0, 60.0)])           # arm 60 %
    right = _joystick("right", [(0.0, 0.0, 60.0), (5.0, 0.0, 60.0)])         # boom 60 %
    controller = mc.MachineController(PARAMS)
    original = controller.send_pg
    observed = {}

    def send_pg(pgn, data, now, *args, **kwargs):                            # lose the arm's commands 1.0-1.5 s
        if pgn == av.PGN_COMMAND + 1 and 1.0 <= now < 1.5:
            return True
        return original(pgn, data, now, *args, **kwargs)

    def tick(now, inner=valves[0].device_tick):
        if 2.0 <= now < 2.01:
            valves[0].inject("leakage")
        if 3.0 <= now < 3.01:
            valves[0].inject("leakage", active=False)
        if 2.5 <= now < 2.51:
            observed["boom during"] = valves[0].state
        inner(now)

    controller.send_pg = send_pg
    valves[0].device_tick = tick
    _run({"controller": controller, "left": left, "right": right,
          **{f"valve{n}": v for n, v in enumerate(valves)}}, 4.0)
    assert valves[1].timeouts == 1 and not valves[1].latched and valves[1].state == av.EXTEND
    assert controller.counts["timeouts_seen"] == 1 and controller.counts["timeouts_unlatched"] == 1
    assert observed["boom during"] == av.BLOCK and valves[0].state == av.EXTEND
    assert controller.counts["dtc_blocks"] == 1 and controller.counts["dtc_releases"] == 1
    events = controller.summary()["events"]
    leak = dm.fault_dtc("leakage", 0)
    assert any(f"SPN {leak[0]} FMI {leak[1]} active" in e for e in events)


def _ramp_reference(rate=0.05, duration=4.0):
    t = np.linspace(0.0, duration, 401)
    positions = {name: 0.5 + rate * t for name in NAMES}
    feedforward = {name: np.full_like(t, rate / laws.rate_per_percent(PARAMS, name)) for name in NAMES}
    return MachineReference(t, positions, feedforward)


def test_closed_loop_follows_the_reference_and_a_silent_sensor_blocks_its_function():
    valves = [av.AuxValveNode(n) for n in range(4)]
    source = PositionSource(valves, silent=[(1.5, 2.0)])
    controller = mc.MachineController(PARAMS, "closed-loop", _ramp_reference(), period_s=0.02)
    _run({"controller": controller, "positions": source, **{f"valve{n}": v for n, v in enumerate(valves)}}, 4.0)
    t = np.array(controller.record["t"]) + controller.start_time   # bus time [s]
    error = np.array(controller.record["arm_reference"]) - np.array(controller.record["arm_position"])
    settled = (t > 0.8) & (t < 1.5)
    assert np.abs(error[settled]).max() < 0.005                               # 5 mm on a 50 mm/s ramp
    assert controller.counts["stale_blocks"] == 4 and controller.counts["sensor_recoveries"] == 4
    blocked = [c for tt, c in zip(t, controller.record["arm_command"], strict=True) if 1.65 < tt < 1.95]
    assert blocked and all(c == 0.0 for c in blocked)
    assert np.abs(error[t > 3.7]).max() < 0.005                              # caught up after the gap


@pytest.mark.parametrize("limited", [True, False])
def test_flow_limit_holds_the_integrators(limited):
    valves = [av.AuxValveNode(n) for n in range(4)]
    source = PositionSource(valves, flow_limited=[(0.0, 10.0)] if limited else [])
    controller = mc.MachineController(PARAMS, "closed-loop", _ramp_reference(), period_s=0.02)
    _run({"controller": controller, "positions": source, **{f"valve{n}": v for n, v in enumerate(valves)}}, 1.0)
    if limited:
        assert all(law.integral == 0.0 for law in controller.law.laws.values())
        assert controller.counts["held_integrator_ticks"] >= 35      # every tick after the first PUMPS
    else:
        assert all(law.integral > 0.0 for law in controller.law.laws.values())
        assert controller.counts["held_integrator_ticks"] == 0


def test_bad_controller_arguments_are_config_errors():
    with pytest.raises(ConfigError, match="mode"):
        mc.MachineController(PARAMS, "autopilot")
    with pytest.raises(ConfigError, match="reference"):
        mc.MachineController(PARAMS, "closed-loop")
