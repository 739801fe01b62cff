"""DBCs nobody here wrote, taken as they are: the cantools sdist's, canmatrix's J1939 database, real devices'.

``matrix check`` gives a report (exit 0) or one ``error:`` line (exit 1) for each, never a
traceback. A DBC whose messages fail cantools' strict check loads non-strict with one
``warning:`` per broken message; cantools' own error text is quoted whole. The real pump
unit (``tico_EHSU-1_hpulse.dbc``) carries speed and pressures but no piston position or
velocity, so a binding of what it carries is refused for the pump-cylinder laws, which
feed both back.
"""
from __future__ import annotations

import json
from pathlib import Path

import cantools
import pytest
from real_files import real_devices_folder, real_files
from sdist_files import sdist_files
from test_own_matrix import DATA, error_lines, run_cli

from hydrahil.matrix.units import UNITS

#: canmatrix's sdist holds a J1939 database (357 PGNs) as ``src/canmatrix/j1939.dbc``.
CANMATRIX_VERSION = "1.3.3"
PUMP_BINDING = DATA / "tico_pump_unit.toml"
#: Units in these DBCs that hydrahil does not convert, none of a quantity it binds.
NOT_BOUND_UNITS = {
    "ASCII": "characters", "cm3": "a volume, not a flow", "ohm": "resistance", "kohm": "resistance",
    "rpm/msec": "a speed ramp", "rpm/psi": "speed or pressure by the unit's mode ([units] names one)",
    "\u00ef\u00bf\u00bdC": "a degree sign lost to an encoding (UTF-8 read as cp1252)",
}


@pytest.fixture(scope="session")
def cantools_dbc_files(pytestconfig) -> list[Path]:
    """The DBC files in the installed cantools version's sdist."""
    data = sdist_files(pytestconfig, "cantools", cantools.__version__,
                       keep=lambda name: name.lower().endswith(".dbc"),
                       name_of=lambda name: name.split("/", 1)[1].replace("/", "__"))
    files = sorted(data.glob("*.dbc"))
    assert len(files) >= 80, files
    return files


@pytest.fixture(scope="session")
def j1939_database(pytestconfig) -> Path:
    """canmatrix's J1939 database out of its sdist."""
    data = sdist_files(pytestconfig, "canmatrix", CANMATRIX_VERSION,
                       keep=lambda name: name.endswith("src/canmatrix/j1939.dbc"), name_of=lambda name: "j1939.dbc")
    return data / "j1939.dbc"


def strict_check_warnings(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("warning:") and "fails cantools' strict check" in line]


def test_every_cantools_dbc_gives_a_report_or_one_error(cantools_dbc_files):
    outcomes = {"clean": 0, "refused": 0}
    refused = set()
    for path in cantools_dbc_files:
        for bitrate in (None, 250_000):
            argv = ["matrix", "check", "--dbc", path] + ([] if bitrate is None else ["-b", bitrate])
            code, out, err = run_cli(*argv)  # anything but a HydrahilError escapes as an exception
            errors = error_lines(err)
            assert len(errors) <= 1 and (code != 0) == bool(errors), (path.name, bitrate, err)
            assert all(line.count('"') % 2 == 0 for line in errors), errors  # cantools' quotes closed
            if code == 0:
                assert "bus load: worst case" in out, (path.name, out)
            outcomes["clean" if code == 0 else "refused"] += 1
            if code:
                refused.add(path.name.rsplit("__", 1)[1])
    assert outcomes["clean"] >= 100, outcomes
    if cantools.__version__ == "45.1.0":  # the README's figures: 89 files, 85 reports, 4 refused
        assert (len(cantools_dbc_files), outcomes["clean"]) == (89, 2 * 85), outcomes
        assert refused == {"issue_199.dbc", "issue_199_extended.dbc", "incorrect-val.dbc",
                           "incorrect-sig_valtype.dbc"}, refused


@pytest.mark.parametrize("name, message", [("bad_message_length.dbc", "Message1"), ("issue_63.dbc", "AFT1PSI2")])
def test_a_message_that_fails_the_strict_check_is_one_warning(cantools_dbc_files, name, message):
    (path,) = [p for p in cantools_dbc_files if p.name.endswith(f"__{name}")]
    code, _, err = run_cli("matrix", "check", "--dbc", path)
    (line,) = strict_check_warnings(err)
    assert code == 0 and not error_lines(err) and f"message {message} fails" in line
    assert f"in message {message}." in line  # cantools' own text, whole


def test_a_dbc_cantools_refuses_whole_is_one_error_with_all_its_text(cantools_dbc_files):
    (path,) = [p for p in cantools_dbc_files if p.name.endswith("__incorrect-val.dbc")]
    code, _, err = run_cli("matrix", "check", "--dbc", path)
    (line,) = error_lines(err)
    assert code == 1 and line.endswith('unused VAL_ entries in DBC: VAL_ 99 signal1"'), line


def test_the_j1939_database_loads_with_every_broken_message_named(j1939_database):
    code, out, err = run_cli("matrix", "check", "--dbc", j1939_database, "-b", 250_000, "--json")
    assert code == 0 and not error_lines(err), err
    report = json.loads(out)
    assert len(report["messages"]) == 357
    warned = [line.split("message ", 1)[1].split(" ", 1)[0] for line in strict_check_warnings(err)]
    assert len(warned) == len(set(warned)) == 18, warned
    assert {"DISP1", "EAC1", "TML", "AETC"} <= set(warned)
    assert "does not fit in message DISP1." in err and "are overlapping in message EAC1." in err
    code, out, err = run_cli("matrix", "check", "--dbc", j1939_database)
    assert code == 0 and "357 messages at 1000000 bit/s" in out and len(strict_check_warnings(err)) == 18


def test_matrix_check_runs_on_every_real_dbc():
    files = real_files("dbc", ".dbc")
    assert len(files) >= 4, files
    for path in files:
        for bitrate in (None, 250_000):
            argv = ["matrix", "check", "--dbc", path] + ([] if bitrate is None else ["-b", bitrate])
            code, out, err = run_cli(*argv)
            assert code == 0 and not error_lines(err), (path.name, err)
            assert "bus load: worst case" in out and "Traceback" not in err, (path.name, out)


def test_every_unit_of_these_dbcs_converts_or_is_no_quantity_hydrahil_binds(cantools_dbc_files, j1939_database):
    folder = real_devices_folder() / "dbc"
    units = set()
    for path in [*cantools_dbc_files, j1939_database, *sorted(folder.glob("*.dbc"))]:
        try:
            database = cantools.database.load_file(str(path), database_format="dbc", strict=False)
        except Exception:  # refused whole (see above)
            continue
        units |= {(s.unit or "").strip() for m in database.messages for s in m.signals}
    assert {"rev", "revs", "deg", "degree", "degrees", "degC", "\u00b0C", "l/min", "L/min"} <= set(UNITS)
    assert {"psi", "rpm", "%", "degree C", "Volts", "km/h", "Bar", "kph"} <= units  # what real files spell
    assert units - set(UNITS) <= set(NOT_BOUND_UNITS), units - set(UNITS) - set(NOT_BOUND_UNITS)


@pytest.mark.parametrize("law", ["ndc", "pid"])
def test_the_real_pump_unit_is_refused_naming_the_piston_signals_the_law_needs(law):
    dbc = real_devices_folder() / "dbc" / "tico_EHSU-1_hpulse.dbc"
    base = ("--model", "pump-cylinder", "--law", law, "--dbc", dbc, "--binding", PUMP_BINDING)
    code, out, err = run_cli("matrix", "check", *base, "--json")
    (line,) = error_lines(err)
    assert code == 1 and "PistonPosition (plant, m), PistonVelocity (plant, m/s) have no binding" in line, line
    assert f"law {law} needs them" in line and line.endswith("(no law of the model does without them)")
    report = json.loads(out)
    assert report["unbound"] == ["MotorCurrent"]  # neither law reads the current
    by_name = {s["name"]: s for s in report["signals"]}
    pressure = by_name["PressureA"]  # [0|0] psi: no range, the 16-bit field spans 0..65535 psi
    assert pressure["minimum"] is None and pressure["maximum"] is None and pressure["range_ok"]
    assert pressure["field_span"] == pytest.approx([0.0, 65535 * 6894.757293168361e-5])
    assert pressure["resolution_si"] == pytest.approx(6894.757, rel=1e-6)
    assert by_name["MotorSpeedCommand"]["dbc_unit"] == "rpm"  # [units]: the DBC says "rpm/psi"
    assert "saturate" not in "".join(w for w in report["warnings"] if "PressureA" in w or "MotorSpeed:" in w)
    code, _, err = run_cli("demo", *base, "--clock", "virtual", "--duration", "0.1", "--plot", "none")
    (line,) = error_lines(err)
    assert code != 0 and "PistonPosition" in line and "Traceback" not in err


def test_busload_of_a_real_j1939_dbc_is_matrix_checks_worst_case():
    """A real device's matrix has no E2E: ``busload --dbc`` reports its load as ``matrix check`` does."""
    for dbc in real_files("dbc", ".dbc"):
        code, out, err = run_cli("busload", "--dbc", dbc, "--bitrate", "250000", "--json")
        assert code == 0 and not error_lines(err), (dbc.name, err)
        check_code, check_out, _ = run_cli("matrix", "check", "--dbc", dbc, "--bitrate", "250000", "--json")
        assert check_code == 0, dbc.name
        assert json.loads(out)["load"]["250000"] == pytest.approx(json.loads(check_out)["load"]["worst_case"]), dbc.name
