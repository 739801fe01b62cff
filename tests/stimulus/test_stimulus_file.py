"""Stimulus files: shapes applied at the plant's ticks in lockstep, recorded signals, bad files."""
import json
import subprocess
import sys
from pathlib import Path

import can
import cantools
import pytest

from hydrahil.errors import ConfigError
from hydrahil.lockstep_run import build_lockstep
from hydrahil.run_spec import RunSpec
from hydrahil.stimulus import load_stimulus, stimulus_summary

STIMULUS = """
[[input]]
name = "load_force"
step = { at_s = 0.1, value = 1500.0 }

[[param]]
name = "Ps"
ramp = { start_s = 0.05, end_s = 0.15, from = 17e6, to = 12e6 }

[reference]
table = [[0.0, 0.0], [0.05, 0.02]]
interpolate = "hold"

[[fault]]
kind = "drop"
start_s = 0.12
duration_s = 0.01
"""


def lockstep_run(path, duration=0.2):
    stimulus = load_stimulus(path)
    spec = RunSpec(clock="virtual", duration_s=duration, stimulus=stimulus, faults=stimulus.faults,
                   reference=stimulus.reference)
    run = build_lockstep(spec)
    run.run()
    return run


@pytest.fixture()
def stimulus_file(tmp_path):
    path = tmp_path / "stimulus.toml"
    path.write_text(STIMULUS)
    return path


def test_shapes_are_applied_at_the_plant_ticks_and_listed(stimulus_file):
    run = lockstep_run(stimulus_file)
    params = run.plant.plant.params
    assert params.F0 == 1500.0 and params.Ps == 12e6
    applied = stimulus_summary(run.plant)["stimulus"]
    assert applied["input.load_force"]["at"] == [[0.1, 1500.0]]
    ramp = applied["param.Ps"]
    assert ramp["first"] == [0.05, 17e6] and ramp["last"] == [0.15, 12e6]
    assert ramp["changes"] == 101      # one a 1 ms tick from 0.05 s to 0.15 s
    assert [f.text for f in run.faults.specs] == ["drop:0.12:0.01"]
    assert run.controller.reference(0.06) == 0.02


def test_lockstep_runs_with_a_stimulus_are_deterministic(stimulus_file):
    first, second = (lockstep_run(stimulus_file).plant.trace for _ in range(2))
    assert len(first) == len(second) > 0
    assert first["x"].tolist() == second["x"].tolist()


def test_the_load_moves_the_plant(tmp_path, stimulus_file):
    still = tmp_path / "still.toml"
    still.write_text(STIMULUS.replace("value = 1500.0", "value = 0.0"))
    loaded, unloaded = (lockstep_run(p).plant.trace["x"][-1] for p in (stimulus_file, still))
    assert loaded != unloaded


def test_csv_and_recorded_signals(tmp_path):
    (tmp_path / "duty.csv").write_text("t_s,force_kN\n0.0,0.5\n0.1,1.0\n0.2,1.5\n")
    dbc = Path(__file__).resolve().parents[2] / "dbc" / "valve_cylinder.dbc"
    pressure = cantools.database.load_file(str(dbc)).get_message_by_name("PlantPressure")
    with can.Logger(str(tmp_path / "own.log")) as log:
        for k in range(5):
            values = {s.name: 0 for s in pressure.signals} | {"PressureA": 100.0 + 10.0 * k}
            log.on_message_received(can.Message(timestamp=100.0 + 0.01 * k, arbitration_id=pressure.frame_id,
                                                is_extended_id=False, data=pressure.encode(values)))
    path = tmp_path / "recorded.toml"
    path.write_text(f"""
[[input]]
name = "load_force"
csv = {{ file = "duty.csv", time = "t_s", column = "force_kN" }}
scale = 1000.0
offset_s = 0.5

[[input]]
name = "supply_pressure"
recording = {{ file = "own.log", dbc = "{dbc}", signal = "PlantPressure.PressureA" }}
scale = 1e5
""")
    csv_target, recorded = load_stimulus(path).targets
    assert csv_target.shape.times == (0.5, 0.6, 0.7) and csv_target.shape(0.65) == pytest.approx(1250.0)
    assert recorded.shape.times == pytest.approx((0.0, 0.01, 0.02, 0.03, 0.04))
    assert recorded.shape.values == pytest.approx([1e7, 1.1e7, 1.2e7, 1.3e7, 1.4e7])


BAD = [
    ("[[input]\nname = 1", "line 1"),
    ('[[input]]\nname = "load_force"\n', "input 1 (load_force): give exactly one of step"),
    ('[[input]]\nname = "load_force"\nstep = { at_s = 1.0 }\n', "input 1 (load_force): step: value required"),
    ('[[param]]\nname = "Ps"\nramp = { start_s = 2.0, end_s = 1.0, from = 1, to = 2 }\n', "param 1 (Ps): ramp"),
    ('[[param]]\nname = "Ps"\ntable = [[0.0, 1e7], [0.0, 2e7]]\n', "param 1 (Ps): table: point 2"),
    ('[[param]]\nname = "Ps"\nstep = { at_s = 1.0, value = 1e7 }\ncolour = 3\n', "unknown key(s) 'colour'"),
    ('[[param]]\nname = "Ps"\ncsv = { file = "none.csv", time = "t", column = "v" }\n', "CSV file not found"),
    ('[ramp]\n', "unknown top-level key(s) 'ramp'"),
    ('[[fault]]\nkind = "drop"\n', "fault 1: start_s required"),
]


@pytest.mark.parametrize(("text", "fragment"), BAD)
def test_bad_files_are_refused_naming_the_line_or_key(tmp_path, text, fragment):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=None) as caught:
        load_stimulus(path)
    assert fragment in str(caught.value)


def test_names_the_plant_does_not_have_are_refused(tmp_path):
    path = tmp_path / "names.toml"
    path.write_text('[[param]]\nname = "colour"\nstep = { at_s = 0.1, value = 1.0 }\n')
    with pytest.raises(ConfigError, match=r"names.toml: param 1 \(colour\): the plant has no parameter 'colour'"):
        lockstep_run(path)
    path.write_text('[[param]]\nname = "Ps"\nstep = { at_s = 0.1, value = -1.0 }\n')
    with pytest.raises(ConfigError, match=r"param 1 \(Ps\)"):
        lockstep_run(path)


def test_the_cli_reports_a_bad_file_in_one_line(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[[input]]\nname = "load_force"\nstep = { at_s = "soon", value = 1.0 }\n')
    result = subprocess.run([sys.executable, "-m", "hydrahil", "demo", "--clock", "virtual", "--duration", "0.1",
                             "--plot", "none", "--stimulus", str(path)], capture_output=True, text=True, timeout=120)
    assert result.returncode != 0 and "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and "step.at_s" in lines[0], result.stderr


def test_a_real_time_plant_applies_the_stimulus_at_its_ticks(stimulus_file):
    result = subprocess.run([sys.executable, "-m", "hydrahil", "plant", "-i", "virtual", "-c", "stimulus-rt",
                             "--duration", "0.3", "--stimulus", str(stimulus_file), "--json", "--quiet"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    (step_at, value), = summary["stimulus"]["input.load_force"]["at"]
    assert value == 1500.0 and 0.1 <= step_at < 0.15
    if summary["skipped"] == 0:   # a host that skipped no tick: the value at its own time's tick
        assert step_at == 0.1
    ramp = summary["stimulus"]["param.Ps"]
    assert ramp["last"] == [0.15, 12e6] or ramp["last"][0] > 0.15   # its end, or the first tick after
    for t, _ in (ramp["first"], ramp["last"], (step_at, value)):
        assert abs(t * 1000 - round(t * 1000)) < 1e-6   # on a 1 ms tick boundary
    assert summary["faults"] == ["drop:0.12:0.01"]


def test_a_plant_alone_warns_that_the_reference_is_not_used(tmp_path):
    path = tmp_path / "reference.toml"
    path.write_text('[reference]\nstep = { at_s = 0.1, value = 0.02 }\n')
    result = subprocess.run([sys.executable, "-m", "hydrahil", "plant", "-i", "virtual", "-c", "stimulus-ref",
                             "--duration", "0.05", "--stimulus", str(path), "--json", "--quiet"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert lines == ["warning: reference.toml: [reference] is the controller's; the plant runs none, so it is not used"]


def test_a_tick_whose_time_is_rounded_still_takes_the_step():
    from hydrahil.stimulus.shapes import ramp, step
    t = (1000.0 + 300 * 0.001) - 1000.0     # the wall clock's tick 300 on a node started at 1000 s
    assert t < 0.3
    assert step(0.3, 1.0)(t) == 1.0
    assert ramp(0.3, 0.4, 5.0, 6.0)(t) == 5.0
