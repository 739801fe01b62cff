"""A sweep of an exported FMI 3.0 plant: each worker initialises once and restores its own state.

pythonfmu3's FMU gets and sets its state but does not serialise it (``canSerializeFMUState``
false), so each worker initialises it once per mass and restores that state for each run;
a copy that declares no ``canGetAndSetFMUState`` initialises every run, with one
``warning:`` line. Both give the same table to the bit. The sweep's binding is the one
``export-fmu --binding-out`` writes (the drive's own matrix, whose packing functions are
generated: the runs' specs pickle without them).
"""
from __future__ import annotations

import json

from test_fmu_saved_start import declaring

from hydrahil.cli import main
from hydrahil.plants.fmu.start import MODE_TEXT, PER_WORKER

SWEEP = ["sweep", "--param", "m=8,20", "--seeds", "3", "--duration", "0.1", "--workers", "2", "--csv", "none",
         "--plot", "none", "--json"]


def sweep(capsys, *extra: str) -> tuple[dict, list[str]]:
    """``hydrahil sweep`` with ``extra``: the summary, and the ``warning:`` lines."""
    assert main([*SWEEP, *extra]) == 0
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "error:" not in err
    return json.loads(out), [line for line in err.splitlines() if line.startswith("warning:")]


def test_a_sweep_of_an_exported_plant_restores_each_workers_state(capsys, tmp_path):
    fmu, binding = tmp_path / "plant.fmu", tmp_path / "plant.toml"
    assert main(["export-fmu", "--model", "valve-cylinder", "-o", str(fmu), "--binding-out", str(binding)]) == 0
    capsys.readouterr()
    restored, warnings = sweep(capsys, "--binding", str(binding))
    assert not warnings and restored["fmu_start"]["mode"] == MODE_TEXT[PER_WORKER]
    assert restored["fmu_start"]["run_start_ms"] < restored["fmu_start"]["fresh_start_ms"]

    fresh_fmu = declaring(fmu, tmp_path / "fresh.fmu", canGetAndSetFMUState="false")
    fresh, warnings = sweep(capsys, "--binding", str(binding), "--fmu", str(fresh_fmu))
    assert len(warnings) == 1 and "cannot get and set its state (canGetAndSetFMUState is false)" in warnings[0]
    assert len(fresh["table"]) == 6 and len({row["itse"] for row in fresh["table"]}) == 2
    assert restored["table"] == fresh["table"]
