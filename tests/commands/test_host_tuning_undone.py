"""Every real-time command gives the host back as it found it: run in-process (``hydrahil.cli.main``,
as a test harness or a notebook does), the collector is enabled and unfrozen again after the run."""
import gc
import uuid

import pytest

from hydrahil.cli import main

RUNS = {
    "plant": ["plant"],
    "controller": ["controller"],
    "plant beside a rest bus": ["plant", "--rest-bus", "dbc/valve_cylinder.dbc"],
    "plant of split devices": ["plant", "--binding", "tests/data/foreign_cylinder_split.toml"],
    "CANopen devices": ["plant", "--device", "cia408"],
    "machine emulator": ["plant", "--machine", "excavator"],
}


@pytest.mark.parametrize("argv", RUNS.values(), ids=RUNS.keys())
def test_the_collector_is_enabled_again_after_a_real_time_run(argv, capsys):
    gc.enable()
    main([*argv, "-i", "virtual", "-c", f"host-undone-{uuid.uuid4().hex}", "--duration", "0.3", "--quiet"])
    capsys.readouterr()
    assert gc.isenabled() and gc.get_freeze_count() == 0
