"""Summaries that explain themselves: keys named by the run, none that do not apply, device blocks as tables."""
from __future__ import annotations

import json

from hydrahil.cli import main
from hydrahil.metrics.report import format_summary


def test_a_j1939_lockstep_demo_names_its_bus_load_by_its_bit_rate_and_has_no_echo(capsys):
    assert main(["demo", "--clock", "virtual", "--model", "valve-cylinder-j1939", "--link-bitrate", "250000",
                 "--duration", "0.5", "--plot", "none", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert 0.5 < summary["bus_load_250kbit_worst_case"] < 0.6          # 58.3 % (README)
    assert not [key for key in summary if "1mbit" in key or key.startswith("echo_") or "_to_echo_" in key]


def test_a_block_of_one_dict_per_device_prints_as_a_table():
    text = format_summary({"model": "valve-cylinder",
                           "devices": {"valve": {"node_id": 16, "nmt_state": "OPERATIONAL", "fault": None},
                                       "encoder": {"node_id": 17, "nmt_state": "OPERATIONAL"}}}, "demo")
    assert text.splitlines() == [
        "--- demo ---",
        "model        valve-cylinder",
        "devices      valve        encoder",
        "  node_id    16           17",
        "  nmt_state  OPERATIONAL  OPERATIONAL",
        "  fault      None         -",
    ]


def test_fail_safe_entries_before_the_first_law_step_are_counted_apart():
    from types import SimpleNamespace

    from hydrahil.commands.demo import fail_safe_before_law

    plant = SimpleNamespace(fail_safe_at=[0.010, 0.020, 1.5])
    assert fail_safe_before_law(plant, SimpleNamespace(t_ref0=0.5)) == 2
    assert fail_safe_before_law(plant, SimpleNamespace(t_ref0=None)) == 3   # the law never ran


def test_the_plant_records_when_it_entered_fail_safe():
    from hydrahil.faults import parse_fault
    from hydrahil.lockstep_run import run_lockstep
    from hydrahil.run_spec import RunSpec

    run = run_lockstep(RunSpec(duration_s=1.0, clock="virtual", faults=(parse_fault("drop:0.5:0.05"),)),
                       compiled=False)
    assert run.plant.fail_safe_entries == 1
    assert len(run.plant.fail_safe_at) == 1 and 0.5 < run.plant.fail_safe_at[0] < 0.55
    assert run.controller.t_ref0 < run.plant.fail_safe_at[0]
