"""Summaries that explain themselves: keys named by the run, none that do not apply, device blocks as tables."""
from __future__ import annotations

import json

from hydrahil.cli import main
from hydrahil.metrics.report import format_summary


def test_a_j1939_lockstep_demo_names_its_bus_load_by_its_bit_rate_and_has_no_echo(capsys):
    assert main(["demo", "--clock", "virtual", "--model", "valve-cylinder-j1939", "--link-bitrate", "250000",
                 "--duration", "0.5", "--plot", "none", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert 0.4 < summary["bus_load_250kbit_worst_case"] < 0.5          # 45.3 % (README)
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
