"""The rest bus beside the plant: ``demo`` and ``plant`` with ``--rest-bus`` or a binding's
``[rest_bus]``; the loop keeps its contract, bad inputs are one ``error:`` line."""
from __future__ import annotations

import itertools
import json
import statistics
from pathlib import Path

import can
import pytest
from restbus_harness import DBC, HERE
from test_own_matrix import error_lines, run_cli

REPO = HERE.parents[1]
BINDING = REPO / "tests" / "data" / "foreign_cylinder_status.toml"


def _json(out: str) -> dict:
    return json.loads(out.strip().splitlines()[-1])


def _binding(tmp_path: Path, rest_bus: str) -> Path:
    """The foreign cylinder's binding with a ``[rest_bus]`` table of the test DBC."""
    text = BINDING.read_text().replace('dbc = "foreign_cylinder_status.dbc"',
                                       f'dbc = "{BINDING.parent / "foreign_cylinder_status.dbc"}"')
    path = tmp_path / "binding.toml"
    path.write_text(text + f'\n[rest_bus]\ndbc = "{DBC}"\n' + rest_bus)
    return path


def test_demo_keeps_its_contract_beside_a_rest_bus():
    argv = ["demo", "--clock", "virtual", "--duration", "2", "--plot", "none", "--json"]
    code, out, err = run_cli(*argv)
    assert code == 0, err
    alone = _json(out)
    code, out, err = run_cli(*argv, "--rest-bus", DBC)
    assert code == 0, err
    beside = _json(out)
    assert "rest bus from rest_bus.dbc: 3 nodes, 7 messages (ENGINE 2, DISPLAY 3, ECU 2)" in err
    # EngineData and EngineLoad share the plant's frame IDs 256 and 257: never the rest bus's
    assert beside["rest_bus"] == {"ENGINE": {"messages": 2, "frames_sent": 201 + 101},     # 10 and 20 ms
                                  "DISPLAY": {"messages": 3, "frames_sent": 21 + 1},       # 100 ms, on change
                                  "ECU": {"messages": 2, "frames_sent": 201 + 21}}         # 10 and 100 ms
    assert beside["fail_safe_entries"] == alone["fail_safe_entries"] == 0
    assert beside["rejected_at_plant"] == beside["rejected_at_controller"] == 0
    assert beside["plant_state"] == "running"
    assert beside["itse"] == pytest.approx(alone["itse"], rel=0.02)
    assert beside["bus_load_measured"] > alone["bus_load_measured"]


def test_plant_with_a_binding_rest_bus_sends_at_its_cycles_in_real_time(tmp_path):
    binding = _binding(tmp_path, 'ecu = ["ECU"]\n')
    channel = f"restbus-{tmp_path.name}"
    listener = can.Bus(interface="virtual", channel=channel)
    try:
        code, out, err = run_cli("plant", "-i", "virtual", "-c", channel, "--binding", binding,
                                 "--duration", "1", "--json", "--quiet")
        frames = []
        while (msg := listener.recv(0)) is not None:
            frames.append(msg)
    finally:
        listener.shutdown()
    assert code == 0, err
    summary = _json(out)
    assert set(summary["rest_bus"]) == {"ENGINE", "DISPLAY"}
    engine = [m.timestamp for m in frames if m.arbitration_id == 256 and not m.is_extended_id]
    assert 0.75 * 51 <= len(engine) <= 51, len(engine)     # 20 ms for 1 s (a loaded host skips some ticks)
    gaps = [b - a for a, b in itertools.pairwise(engine)]
    assert statistics.median(gaps) == pytest.approx(0.020, abs=0.003)
    assert not any(m.arbitration_id in (1024, 1025) and not m.is_extended_id for m in frames)  # the ECU's


@pytest.mark.parametrize(("extra", "says"), [
    (["--rest-bus", "no_such.dbc"], "DBC file not found: no_such.dbc"),
    (["--rest-bus", REPO / "dbc" / "valve_cylinder.dbc"], "nothing to send"),
    (["--rest-bus-fault", "ENGINE:drop:0:1"], "--rest-bus-fault acts on a rest-bus node"),
    (["--rest-bus", DBC, "--rest-bus-fault", "ENGINE"], "expected NODE:KIND:START:DURATION"),
    (["--rest-bus", DBC, "--rest-bus-fault", "NOBODY:drop:0:1"], "rest_bus.faults names NOBODY"),
])
def test_bad_rest_bus_options_are_one_error_line(extra, says):
    code, _, err = run_cli("demo", "--clock", "virtual", "--duration", "0.2", "--plot", "none", *extra)
    errors = error_lines(err)
    assert code != 0 and len(errors) == 1 and says in errors[0], err
    assert "Traceback" not in err


@pytest.mark.parametrize(("table", "says"), [
    ('colour = "red"\n', "[rest_bus] has unknown key(s) colour"),
    ('enabled = "yes"\n', "rest_bus.enabled must be true or false"),
    ('[rest_bus.messages.EngineData]\nhook = "no_such_module:f"\n', "cannot import no_such_module"),
    (f'[rest_bus.messages.EngineData]\nhook = "{HERE / "rest_hooks.py"}:nothing"\n', "has no function nothing"),
    (f'[rest_bus.messages.EngineData]\nhook = "{HERE / "rest_hooks.py"}:raises"\n',
     "failed at time 0: RuntimeError: sensor table missing"),
    (f'[rest_bus.messages.EngineData]\nhook = "{HERE / "rest_hooks.py"}:wrong_signal"\n',
     "returned signal(s) NoSuchSignal the message does not have"),
    ('[rest_bus.messages.EngineData]\nhook = "justaname"\n', "must be \"module:function\""),
    ('checksum = "missing_file.py:xor"\n', "hook file"),
    (f'checksum = "{HERE / "rest_hooks.py"}:request_steps"\n', "checksum hook failed: TypeError"),
    ('[rest_bus.messages.NoSuchMessage]\ncycle_ms = 10\n', "names message NoSuchMessage"),
    ('[rest_bus.messages.Gearbox]\ne2e_profile = 1\n', "e2e_profile and data_id go together"),
    ('[rest_bus.messages.Gearbox]\ne2e_profile = 4\ndata_id = 1\n', "e2e_profile must be one of 1, 2, 5"),
    ('[rest_bus.constants]\n"EngineData.Nothing" = 1\n', "EngineData.Nothing, which the DBC does not have"),
])
def test_bad_rest_bus_tables_are_one_error_line(tmp_path, table, says):
    code, _, err = run_cli("demo", "--clock", "virtual", "--duration", "0.2", "--plot", "none",
                           "--binding", _binding(tmp_path, table))
    errors = error_lines(err)
    assert code != 0 and len(errors) == 1 and says in errors[0], err
    assert "Traceback" not in err


def test_a_table_with_enabled_false_sends_no_rest_bus(tmp_path):
    code, out, err = run_cli("demo", "--clock", "virtual", "--duration", "0.2", "--plot", "none", "--json",
                             "--binding", _binding(tmp_path, "enabled = false\n"))
    assert code == 0, err
    assert "rest_bus" not in _json(out) and "rest bus" not in err


def test_a_hook_failing_during_the_run_fails_the_run(tmp_path):
    hooks = tmp_path / "late_hooks.py"
    hooks.write_text("def late(time, signals):\n    if time > 0.1:\n        raise ValueError('table ended')\n"
                     "    return {}\n")
    code, out, err = run_cli("demo", "--clock", "virtual", "--duration", "0.5", "--plot", "none", "--json",
                             "--binding", _binding(tmp_path, f'[rest_bus.messages.DisplayHeartbeat]\nhook = "{hooks}:late"\n'))
    errors = error_lines(err)
    assert code == 1 and errors == ["error: rest-bus node DISPLAY: hook of DisplayHeartbeat failed: "
                                    "ValueError: table ended"], err
    assert _json(out)["rest_bus"]["DISPLAY"]["hook_errors"] == {"DisplayHeartbeat": "ValueError: table ended"}


def test_demo_on_the_wall_clock_runs_the_rest_bus_in_one_thread():
    code, out, err = run_cli("demo", "--duration", "1", "--plot", "none", "--json", "--rest-bus", DBC)
    assert code == 0, err
    summary = _json(out)
    frames = {name: entry["frames_sent"] for name, entry in summary["rest_bus"].items()}
    nominal = {"ENGINE": 101 + 51, "DISPLAY": 11 + 1, "ECU": 101 + 11}     # 1 s of their cycles
    for name, count in nominal.items():
        assert 0.75 * count <= frames[name] <= count, (name, frames)   # a loaded host skips some ticks
    assert summary["plant_state"] == "running"


def test_a_file_that_is_no_dbc_is_one_error_line(tmp_path):
    junk = tmp_path / "junk.dbc"
    junk.write_text("BO_ garbage here\nSG_ ???\n")
    code, _, err = run_cli("demo", "--clock", "virtual", "--duration", "0.2", "--plot", "none", "--rest-bus", junk)
    errors = error_lines(err)
    assert code != 0 and len(errors) == 1 and errors[0].startswith(f"error: cannot load DBC {junk}: "), err
