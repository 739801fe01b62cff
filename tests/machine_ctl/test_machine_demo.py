"""``demo --machine``: the emulated excavator and tractor, two joysticks and the machine controller
in lockstep on a 250 kbit/s link; the reactions to each fault that docs/safety.md gives."""
import json
import re

import numpy as np
import pytest

from hydrahil import cli
from hydrahil.bus import j1939_diagnostics as dm
from hydrahil.devices import aux_valve as av
from hydrahil.devices.pump_controller import PUMP_FLOW_DTC
from hydrahil.errors import ConfigError
from hydrahil.machine import controller_laws as laws
from hydrahil.machine import controller_profiles as profiles
from hydrahil.machine.demo import build_machine_demo, parse_timed_fault, run_machine_lockstep
from hydrahil.machine.demo_run import run_machine_demo
from hydrahil.machine.demo_summary import machine_summary


@pytest.fixture(scope="module")
def nominal():
    return run_machine_demo("excavator", "closed-loop", lockstep=True)


def _events(summary, function):
    """(time [s], text) of the controller's events about ``function``."""
    out = []
    for line in summary["controller_events"]:
        t, name, text = re.match(r"([\d.]+) s (\w+): (.*)", line).groups()
        if name == function:
            out.append((float(t), text))
    return out


def test_closed_loop_digging_cycle_tracks_and_prices_the_bus(nominal):
    functions = nominal["functions"]
    for name, rms, largest in (("boom", 5, 15), ("arm", 8, 25), ("bucket", 5, 15), ("swing", 12, 35)):
        assert functions[name]["rms_error_milli"] < rms and functions[name]["max_error_milli"] < largest, name
        assert 1.0 < functions[name]["itse_can_to_ideal"] < 50.0, name      # the bus costs, within bounds
        assert functions[name]["limited_s"] > 0.5, name                      # the cycle asks more than the pump has
    assert 380 < nominal["pump_flow_l_min_max"] < 400 and nominal["pump_flow_limited_s"] > 1.0
    assert 300 < nominal["pump_pressure_bar_max"] < 390
    assert 0.3 < nominal["bus_load_mean"] < nominal["bus_load_max_100ms"] < 0.7
    counts = nominal["controller"]
    assert counts["held_integrator_ticks"] >= counts["scaled_ticks"] > 100   # no wind-up while scaled
    assert counts["dtc_blocks"] == counts["timeouts_seen"] == counts["stale_blocks"] == 0
    assert all(v["timeouts"] == 0 and v["dtcs"] == "-" for v in nominal["valves"].values())


def test_stuck_spool_blocks_its_function_until_the_dtc_clears():
    summary = run_machine_demo("excavator", "closed-loop", True, ["stuck-spool:boom@4-6"])
    spn, fmi = dm.section_spn_fmi(0, av.FAULT_KINDS["stuck-spool"])
    (t_block, blocked), (t_free, freed) = _events(summary, "boom")
    assert f"SPN {spn} FMI {fmi} active: section blocked" in blocked and 4.0 < t_block < 4.04
    assert "clear" in freed and 6.0 < t_free < 6.04
    assert summary["controller"]["dtc_blocks"] == summary["controller"]["dtc_releases"] == 1


def test_lost_commands_time_the_section_out_and_block_unlatches_it():
    summary = run_machine_demo("excavator", "closed-loop", True, ["lost-command:arm@8.6-9.0"])
    (t_seen, seen), (t_back, back) = _events(summary, "arm")
    assert "command timeout" in seen and 8.85 < t_seen < 8.97       # 250 ms without a command, then its AV01EF
    assert "unlatched" in back and 9.0 < t_back < 9.15              # the first block after the loss unlatches it
    assert summary["valves"]["valve-1"]["timeouts"] == 1 and not summary["valves"]["valve-1"]["latched"]
    assert summary["controller"]["timeouts_unlatched"] == 1 and summary["valves"]["valve-1"]["exit_code"] == 0


def test_leaking_compensator_blocks_its_function():
    summary = run_machine_demo("excavator", "closed-loop", True, ["leaking-compensator:bucket@2-4"])
    spn, fmi = dm.section_spn_fmi(2, av.FAULT_KINDS["leaking-compensator"])
    (t_block, blocked), (t_free, _) = _events(summary, "bucket")
    assert f"SPN {spn} FMI {fmi} active" in blocked and 2.0 < t_block < 2.04 and 4.0 < t_free < 4.04


def test_pump_at_its_limit_scales_every_command_to_what_it_delivers(nominal):
    demo = run_machine_lockstep(build_machine_demo("excavator", "closed-loop", [parse_timed_fault("pump-at-limit@3-8",
                                                                                                  "excavator")]))
    summary = machine_summary(demo, with_ideal=False)
    record, flows = demo.controller.record, laws.rated_flows(demo.emulator.plant.params)
    t = np.array(record["t"]) + demo.controller.start_time
    demand = sum(np.abs(record[f"{n}_command"]) / 100 * flows[n][0] for n in flows)   # ~ extend flows [l/min]
    at_limit = (t > 3.5) & (t < 8.0)
    assert demand[at_limit].max() < 0.5 * laws.pump_flow_l_min(demo.emulator.plant.params) * 1.1
    (t_seen, seen), (t_clear, _) = _events(summary, "pump")
    assert f"SPN {PUMP_FLOW_DTC[0]} FMI {PUMP_FLOW_DTC[1]} active" in seen and 3.0 < t_seen < 3.04
    assert 8.0 < t_clear < 8.04 and summary["controller"]["pump_dtcs"] == 1
    assert summary["scaled_s"] > nominal["scaled_s"] + 1.0
    assert summary["controller"]["held_integrator_ticks"] > nominal["controller"]["held_integrator_ticks"] + 50
    assert summary["controller"]["dtc_blocks"] == 0


def test_operator_mode_on_the_tractor_through_the_cli(tmp_path, capsys):
    png = tmp_path / "tractor.png"
    code = cli.main(["demo", "--machine", "tractor", "--mode", "operator", "--lockstep", "--json",
                     "--plot", str(png)])
    summary = json.loads(capsys.readouterr().out)
    assert code == 0 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for name in ("lift", "tilt", "top_link"):
        assert summary["functions"][name]["rms_error_milli"] < 3.0, name   # the bus against no bus, same levers
    assert summary["functions"]["fan"]["rms_error_milli"] is None          # a speed function: no position
    assert summary["controller"]["commands_sent"] > 100 and summary["mode"] == "operator"


def test_shipped_operator_profiles_are_the_cycles():
    for preset in profiles.PRESET_CYCLES:
        for side in profiles.SIDES:
            assert profiles.profile_path(preset, side).read_text() == profiles.shipped_text(preset, side)
    assert profiles.lever(0.0) == 0.0 and profiles.lever(-100.0) == -100.0 and profiles.lever(50.0) == 52.5


@pytest.mark.parametrize(("text", "message"), [
    ("stuck-spool:wheel", "no function 'wheel'"),
    ("stuck-spool:boom@x", "after @ give START_S"),
    ("stuck-spool:boom@5-2", "need 0 <= start < end"),
    ("melt:boom", "no machine fault 'melt'"),
])
def test_bad_machine_faults_are_one_error_each(text, message, capsys):
    with pytest.raises(ConfigError, match=re.escape(message)):
        parse_timed_fault(text, "excavator")
    assert cli.main(["demo", "--machine", "excavator", "--lockstep", "--fault", text]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and message in err[0]


def test_real_time_on_the_virtual_bus_tracks_and_reports_the_machines_tick_lateness():
    summary = run_machine_demo("excavator", "closed-loop", lockstep=False, duration_s=4.0)
    assert summary["clock"] == "realtime" and summary["controller"]["commands_sent"] > 100
    assert summary["functions"]["arm"]["rms_error_milli"] < 15.0           # the dig, over a loaded host's bus
    assert summary["machine_tick_lateness_p50_us"] < summary["machine_tick_lateness_p99_us"]
    assert summary["controller"]["timeouts_seen"] == summary["controller"]["dtc_blocks"] == 0
    assert 0.2 < summary["bus_load_mean"] < 0.7
