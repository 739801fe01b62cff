"""``hydrahil export-fmu``: the FMU and its binding file; each bad input one ``error:`` line."""
from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from hydrahil.cli import main
from hydrahil.drives import get_drive
from hydrahil.nodes.factory import load_matrix


def run(capsys, *args):
    code = main(["export-fmu", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_error(code, err, fragment, expected_code):
    assert code == expected_code, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in err, err
    assert fragment in lines[0]


def test_export_writes_the_fmu_with_the_start_values_given_and_its_binding(capsys, tmp_path):
    fmu, binding = tmp_path / "eha.fmu", tmp_path / "bindings" / "eha.toml"
    binding.parent.mkdir()
    code, out, err = run(capsys, "--model", "eha", "-o", fmu, "--fmi", "2.0", "--param", "m=15",
                         "--binding-out", binding)
    assert code == 0, err
    assert f"wrote {fmu}: eha plant, FMI 2.0 co-simulation, step 1 ms" in out and f"wrote {binding}" in out
    variables = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    assert float(variables["m"].start) == 15.0

    drive = get_drive("eha")
    content = tomllib.loads(binding.read_text())
    assert (binding.parent / content["dbc"]).resolve() == drive.dbc.resolve()
    codec = load_matrix(drive)
    assert set(content["signals"]) == {c.name for c in drive.contract}
    for name, target in content["signals"].items():
        message, _, signal = target.partition(".")
        assert codec.message_for_signal(name).name == message and signal == name
    assert content["messages"]["sensor"] == list(drive.sensor_messages)
    table = content["fmu"]
    assert (binding.parent / table["file"]).resolve() == fmu.resolve()
    assert table["inputs"] == {"ValveVoltage": "ValveVoltage", "load_force": "FL", "supply_pressure": "Ps"}
    assert set(table["outputs"]) == {c.name for c in drive.contract if c.sender == "plant"}
    for role, causality in (("inputs", "input"), ("outputs", "output")):
        assert {variables[name].causality for name in table[role].values()} == {causality}, role
    for key in ("parameters", "start"):   # the FMU's start values, by name
        assert table[key] and all(float(variables[n].start) == value for n, value in table[key].items()), key
    assert {variables[name].causality for name in table["parameters"]} == {"parameter"}
    assert table["parameters"]["m"] == 15.0 and table["start"] == {"x0": 0.0}


@pytest.mark.parametrize("fmi", ["3.0", "2.0"])
def test_a_plant_that_refuses_its_parameters_or_a_step_is_an_fmi_error(fmus, fmi):
    fmu = str(fmus.get("valve-cylinder", fmi))
    supply = np.zeros(6, dtype=[("time", float), ("Ps", float)])
    supply["time"] = np.arange(6) * 1e-3
    supply["Ps"] = 17e6
    assert len(fmpy.simulate_fmu(fmu, stop_time=0.005, input=supply)) == 6
    with pytest.raises(FMICallException):   # the parameter check refuses a supply below zero at the start
        fmpy.simulate_fmu(fmu, stop_time=0.005, start_values={"Ps": -1.0})
    supply["Ps"][3:] = -1.0
    messages: list[str] = []

    def log(*args):
        messages.append(args[-1].decode())

    if fmi == "3.0":   # and in a step: fmi3Error
        with pytest.raises(FMICallException, match="DoStep failed with status 3"):
            fmpy.simulate_fmu(fmu, stop_time=0.005, input=supply, logger=log, debug_logging=True)
    else:   # fmi2Discard (pythonfmu 0.7 has no fmi2Error): FMPy ends the run at the last good step
        ended = fmpy.simulate_fmu(fmu, stop_time=0.005, input=supply, logger=log, debug_logging=True)
        assert ended["time"][-1] == pytest.approx(0.003)
    assert any("parameter Ps must be > 0" in m for m in messages), messages


@pytest.mark.parametrize("args, fragment", [
    (["--model", "valve-cylinder-can"], "invalid choice: 'valve-cylinder-can'"),
    (["--fmi", "1.0"], "invalid choice: '1.0'"),
    (["--param", "mass=3"], "unknown plant parameter(s): mass"),
    (["--param", "m=-1"], "parameter m must be > 0"),
])
def test_bad_values_are_one_error_line(capsys, tmp_path, args, fragment):
    try:
        code, _, err = run(capsys, "-o", tmp_path / "x.fmu", *args)
    except SystemExit as exc:   # argparse's own refusal
        code, err = exc.code, capsys.readouterr().err
    assert_one_error(code, err, fragment, 2)
    assert not (tmp_path / "x.fmu").exists()


@pytest.mark.parametrize("target, fragment", [
    ("missing/x.fmu", "does not exist"), ("folder.fmu", "is a folder"), ("x.zip", "ends in .fmu")])
def test_a_path_that_cannot_take_the_fmu_is_one_error_line(capsys, tmp_path, target, fragment):
    (tmp_path / "folder.fmu").mkdir()
    try:
        code, _, err = run(capsys, "-o", tmp_path / target)
    except SystemExit as exc:
        code, err = exc.code, capsys.readouterr().err
    assert_one_error(code, err, fragment, 2)


def test_a_file_the_system_refuses_to_write_is_one_error_line(capsys):
    code, _, err = run(capsys, "-o", Path("/proc/hydrahil.fmu"))
    assert_one_error(code, err, "cannot write the FMU /proc/hydrahil.fmu", 1)


@pytest.mark.parametrize("fmi, package", [("3.0", "pythonfmu3"), ("2.0", "pythonfmu")])
def test_a_missing_extra_is_one_error_line_naming_it(capsys, tmp_path, monkeypatch, fmi, package):
    monkeypatch.setitem(sys.modules, f"{package}.builder", None)
    code, _, err = run(capsys, "-o", tmp_path / "x.fmu", "--fmi", fmi)
    assert_one_error(code, err, f'needs {package}, which is not installed: pip install "hydrahil[fmu-export]"', 2)


@pytest.mark.parametrize("model", ["valve-cylinder", "arm2"])
def test_the_binding_beside_the_fmu_binds_the_drives_own_matrix(capsys, tmp_path, model):
    from hydrahil.run_spec import RunSpec

    fmu, binding = tmp_path / "plant.fmu", tmp_path / "plant.toml"
    assert run(capsys, "--model", model, "-o", fmu, "--binding-out", binding)[0] == 0
    text = binding.read_text()
    matrix_only = tmp_path / "matrix_only.toml"   # the binding without its [fmu] table, for this tree's reader
    matrix_only.write_text(text[:text.index("\n[fmu]")])
    drive = get_drive(model)
    codec = RunSpec(model=model, binding=str(matrix_only)).codec
    assert set(codec.by_name) == {*drive.sensor_messages, *drive.command_messages, drive.plant_status,
                                  drive.controller_status}
    own = load_matrix(drive)
    for name in codec.by_name:
        assert codec.by_name[name].frame_id == own.by_name[name].frame_id, name
