"""The machine plant: compiled and Python paths alike, its stiffness bound, refused parameters
and commands, the digging-cycle figure."""
import math

import numpy as np
import pytest
from pngcheck import assert_drawn_png

from hydrahil.errors import ConfigError
from hydrahil.plants.integrators import jacobian
from hydrahil.plants.machine import layout as L
from hydrahil.plants.machine.model import evaluated, spectral_radius
from hydrahil.plants.machine.parameters import FunctionParams, MachineParams
from hydrahil.plants.machine.plant import MachinePlant
from hydrahil.plants.machine.plot import main
from hydrahil.plants.machine.presets import excavator, preset, tractor

START = {"excavator": {"boom": 0.6, "arm": 0.5, "bucket": 0.4}, "tractor": {"lift": 0.2, "tilt": 0.2, "top_link": 0.1}}


def profile(k, n):
    """A moving command per section [%]: phase-shifted square and sine waves."""
    return [100.0 * (math.sin(k / 40.0 + i) if i % 2 else (1.0 if (k // (90 + 20 * i)) % 2 == 0 else -1.0))
            for i in range(n)]


def trajectory(name, steps=150):
    plant = MachinePlant(preset(name), START[name])
    rows = []
    for k in range(steps):
        plant.apply_command(dict(zip(plant.signals, profile(k, len(plant.signals)), strict=True)))
        plant.advance(1e-3)
        rows.append((*plant.state, plant.substeps_used, plant.end_stop))
    return rows


@pytest.mark.parametrize("name", ["excavator", "tractor"])
def test_compiled_and_python_paths_give_identical_states(kernel_path, name):
    kernel_path(False)
    python = trajectory(name)
    kernel_path(True)
    compiled = trajectory(name)
    assert compiled == python   # bit for bit, substep counts and end-stop flags too


@pytest.mark.parametrize("name", ["excavator", "tractor"])
def test_spectral_bound_covers_the_jacobian_along_a_run(name):
    params = preset(name)
    plant = MachinePlant(params, START[name])
    scale = np.ones(len(plant.state))
    scale[L.PUMP_PRESSURE] = 1e5
    for i in range(len(params.functions)):
        scale[L.PUMP_STATES + i * L.FUNCTION_STATES + L.PRESSURE_A:][:2] = 1e5

    def rates(t, x, u, p):
        return evaluated(np.array(x), u, p.values)[0]

    worst = 0.0
    for k in range(600):
        plant.apply_command(dict(zip(plant.signals, profile(k, len(plant.signals)), strict=True)))
        plant.advance(1e-3)
        if k % 20 == 0:
            state = np.array(plant.state)
            radius = np.max(np.abs(np.linalg.eigvals(jacobian(rates, state, plant.commands, params, scale))))
            flows = evaluated(state, plant.commands, params.values)[1]
            bound = spectral_radius(state, plant.commands, params.values, flows)
            assert radius <= bound, (k, radius, bound)
            worst = max(worst, radius / bound)
    print(f"{name}: largest |eig| / bound = {worst:.3f}")


def test_bad_parameters_and_commands_are_refused():
    with pytest.raises(ConfigError, match="boom: parameter area_a"):
        FunctionParams("boom", area_a=-1.0)
    with pytest.raises(ConfigError, match="compensation"):
        FunctionParams("boom", compensation="middle")
    with pytest.raises(ConfigError, match="one displacement"):
        FunctionParams("fan", kind="motor", area_a=1e-6, area_b=2e-6)
    with pytest.raises(ConfigError, match="need a linkage"):
        MachineParams(functions=(FunctionParams("boom", joint="boom"),))
    with pytest.raises(ConfigError, match="must differ"):
        MachineParams(functions=(FunctionParams("a"), FunctionParams("a")))
    with pytest.raises(ConfigError, match="outside the stroke"):
        MachinePlant(excavator(), {"bucket": 2.0})
    with pytest.raises(ConfigError, match="no function"):
        MachinePlant(tractor(), {"boom": 0.1})
    with pytest.raises(ConfigError, match="no machine preset"):
        preset("crane")
    plant = MachinePlant(tractor(), START["tractor"])
    plant.apply_command({"LiftCommand": 250.0, "TiltCommand": float("nan"), "TopLinkCommand": -30.0})
    assert list(plant.commands) == [1.0, 0.0, -0.3, 0.0]
    assert plant.guard.saturated["LiftCommand"] == 1 and plant.guard.rejected["TiltCommand"] == 1
    plant.fail_safe()
    assert not plant.commands.any()


def test_section_status_reports_command_flow_and_pressures():
    plant = MachinePlant(tractor(), START["tractor"])
    plant.set_section("tilt", -50.0)
    for _ in range(300):
        plant.advance(1e-3)
    status = plant.section_status("tilt")
    sensors = plant.sensors()
    assert status.command == -50.0
    assert status.estimated_flow == pytest.approx(-50.0, abs=0.1)
    assert status.flow == pytest.approx(-0.5 * plant.params.function("tilt").flow_b, rel=1e-3)   # out of A: negative
    assert sensors["TiltFlow"] == pytest.approx(status.flow * 6e4)
    assert sensors["TiltPressureB"] == pytest.approx(status.pressure_b * 1e-5)
    assert sensors["TiltVelocity"] < 0.0


def test_the_digging_cycle_figure(tmp_path, capsys):
    path = tmp_path / "cycle.png"
    assert main([str(path)]) == 0
    assert_drawn_png(path, min_bytes=50_000, min_side_px=800)
    assert main([str(tmp_path / "missing" / "cycle.png")]) == 1
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "Traceback" not in err


def test_the_plant_engine_runs_the_machine():
    from hydrahil.nodes.plant_engine import PlantEngine

    plant = MachinePlant(excavator(), START["excavator"])
    engine = PlantEngine(plant, {"BoomPosition": "m", "PumpPressure": "bar"})
    engine.start(0.0)
    plant.apply_command({"BoomCommand": 50.0})   # one section's message: the others keep theirs
    for k in range(1, 201):
        engine.advance_to(k * 1e-3)
        engine.record(k * 1e-3, tuple(plant.sensors().values()))
    signals = engine.sample(0.2)
    trace = engine.trace.to_numpy()
    assert len(trace) == 200 and not engine.diverged
    assert signals["BoomPosition"] > START["excavator"]["boom"] and signals["PumpPressure"] > 100.0
    assert trace[-1, 1 + plant.state_names.index("boom_x")] == signals["BoomPosition"]


def test_flows_and_section_statuses_follow_state_and_commands():
    """The flow array advance leaves is what evaluating the state gives, and it is evaluated anew once
    the state or an ideal spool's command changes; every section's status at once equals each alone."""
    params = preset("tractor")
    params = params.with_overrides(functions=tuple(f.with_overrides(spool_lag=0.0) for f in params.functions))
    plant = MachinePlant(params, START["tractor"])
    plant.apply_command({"TiltCommand": 60.0, "FanCommand": 80.0})
    for _ in range(20):
        plant.advance(1e-3)

    def fresh():
        return evaluated(plant.state, plant.commands, params.values)[1]

    assert np.array_equal(plant.flows(), fresh())
    plant.set_section("top_link", -50.0)   # an ideal spool follows its command at once
    assert np.array_equal(plant.flows(), fresh())
    plant.state = [*plant.state[:-2], plant.state[-2] + 5e5, plant.state[-1]]   # the fan's port B
    assert np.array_equal(plant.flows(), fresh())
    statuses = plant.section_statuses()
    assert list(statuses) == list(params.names)
    assert statuses == {name: plant.section_status(name) for name in params.names}
    assert statuses["top_link"].command == -50.0 and statuses["top_link"].flow < 0.0


def test_a_section_status_shows_a_new_command_at_once_and_sensors_follow_a_set_state():
    plant = MachinePlant(tractor(), START["tractor"])
    plant.set_section("lift", 40.0)
    plant.advance(1e-3)
    assert plant.section_status("lift").command == 40.0
    plant.set_section("lift", -20.0)   # a lagged spool: the flows stay, the command shown changes
    assert plant.section_status("lift").command == -20.0 and plant.section_statuses()["lift"].command == -20.0
    moved = list(plant.state)
    moved[L.PUMP_STATES + L.POSITION] += 0.01
    plant.state = moved
    assert plant.sensors()["LiftPosition"] == moved[L.PUMP_STATES + L.POSITION]
