"""A bad FMU or a binding that does not fit it is one ``error:`` line before any frame; an FMU
that fails during the run puts the plant in its fail-safe, the summary says so, the exit is not 0."""
from __future__ import annotations

import json
import re
import shutil
import zipfile
from pathlib import Path

import pytest

from hydrahil.cli import main

DEMO = ["demo", "--clock", "virtual", "--duration", "0.5", "--plot", "none", "--json"]


def demo(capsys, binding: Path, *extra: str) -> tuple[int, str, str]:
    """``hydrahil demo`` in lockstep on ``binding``: exit status, stdout, stderr."""
    status = main([*DEMO, "--binding", str(binding), *extra])
    out, err = capsys.readouterr()
    return status, out, err


def one_error(err: str) -> str:
    """The one ``error:`` line of ``err`` (no traceback)."""
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(lines) == 1, err
    return lines[0]


def rezipped(fmu: Path, target: Path, drop: str = "", replace: dict[str, bytes] | None = None) -> Path:
    """A copy of ``fmu`` without members starting with ``drop`` and with ``replace``'s contents."""
    replace = replace or {}
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(target, "w") as copy:
        for item in source.infolist():
            if drop and item.filename.startswith(drop):
                continue
            copy.writestr(item.filename, replace.get(item.filename, source.read(item.filename)))
    return target


@pytest.mark.parametrize(("old", "new", "message"), [
    ('PistonPosition = "x"', 'PistonPosition = "nope"', r"output PistonPosition = 'nope': the FMU has no variable"),
    ('ValveCommand = "u"', 'ValveCommand = "m"', r"input ValveCommand = 'm': causality parameter, expected input"),
    ('PistonPosition = "x"', 'PistonPosition = "p_a"', r"unit 'Pa' \(Pa\) cannot convert to 'm' \(m\)"),
    ("[fmu.inputs]", "parameters = { nope = 1 }\n[fmu.inputs]", r"parameter nope = 'nope': the FMU has no variable"),
    ('supply_pressure = "p_s"', 'SpeedCommand = "p_s"', r"input role 'SpeedCommand' is neither a command signal"),
    ('supply_pressure = "p_s"', 'supply_pressure = "der(x)"', r"causality local, expected input"),
])
def test_a_binding_that_does_not_fit_the_fmu_is_one_error(capsys, cylinder_binding, old, new, message):
    path = cylinder_binding()
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    status, out, err = demo(capsys, path)
    assert status != 0 and not out
    assert re.search(message, one_error(err)), err


def test_a_sensor_bound_on_the_bus_needs_an_fmu_output(capsys, cylinder_binding):
    path = cylinder_binding()
    path.write_text(path.read_text().replace('PressureB = "p_b"\n', ""))
    status, _, err = demo(capsys, path)
    assert status != 0
    assert "sensor signal PressureB is bound on the bus but no FMU output gives it" in one_error(err)


def broken_fmus(fmu: Path, folder: Path) -> dict[str, tuple[Path, str]]:
    """Each kind of broken FMU file, and what its error line says."""
    text = folder / "text.fmu"
    text.write_text("no zip")
    damaged = folder / "damaged.fmu"
    data = bytearray(fmu.read_bytes())
    data[len(data) // 3: len(data) // 3 + 64] = bytes(64)
    damaged.write_bytes(bytes(data))
    with zipfile.ZipFile(fmu) as source:
        xml = source.read("modelDescription.xml").decode()
        library = next(n for n in source.namelist() if n.endswith(".so"))
    neither = re.sub(r"<(ModelExchange|CoSimulation).*?</\1>", "", xml, flags=re.S)
    return {
        "text": (text, "not a zip archive"),
        "damaged": (damaged, "damaged zip archive"),
        "neither": (rezipped(fmu, folder / "neither.fmu", replace={"modelDescription.xml": neither.encode()}),
                    "neither co-simulation nor model exchange"),
        "no binary": (rezipped(fmu, folder / "nobinary.fmu", drop="binaries/"),
                      r"no binary for this platform \(linux64\); it has none and C sources"),
        "broken binary": (rezipped(fmu, folder / "broken.fmu", replace={library: b"\x7fELF broken"}),
                          "fails to instantiate"),
    }


@pytest.mark.parametrize("kind", ["text", "damaged", "neither", "no binary", "broken binary"])
def test_a_broken_fmu_is_one_error(capsys, cylinder_binding, cylinder_fmu, tmp_path, kind):
    fmu, message = broken_fmus(cylinder_fmu, tmp_path)[kind]
    before = Path.cwd()
    status, out, err = demo(capsys, cylinder_binding(), "--fmu", str(fmu))
    assert status != 0 and not out
    assert re.search(message, one_error(err)), err
    # FMPy changes into the binary's folder to load it and stays there when loading fails.
    assert Path.cwd() == before


def test_an_fmu_that_fails_to_initialise_is_one_error(capsys, cylinder_binding):
    status, _, err = demo(capsys, cylinder_binding(), "--param", "m=0")
    assert status != 0
    assert "fails to initialise" in one_error(err)


def test_fmpy_validation_is_quoted_as_warnings(capsys, cylinder_binding, cylinder_fmu, tmp_path):
    with zipfile.ZipFile(cylinder_fmu) as source:
        xml = source.read("modelDescription.xml").decode()
    # an output without its entry in <Outputs>: FMPy's model structure check names it
    broken = xml.replace('      <Unknown index="29"/>\n    </Outputs>', "    </Outputs>")
    assert broken != xml
    fmu = rezipped(cylinder_fmu, tmp_path / "unlisted.fmu", replace={"modelDescription.xml": broken.encode()})
    status, out, err = demo(capsys, cylinder_binding(), "--fmu", str(fmu))
    warnings = [line for line in err.splitlines() if line.startswith("warning:")]
    assert any("FMPy validation: ModelStructure/Outputs must have exactly one entry" in line for line in warnings), err
    assert status == 0 and json.loads(out)["final_error_m"] is not None


@pytest.mark.parametrize(("param", "says"), [("fail_at=0.2", "fmi2DoStep failed with status 3 (error)"),
                                             ("nan_at=0.2", "not finite")])
def test_an_fmu_failing_in_the_run_puts_the_plant_in_its_fail_safe(capsys, cylinder_binding, param, says):
    status, out, _ = demo(capsys, cylinder_binding(), "--param", param)
    summary = json.loads(out)
    assert status == 1
    assert summary["plant_state"] == "fault" and says in summary["fault"]
    assert summary["fmu"]["failed"] is True
    assert 199 <= summary["fmu"]["steps"] <= 201 + 300  # steps are counted until the failure (then none)


def test_fmu_without_a_binding_table_is_refused(capsys, cylinder_fmu):
    status = main([*DEMO, "--fmu", str(cylinder_fmu)])
    assert status != 0
    assert "--fmu runs an FMU as the plant through a binding's [fmu] table" in one_error(capsys.readouterr()[1])


def test_the_fmu_file_is_resolved_against_the_binding(cylinder_binding, cylinder_fmu, tmp_path):
    local = tmp_path / "local.fmu"
    shutil.copy(cylinder_fmu, local)
    path = cylinder_binding(fmu=Path("local.fmu"))
    from hydrahil.matrix.binding import load_binding
    table = load_binding(path).fmu
    assert table is not None and table.file == local


def test_x0_is_refused_for_an_fmu_plant(capsys, cylinder_binding):
    status = main(["plant", "--binding", str(cylinder_binding()), "--x0", "0.1", "--duration", "0.1"])
    assert status != 0
    assert "an FMU starts from its own start values" in one_error(capsys.readouterr()[1])


@pytest.mark.parametrize(("extra", "says"), [
    ("bogus = 1\n", r"\[fmu\] takes file, inputs, interface, max_step, outputs, parameters, start"),
    ("max_step = 0\n", r"\[fmu\] max_step must be > 0 and <= 0.1 s, got 0"),
    ('interface = "scheduled"\n', r"\[fmu\] interface must be co-simulation or model-exchange, got 'scheduled'"),
    ("start = { x0 = \"far\" }\n", r"\[fmu\] start wants NAME = number"),
])
def test_a_malformed_fmu_table_is_one_error(capsys, cylinder_binding, extra, says):
    status, out, err = demo(capsys, cylinder_binding(extra))
    assert status != 0 and not out
    assert re.search(says, one_error(err)), err
