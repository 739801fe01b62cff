"""The C cylinder FMU closed over CAN with the valve-cylinder's default law, in lockstep.

The robust PI law runs on the controller node as against the native plant; the FMU plant
sends the foreign axis's sensor frames (mm, mm/s, kPa) and takes its spool command (%).
Two lockstep runs record byte-identical frame logs.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from hydrahil.cli import main
from hydrahil.lockstep_run import run_lockstep
from hydrahil.plants.fmu import FmuPlant
from hydrahil.run_spec import RunSpec


@pytest.mark.parametrize(("extra", "solver"), [("", "rk4"), ('interface = "model-exchange"\n', "rk4"),
                                               ('interface = "model-exchange"\n', "cvode")])
def test_the_c_cylinder_tracks_a_step_over_can(cylinder_binding, extra, solver):
    spec = RunSpec(binding=str(cylinder_binding(extra)), clock="virtual", duration_s=0.6, reference="step:0.1",
                   fmu_solver=solver)
    run = run_lockstep(spec)
    plant = run.plant.plant
    assert isinstance(plant, FmuPlant)
    assert run.plant.state.name == "RUNNING" and not plant.failed
    position = run.plant.trace["x"]
    assert abs(position[-1] - 0.1) < 2e-4           # within 0.2 mm of the 0.1 m step
    assert max(position) < 0.1 * 1.02               # overshoot below 2 %
    assert abs(position[len(position) // 2] - 0.1) < 2e-3  # settled within 2 mm after 0.3 s
    assert len(plant.step_durations) == 600          # one step per 1 ms plant tick


def test_two_lockstep_runs_log_byte_identical_frames(capsys, cylinder_binding, tmp_path):
    binding = cylinder_binding()
    logs = [tmp_path / "first.log", tmp_path / "second.log"]
    for log in logs:
        status = main(["demo", "--clock", "virtual", "--duration", "0.3", "--plot", "none", "--json",
                       "--binding", str(binding), "--log", str(log), "--jitter-us", "20", "--seed", "7"])
        assert status == 0
        assert json.loads(capsys.readouterr()[0])["fmu"]["steps"] == 300
    first, second = (log.read_bytes() for log in logs)
    assert first == second and first.count(b"\n") > 600


def test_the_fmu_is_the_valve_device_of_a_topology(cylinder_fmu, tmp_path):
    split = (Path(__file__).resolve().parent.parent / "data" / "foreign_cylinder_split.toml").read_text()
    dbc = Path(__file__).resolve().parent.parent / "data" / "foreign_cylinder.dbc"
    binding = tmp_path / "split.toml"
    binding.write_text(split.replace('dbc = "foreign_cylinder.dbc"', f'dbc = "{dbc}"') + f'''
[fmu]
file = "{cylinder_fmu}"
inputs = {{ ValveCommand = "u" }}
outputs = {{ PistonPosition = "x", PistonVelocity = "v", PressureA = "p_a", PressureB = "p_b", SpoolPosition = "spool" }}
''')
    run = run_lockstep(RunSpec(binding=str(binding), clock="virtual", duration_s=0.6, reference="step:0.1"))
    assert list(run.devices) == ["valve", "position", "pressure"]
    valve = run.devices["valve"]
    assert isinstance(valve.plant, FmuPlant) and not valve.plant.failed
    position = run.controller.trace["PistonPosition"]
    assert abs(position[-1] - 0.1) < 5e-4     # the law closed the loop on the sensor devices' frames
