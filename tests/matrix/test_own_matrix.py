"""Any DBC through a binding file: units, refusals, the loop in lockstep and against a DBC-only node.

The foreign matrix ``tests/data/foreign_cylinder.dbc`` has other names, mm and kPa, no
E2E and 29-bit IDs; ``tests/data/foreign_cylinder.toml`` binds the valve-cylinder model
onto it. ``matrix check`` must give a clean report or one ``error:`` line for every
DBC in the cantools sdist (real projects and edge cases), never a traceback.
"""
from __future__ import annotations

import contextlib
import io
import json
import math
import sys
from pathlib import Path

import can
import cantools
import pytest
from sdist_files import sdist_files

from hydrahil.cli import main
from hydrahil.drives import VALVE_CYLINDER
from hydrahil.matrix.binding import BoundMatrix, load_binding
from hydrahil.matrix.units import UnitError, factor_to
from hydrahil.testing import PlantUnderTest

DATA = Path(__file__).resolve().parents[1] / "data"
FOREIGN_DBC = DATA / "foreign_cylinder.dbc"
BINDING = DATA / "foreign_cylinder.toml"
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "dbc_only"))


def run_cli(*argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def error_lines(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("error:")]


def test_units_convert_to_si_through_one_table():
    assert factor_to("mm", "m") == pytest.approx(1e-3)
    assert factor_to("kPa", "bar") == pytest.approx(0.01)
    assert factor_to("psi", "Pa") == pytest.approx(6894.757, rel=1e-6)
    assert factor_to("rpm", "rad/s") == pytest.approx(2 * math.pi / 60)
    assert factor_to("mA", "A") == pytest.approx(1e-3)
    assert factor_to("deg", "rad") == pytest.approx(math.pi / 180)
    with pytest.raises(UnitError, match=r"PressureA.*furlong"):
        factor_to("furlong", "bar", "signal PressureA")
    with pytest.raises(UnitError, match="cannot convert"):
        factor_to("mm", "bar")


def test_bound_codec_speaks_model_units_on_the_foreign_frame():
    matrix = BoundMatrix(FOREIGN_DBC, load_binding(BINDING), VALVE_CYLINDER.contract)
    motion = matrix.by_name["CYL_POS"]
    payload = motion.encode({"PistonPosition": 0.1234, "PistonVelocity": -0.05})
    raw = cantools.database.load_file(str(FOREIGN_DBC)).get_message_by_name("CYL_POS").decode(payload)
    assert raw["Position"] == pytest.approx(123.4) and raw["Speed"] == pytest.approx(-50.0)
    assert motion.decode(payload)["PistonPosition"] == pytest.approx(0.1234)
    assert matrix.by_name["CYL_PRESS"].decode(matrix.by_name["CYL_PRESS"].encode(
        {"PressureA": 123.45, "PressureB": 7.0}))["PressureA"] == pytest.approx(123.45)
    assert matrix.signal("PressureA").unit == "bar" and matrix.signal("PressureA").dbc_unit == "kPa"
    command = matrix.by_name["VALVE_CMD"]
    assert command.is_extended_id and command.frame_id == 0x0CFF0427
    assert set(matrix.unprotected) == {"CYL_POS", "CYL_PRESS", "VALVE_FB", "VALVE_CMD"}
    assert matrix.plant_status is None and matrix.controller_status is None


def _binding(tmp_path, dbc: Path, drop: str | None = None, extra: str = "") -> Path:
    text = BINDING.read_text().replace('dbc = "foreign_cylinder.dbc"', f'dbc = "{dbc}"')
    if drop:
        text = "\n".join(line for line in text.splitlines() if not line.startswith(drop))
    path = tmp_path / "binding.toml"
    path.write_text(text + extra)
    return path


@pytest.mark.parametrize("command", [("busload",), ("demo", "--clock", "virtual", "--duration", "0.1", "--plot", "none"),
                                     ("matrix", "check")])
def test_a_model_signal_without_binding_is_one_error(tmp_path, command):
    binding = _binding(tmp_path, FOREIGN_DBC, drop="PressureB")
    code, _, err = run_cli(*command, "--binding", binding)
    assert code != 0
    (line,) = error_lines(err)
    assert "PressureB" in line and "no binding" in line
    assert "Traceback" not in err


def test_a_unit_that_cannot_convert_is_one_error_naming_the_signal(tmp_path):
    dbc = tmp_path / "furlong.dbc"
    dbc.write_text(FOREIGN_DBC.read_text().replace('"kPa"', '"furlong"', 1))
    binding = _binding(tmp_path, dbc)
    for command in (("matrix", "check"), ("plant", "--duration", "0.1", "-i", "virtual")):
        code, _, err = run_cli(*command, "--binding", binding)
        (line,) = error_lines(err)
        assert code != 0 and "PressureA" in line and "furlong" in line


def test_matrix_check_refuses_a_matrix_that_exceeds_the_bus_and_suggests_cycles():
    code, out, err = run_cli("matrix", "check", "--binding", BINDING, "-b", "250000", "--json")
    (line,) = error_lines(err)
    assert code == 1 and "196.0%" in line and "cycles that fit: CYL_POS 3 ms" in line
    report = json.loads(out)
    assert report["bound_load"]["worst_case"] == pytest.approx(1.96)
    code, out, err = run_cli("matrix", "check", "--binding", BINDING, "--json")
    report = json.loads(out)
    assert code == 0 and not error_lines(err)
    assert [m["bits"] for m in report["messages"]] == [160, 120, 100, 110]  # 29-bit IDs, worst-case stuffing
    by_name = {s["name"]: s for s in report["signals"]}
    assert by_name["PistonPosition"]["resolution_si"] == pytest.approx(1e-6)
    assert by_name["PressureA"]["resolution_si"] == pytest.approx(1e3)  # 1 kPa
    assert all(s["resolution_ok"] and s["range_ok"] for s in report["signals"])
    assert report["bound_unprotected"] == ["CYL_POS", "CYL_PRESS", "VALVE_FB", "VALVE_CMD"]


def test_foreign_matrix_closes_the_loop_in_lockstep(tmp_path):
    log = tmp_path / "foreign.log"
    code, out, err = run_cli("demo", "--clock", "virtual", "--duration", "1.5", "--plot", "none", "--json",
                             "--binding", BINDING, "--log", log)
    assert code == 0, err
    summary = json.loads(out)
    assert abs(summary["final_error_m"]) < 1e-3 and summary["settling_time_s"] < 0.5
    assert summary["rejected_at_plant"] == summary["rejected_at_controller"] == 0
    assert summary["unprotected_messages"] == ["CYL_POS", "CYL_PRESS", "VALVE_CMD", "VALVE_FB"]
    db = cantools.database.load_file(str(FOREIGN_DBC))
    positions = [db.decode_message(m.arbitration_id, bytes(m.data))["Position"]
                 for m in can.LogReader(str(log)) if m.is_extended_id and m.arbitration_id == 0x18FF0111]
    assert len(positions) >= 1400
    assert positions[-1] == pytest.approx(100.0, abs=1.0)  # [mm] on the wire for the 0.1 m step
    code, out, err = run_cli("analyze", log, "--binding", BINDING, "--json")
    assert code == 0, err
    assert json.loads(out)["messages"]["VALVE_CMD"]["frames"] >= 1400


def test_a_dbc_only_controller_drives_the_plant_through_the_binding():
    from foreign_axis_controller import AxisController

    channel = "foreign-axis"
    with PlantUnderTest(interface="virtual", channel=channel, binding=BINDING, timeout_cycles=50) as hil:
        controller = AxisController(str(FOREIGN_DBC), "virtual", channel, reference_mm=100.0)
        controller.start()
        try:
            trace = hil.run(2.0)
        finally:
            controller.stop()
    assert controller.positions_heard > 500
    assert trace.tracked[-1] == pytest.approx(0.1, abs=3e-3)  # [m] in the model for 100 mm on the wire
    trace.assert_settles(0.1, within_s=1.5, band=0.05)


@pytest.fixture(scope="session")
def cantools_dbc_files(pytestconfig) -> list[Path]:
    """The DBC files in the installed cantools version's sdist."""
    data = sdist_files(pytestconfig, "cantools", cantools.__version__,
                       keep=lambda name: name.lower().endswith(".dbc"),
                       name_of=lambda name: name.split("/", 1)[1].replace("/", "__"))
    files = sorted(data.glob("*.dbc"))
    assert len(files) >= 80, files
    return files


def test_every_cantools_dbc_gives_a_report_or_one_error(cantools_dbc_files):
    outcomes = {"clean": 0, "refused": 0}
    for path in cantools_dbc_files:
        for bitrate in (None, 250_000):
            argv = ["matrix", "check", "--dbc", path] + ([] if bitrate is None else ["-b", bitrate])
            code, out, err = run_cli(*argv)  # anything but a HydrahilError escapes as an exception
            errors = error_lines(err)
            assert len(errors) <= 1 and (code != 0) == bool(errors), (path.name, bitrate, err)
            if code == 0:
                assert "bus load: worst case" in out, (path.name, out)
            outcomes["clean" if code == 0 else "refused"] += 1
    assert outcomes["clean"] >= 100, outcomes


def test_faults_need_the_status_message_and_e2e_faults_a_protected_message():
    with_status = DATA / "foreign_cylinder_status.toml"
    demo = ("demo", "--clock", "virtual", "--duration", "1.2", "--plot", "none", "--json")
    code, _, err = run_cli(*demo, "--binding", BINDING, "--fault", "drop:0.5:0.05:sender=controller")
    (line,) = error_lines(err)
    assert code != 0 and "plant_status" in line
    code, _, err = run_cli(*demo, "--binding", with_status, "--fault", "bad-crc:0.5:0.05:sender=controller")
    (line,) = error_lines(err)
    assert code != 0 and "VALVE_CMD" in line and "unprotected" in line
    code, out, err = run_cli(*demo, "--binding", with_status, "--fault", "drop:0.5:0.05:sender=controller")
    assert code == 0, err
    summary = json.loads(out)
    assert summary["fail_safe_entries"] == 1
    assert summary["reactions_checked"] == 4 and summary["reactions_failed"] == 0, summary["reactions"]
    assert any("FaultCommandTimeout in status ok" in r for r in summary["reactions"])


@pytest.mark.parametrize("edit, refusal", [
    (lambda t: t.replace('sensor = ["CYL_POS", "CYL_PRESS", "VALVE_FB"]', 'sensor = ["CYL_POS", "CYL_PRESS"]'),
     "SpoolPosition travels in VALVE_FB, which is not a sensor message"),
    (lambda t: t.replace('"CYL_PRESS.PressB"', '"CYL_PRESS.PressA"'), "CYL_PRESS.PressA is bound to more than one"),
    (lambda t: t.replace('command = ["VALVE_CMD"]', 'command = ["VALVE_CMD"]\nplant_status = "CYL_POS"'),
     "CYL_POS has more than one role"),
    (lambda t: t.replace('"CYL_POS.Speed"', '"CYL_POS.Sped"'), "CYL_POS.Sped, which the DBC does not have"),
    (lambda t: t.replace('"VALVE_CMD.Enable" = 1', '"VALVE_CMD.Enabled" = 1'), "constant VALVE_CMD.Enabled"),
    (lambda t: t + "\n[extra]\n", "unknown key(s) extra"),
])
def test_a_binding_that_cannot_work_is_one_error(tmp_path, edit, refusal):
    binding = tmp_path / "binding.toml"
    binding.write_text(edit(BINDING.read_text().replace('dbc = "foreign_cylinder.dbc"', f'dbc = "{FOREIGN_DBC}"')))
    for command in (("busload",), ("matrix", "check")):
        code, _, err = run_cli(*command, "--binding", binding)
        (line,) = error_lines(err)
        assert code != 0 and refusal in line, line
