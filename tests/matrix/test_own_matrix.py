"""Any DBC through a binding file: units, refusals, the loop in lockstep and against a DBC-only node.

The foreign matrix ``tests/data/foreign_cylinder.dbc`` has other names, mm and kPa, no
E2E and 29-bit IDs; ``tests/data/foreign_cylinder.toml`` binds the valve-cylinder model
onto it. DBCs nobody here wrote are checked in ``test_real_dbc.py``.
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

from hydrahil.cli import main
from hydrahil.drives import VALVE_CYLINDER
from hydrahil.matrix.binding import BoundMatrix, load_binding
from hydrahil.matrix.codec import load_database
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
    assert factor_to("revs", "rad") == factor_to("rev", "rad") == pytest.approx(2 * math.pi)
    assert factor_to("degrees", "deg") == factor_to("degree", "\u00b0") == 1.0
    assert factor_to("degrees/s", "rpm") == pytest.approx(1 / 6)
    assert factor_to("\u00b0C", "degC") == factor_to("degree C", "degC") == 1.0
    assert factor_to("L/min", "m^3/s") == factor_to("l/min", "m^3/s") == pytest.approx(1e-3 / 60)
    assert factor_to("Bar", "kPa") == pytest.approx(100.0) and factor_to("kph", "m/s") == pytest.approx(1 / 3.6)
    with pytest.raises(UnitError, match="cannot convert"):
        factor_to("degC", "K")  # an offset, not a factor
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
def test_a_signal_the_law_needs_without_binding_is_one_error(tmp_path, command):
    binding = _binding(tmp_path, FOREIGN_DBC, drop="PistonVelocity")  # robust-pi feeds the velocity back
    code, _, err = run_cli(*command, "--binding", binding)
    assert code != 0
    (line,) = error_lines(err)
    assert "PistonVelocity" in line and "no binding" in line and "law robust-pi needs it" in line
    assert "bind it to the DBC signal that carries it (no law of the model does without it)" in line
    assert "Traceback" not in err


def test_a_signal_the_law_does_without_may_stay_unbound(tmp_path):
    binding = _binding(tmp_path, FOREIGN_DBC, drop="Pressure")  # robust-pi reads no pressure
    code, out, err = run_cli("matrix", "check", "--binding", binding, "--json")
    assert code == 0 and not error_lines(err), err
    report = json.loads(out)
    assert report["law"] == "robust-pi" and report["unbound"] == ["PressureA", "PressureB"]
    assert "PressureA" not in {s["name"] for s in report["signals"]}
    code, out, err = run_cli("matrix", "check", "--binding", binding)
    assert code == 0 and "unbound (law robust-pi does without; the plant does not send them): PressureA, PressureB" in out
    code, out, err = run_cli("demo", "--clock", "virtual", "--duration", "1.0", "--plot", "none", "--json",
                             "--binding", binding)
    assert code == 0, err
    summary = json.loads(out)
    assert abs(summary["final_error_m"]) < 1e-3 and summary["rejected_at_controller"] == 0
    assert summary["unbound_signals"] == ["PressureA", "PressureB"]
    matrix = BoundMatrix(FOREIGN_DBC, load_binding(binding), VALVE_CYLINDER.contract,
                         needed=VALVE_CYLINDER.signals_needed("robust-pi"), law="robust-pi")
    assert matrix.unbound == ("PressureA", "PressureB")
    payload = matrix.by_name["CYL_PRESS"].encode({"PressureA": 50.0, "PressureB": 20.0})  # still sent, at 0 kPa
    assert set(matrix.by_name["CYL_PRESS"].decode(payload)) == {"PressA", "PressB"}
    for command in (("matrix", "check"), ("demo", "--clock", "virtual", "--duration", "0.1", "--plot", "none")):
        code, _, err = run_cli(*command, "--binding", binding, "--law", "robust-pi-printed")
        (line,) = error_lines(err)  # the printed law feeds the load pressure back
        assert code != 0 and "PressureA (plant, bar), PressureB (plant, bar) have no binding" in line, line
        assert "law robust-pi-printed needs them" in line and line.endswith("does without them: --law robust-pi")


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
    assert "unbound_signals" not in summary  # the binding binds every model signal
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


def _broken_dbc(tmp_path, broken_press: bool = False) -> Path:
    """The foreign DBC with a diagnostic message whose signal does not fit it (and, with
    ``broken_press``, overlapping pressures in the bound CYL_PRESS)."""
    text = FOREIGN_DBC.read_text().replace(
        'BO_ 2365522983 VALVE_CMD', 'BO_ 2566849555 AXIS_DIAG: 2 PosSensor\n SG_ Temperature : 8|16@1+ (1,0) '
        '[0|0] "degC" AxisEcu\n\nBO_ 2365522983 VALVE_CMD')
    if broken_press:
        text = text.replace("PressB : 23|16@0+", "PressB : 15|16@0+")
    dbc = tmp_path / "broken.dbc"
    dbc.write_text(text)
    return dbc


def test_a_broken_message_the_binding_does_not_use_is_one_warning(tmp_path):
    binding = _binding(tmp_path, _broken_dbc(tmp_path))
    code, out, err = run_cli("demo", "--clock", "virtual", "--duration", "1.0", "--plot", "none", "--json",
                             "--binding", binding)
    assert code == 0, err
    (line,) = [w for w in err.splitlines() if w.startswith("warning:")]
    assert "message AXIS_DIAG fails cantools' strict check" in line
    assert "The signal Temperature does not fit in message AXIS_DIAG." in line
    assert abs(json.loads(out)["final_error_m"]) < 1e-3
    code, out, err = run_cli("matrix", "check", "--binding", binding)
    assert code == 0 and len([w for w in err.splitlines() if "AXIS_DIAG" in w]) == 1, err


def test_a_broken_message_the_binding_uses_is_one_error(tmp_path):
    binding = _binding(tmp_path, _broken_dbc(tmp_path, broken_press=True))
    for command in (("matrix", "check"), ("busload",), ("demo", "--clock", "virtual", "--duration", "0.1",
                                                         "--plot", "none")):
        code, _, err = run_cli(*command, "--binding", binding)
        (line,) = error_lines(err)
        assert code != 0 and "bound message CYL_PRESS fails cantools' strict check" in line, line
        assert "are overlapping in message CYL_PRESS." in line


def test_a_range_of_zero_to_zero_is_no_range(tmp_path):
    dbc = tmp_path / "zero.dbc"
    dbc.write_text(FOREIGN_DBC.read_text().replace("[0|600]", "[0.0|0.0]").replace("[0|255]", "[0|0]"))
    database = load_database(dbc)
    position, _, quality = database.get_message_by_name("CYL_POS").signals
    assert position.minimum is position.maximum is quality.minimum is quality.maximum is None
    code, out, err = run_cli("matrix", "check", "--binding", _binding(tmp_path, dbc), "--json")
    assert code == 0 and "saturate" not in err, err
    (line,) = [s for s in json.loads(out)["signals"] if s["name"] == "PistonPosition"]
    assert line["field_span"] == pytest.approx([-2**31 * 1e-6, (2**31 - 1) * 1e-6]) and line["range_ok"]
    code, out, err = run_cli("matrix", "check", "--binding", _binding(tmp_path, dbc))
    assert "no range (field -2147.48..2147.48 m) ok" in out and "unbounded" not in out


def test_units_names_the_dbc_signals_own_unit(tmp_path):
    dbc = tmp_path / "ambiguous.dbc"
    dbc.write_text(FOREIGN_DBC.read_text().replace('"kPa"', '"kPa/mbar"'))
    code, _, err = run_cli("matrix", "check", "--binding", _binding(tmp_path, dbc))
    assert code == 1 and "'kPa/mbar' is not one hydrahil converts" in error_lines(err)[0]
    units = '\n[units]\n"CYL_PRESS.PressA" = "kPa"\n"CYL_PRESS.PressB" = "kPa"\n'
    code, out, err = run_cli("matrix", "check", "--binding", _binding(tmp_path, dbc, extra=units), "--json")
    assert code == 0, err
    (line,) = [s for s in json.loads(out)["signals"] if s["name"] == "PressureA"]
    assert line["dbc_unit"] == "kPa" and line["resolution_si"] == pytest.approx(1e3)
    code, _, err = run_cli("matrix", "check", "--binding", _binding(tmp_path, dbc, extra=units + '"CYL_POS.Quality" = "1"\n'))
    (line,) = error_lines(err)
    assert code == 1 and "[units] CYL_POS.Quality is no bound signal" in line


def test_the_models_own_matrix_refuses_any_broken_message(tmp_path):
    dbc = tmp_path / "own.dbc"
    dbc.write_text(VALVE_CYLINDER.dbc.read_text().replace(
        "\nBO_ ", '\nBO_ 2047 Diagnostic: 1 Plant\n SG_ Wide : 0|16@1+ (1,0) [0|0] "" Controller\n\nBO_ ', 1))
    code, _, err = run_cli("demo", "--dbc", dbc, "--clock", "virtual", "--duration", "0.1", "--plot", "none")
    (line,) = error_lines(err)  # its messages are all built and contract-checked
    assert code != 0 and "message Diagnostic fails cantools' strict check" in line, line


def test_matrix_check_refuses_an_unknown_law_with_the_valid_names():
    for binding in (("--binding", BINDING), ("--dbc", FOREIGN_DBC)):  # with a binding or without
        code, _, err = run_cli("matrix", "check", *binding, "--law", "nosuch")
        (line,) = error_lines(err)
        assert code == 2 and "unknown law 'nosuch'" in line and "robust-pi, robust-pi-printed" in line
