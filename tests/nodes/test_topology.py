"""Devices as their own nodes: a split topology with drifting clocks, in lockstep and real time."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hydrahil.bus.link import CanLink
from hydrahil.errors import ConfigError
from hydrahil.metrics.report import plant_itse
from hydrahil.nodes.device_node import LoseFrames, SensorDeviceNode
from hydrahil.nodes.plant_node import PlantNode
from hydrahil.run_spec import RunSpec
from hydrahil.runtime.inprocess import run_nodes
from hydrahil.runtime.lockstep import drive_nodes

DATA = Path(__file__).resolve().parents[1] / "data"
SPLIT = str(DATA / "foreign_cylinder_split.toml")
IDS = {"valve": 2566849299 & 0x1FFFFFFF, "position": 2566848785 & 0x1FFFFFFF, "pressure": 2566849042 & 0x1FFFFFFF}


class Recorder:
    def __init__(self):
        self.frames = []
        self.data = []

    def on_message_received(self, msg):
        self.frames.append((msg.arbitration_id, msg.timestamp))
        self.data.append(bytes(msg.data))


def split_run(duration=3.0, lose=None, window="file", seed=1):
    spec = RunSpec(binding=SPLIT, clock="virtual", duration_s=duration, reference="step:0.1")
    nodes, controller = spec.device_nodes(), spec.controller_node()
    if window != "file":
        controller.pairing_window_s = window
    if lose is not None:
        nodes[lose].stages.append(LoseFrames(0.05, seed))
    recorder = Recorder()
    drive_nodes({**nodes, "controller": controller}, CanLink(1_000_000), duration, logger=recorder)
    return spec, nodes, controller, recorder


def test_split_topology_closes_the_loop_with_drifting_clocks():
    spec, nodes, controller, _ = split_run()
    assert [type(n) for n in nodes.values()] == [PlantNode, SensorDeviceNode, SensorDeviceNode]
    drifts = {d.name: d.drift_ppm for d in spec.topology.devices}
    assert drifts["position"] == 100.0 and drifts["pressure"] == -100.0
    figures = controller.tracking.figures()
    assert figures["final_error"] < 1e-3 and figures["overshoot_pct"] < 5.0
    assert nodes["valve"].plant.state[0] == pytest.approx(0.1, abs=1e-3)
    assert nodes["valve"].fail_safe_entries == 0


def test_each_device_sends_at_its_own_cycle_and_phase():
    spec, _nodes, _, recorder = split_run(duration=2.0)
    frames = np.array(recorder.frames)
    for device in spec.topology.devices:
        t = frames[frames[:, 0] == IDS[device.name], 1]
        ticks = device.phase_s + np.arange(len(t)) * 1e-3 * (1 + device.drift_ppm * 1e-6)
        # each frame arrives after its tick by its frame time, or an arbitration wait more
        late = t - ticks
        assert len(t) == pytest.approx(2.0 / 1e-3, abs=2), device.name
        assert 40e-6 < late.min() and late.max() < 0.4e-3, device.name


def test_a_sensor_samples_the_plant_at_its_own_tick():
    spec, nodes, _, recorder = split_run(duration=0.5)
    position = spec.topology.devices[1]
    frames = np.array(recorder.frames)
    chosen = frames[:, 0] == IDS["position"]
    decode = spec.codec.by_name["CYL_POS"].decode
    sampled = np.array([decode(d)["PistonPosition"] for d, c in zip(recorder.data, chosen, strict=False) if c])
    ticks = position.phase_s + np.arange(len(sampled)) * 1e-3 * (1 + position.drift_ppm * 1e-6)
    valve = nodes["valve"].trace
    # the valve's trace holds the plant at the valve's ticks; the command is held between them
    true = np.interp(ticks, valve.time, valve[valve.names("state")[0]])
    moving = np.abs(np.gradient(true)) > 1e-6
    assert moving.sum() > 50
    assert np.max(np.abs(sampled - true)[moving]) < 20e-6


def test_pairing_spread_and_the_protection_after_lost_frames():
    _, nodes, clean, _ = split_run()
    _, nodes_newest, newest, _ = split_run(lose="position", window=None)
    _, nodes_held, held, _ = split_run(lose="position")
    spread = {name: np.percentile(np.asarray(c.pairing_spread), 50) for name, c in
              (("clean", clean), ("newest", newest), ("held", held))}
    # a lost position frame pairs the next position with the pressure of the cycle before
    assert spread["newest"] > spread["clean"] + 100e-6
    assert newest.stale_pairings > 0
    # the window holds the step until a consistent set came: the spread stays the clean one,
    # and a step is not lost with the frame: it runs when the set's last message came
    assert spread["held"] == pytest.approx(spread["clean"], abs=5e-6)
    assert held.pairings_held > 0 and held.steps_with_missed_frames > 0
    assert held.steps > newest.steps + 30
    itse = {name: plant_itse(n["valve"], c) for name, n, c in
            (("clean", nodes, clean), ("newest", nodes_newest, newest), ("held", nodes_held, held))}
    cost_newest, cost_held = itse["newest"] - itse["clean"], itse["held"] - itse["clean"]
    assert cost_newest > 0.05 * itse["clean"]
    assert abs(cost_held) < 0.2 * cost_newest


def test_without_a_topology_the_plant_is_one_node():
    spec = RunSpec(clock="virtual", duration_s=1.0)
    assert list(spec.device_nodes()) == ["plant"] and spec.pairing_window_s() is None


@pytest.mark.parametrize("text, message", [
    ("[[device]]\nname = 'a'\nrole = 'sensor'\nmessages = ['CYL_POS', 'CYL_PRESS', 'VALVE_FB']\n",
     "exactly one device of role valve"),
    ("[[device]]\nname = 'v'\nrole = 'valve'\nmessages = ['VALVE_FB']\n"
     "[[device]]\nname = 'p'\nmessages = ['CYL_POS']\n", "CYL_PRESS is sent by no device"),
    ("[[device]]\nname = 'v'\nrole = 'valve'\nmessages = ['VALVE_FB', 'CYL_POS', 'CYL_PRESS']\n"
     "drift_ppm = 1e6\n", "drift_ppm must be a number"),
])
def test_a_bad_topology_is_one_error(tmp_path, text, message):
    base = (DATA / "foreign_cylinder.toml").read_text()
    path = tmp_path / "split.toml"
    path.write_text(base.replace('dbc = "foreign_cylinder.dbc"', f'dbc = "{DATA / "foreign_cylinder.dbc"}"') + text)
    with pytest.raises(ConfigError, match=message):
        RunSpec(binding=str(path), clock="virtual", duration_s=1.0)


def test_split_topology_in_real_time_on_the_inprocess_bus():
    spec = RunSpec(binding=SPLIT, duration_s=1.0, reference="step:0.1")
    nodes, controller = spec.device_nodes(), spec.controller_node()
    stats = run_nodes({**nodes, "controller": controller}, 1.0)
    assert set(stats) == {"valve", "position", "pressure", "controller"}
    assert all(node.frames_sent > 100 for node in nodes.values())
    assert controller.steps > 100 and len(controller.pairing_spread) == controller.steps
    assert abs(nodes["valve"].plant.state[0] - 0.1) < 0.02



class SilentAfter:
    """A stage that stops a node's frames after ``t`` [s]."""

    def __init__(self, t):
        self.t = t

    def wrap_send(self, send):
        return lambda msg: None if msg.timestamp > self.t else send(msg)

    def before_tick(self, node, now):
        pass


def test_the_valve_fails_safe_on_its_timeout_and_the_sensors_keep_sending():
    spec = RunSpec(binding=SPLIT, clock="virtual", duration_s=1.0, reference="step:0.1")
    nodes, controller = spec.device_nodes(), spec.controller_node()
    controller.stages.append(SilentAfter(0.5))
    recorder = Recorder()
    drive_nodes({**nodes, "controller": controller}, CanLink(1_000_000), 1.0, logger=recorder)
    valve = nodes["valve"]
    assert valve.fail_safe_entries == 1 and valve.state.name == "FAIL_SAFE"
    frames = np.array(recorder.frames)
    late = frames[frames[:, 1] > 0.6]
    for name in ("position", "pressure", "valve"):
        assert np.sum(late[:, 0] == IDS[name]) == pytest.approx(400, abs=2), name


def test_hydrahil_plant_runs_every_device_node(capsys):
    from hydrahil.cli import main
    assert main(["plant", "--interface", "virtual", "--channel", "topology-cli", "--binding", SPLIT,
                 "--duration", "0.3", "--json"]) == 0
    import json
    summary = json.loads(capsys.readouterr().out)
    assert set(summary["devices"]) == {"valve", "position", "pressure"}
    assert all(d["frames_sent"] > 100 for d in summary["devices"].values())
    assert summary["devices"]["position"]["phase_us"] == pytest.approx(300)


def test_extrapolate_carries_a_reading_older_than_the_window_to_the_step():
    import can
    spec = RunSpec(binding=SPLIT, clock="virtual", duration_s=1.0, reference="step:0.1")
    controller = spec.controller_node()
    controller.pairing = "extrapolate"
    controller.start(0.0, lambda msg: None)
    seen = []
    step = controller.law.step
    controller.law.step = lambda signals, r: seen.append(dict(signals)) or step(signals, r)
    codec = spec.codec.by_name

    def frame(name, values, t):
        c = codec[name]
        msg = can.Message(arbitration_id=c.frame_id, is_extended_id=c.is_extended_id, data=c.encode(values))
        controller.on_frame(msg, t)

    for k, pressure in enumerate((10.0, 20.0)):  # two full cycles: pressure, spool, position
        frame("CYL_PRESS", {"PressureA": pressure, "PressureB": 5.0}, k * 1e-3)
        frame("VALVE_FB", {"SpoolPosition": 0.0}, k * 1e-3 + 50e-6)
        frame("CYL_POS", {"PistonPosition": 0.01, "PistonVelocity": 0.0}, k * 1e-3 + 100e-6)
    # the third cycle's pressure frame is lost: the step runs at the position frame
    frame("VALVE_FB", {"SpoolPosition": 0.0}, 2.05e-3)
    frame("CYL_POS", {"PistonPosition": 0.01, "PistonVelocity": 0.0}, 2.1e-3)
    assert len(seen) == 3 and controller.steps_with_missed_frames == 1
    assert seen[1]["PressureA"] == pytest.approx(20.0)
    assert seen[2]["PressureA"] == pytest.approx(31.0, abs=0.1)  # 20 bar at 1 ms, 10 bar/ms, to 2.1 ms
    assert controller.pairings_extrapolated == 1


def test_cia404_transducers_of_a_topology_run_beside_the_dbc_devices(tmp_path):
    """A mixed bus: the foreign DBC's devices and two CiA 404 transducers on the same plant."""
    from hydrahil.metrics.report import tracking_summary

    text = Path(SPLIT).read_text().replace('dbc = "foreign_cylinder.dbc"', f'dbc = "{DATA / "foreign_cylinder.dbc"}"')
    text += "".join(f'\n[[device]]\nname = "pressure-{port.lower()}"\nkind = "cia404"\nport = "{port}"\n'
                    f"node_id = {node_id}\n" for port, node_id in (("A", 21), ("B", 22)))
    binding = tmp_path / "mixed.toml"
    binding.write_text(text)
    spec = RunSpec(binding=str(binding), clock="virtual", duration_s=1.0, reference="step:0.1")
    nodes, controller = spec.device_nodes(), spec.controller_node()
    assert list(nodes) == ["valve", "position", "pressure", "pressure-a", "pressure-b"]
    recorder = Recorder()
    drive_nodes({**nodes, "controller": controller}, CanLink(1_000_000), 1.0, logger=recorder)
    boot_ups = [can_id for (can_id, _), data in zip(recorder.frames, recorder.data, strict=True)
                if can_id in (0x715, 0x716) and data == b"\x00"]
    assert sorted(boot_ups) == [0x715, 0x716]                                   # each booted once
    plant = nodes["valve"].plant.sensors()
    for name, port in (("pressure-a", "A"), ("pressure-b", "B")):               # 0.01 bar per increment
        assert nodes[name].integer(0x9130, 1) * 0.01 == pytest.approx(plant[f"Pressure{port}"], abs=0.5)
    assert abs(tracking_summary(controller, 1.0)["final_error"]) < 2e-3       # the DBC loop is undisturbed
