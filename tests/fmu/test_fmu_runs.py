"""FMU plants in the other places a plant runs: worker processes, and PlantUnderTest on the wall clock."""
from __future__ import annotations

import json
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from hydrahil.errors import ConfigError
from hydrahil.lockstep_run import run_lockstep
from hydrahil.run_spec import RunSpec
from hydrahil.testing import PlantUnderTest


def final_position(spec: RunSpec) -> tuple[float, int]:
    """Final piston position [m] of ``spec``'s lockstep run, and the FMU steps taken."""
    run = run_lockstep(spec)
    return float(run.plant.trace["x"][-1]), len(run.plant.plant.step_durations)


def test_worker_processes_each_instantiate_the_fmu(cylinder_binding):
    specs = [RunSpec(binding=str(cylinder_binding()), clock="virtual", duration_s=0.2, params={"m": m})
             for m in (8.0, 20.0)]
    here = [final_position(spec) for spec in specs]
    with ProcessPoolExecutor(2) as pool:
        there = list(pool.map(final_position, specs))
    assert there == here                                  # the same numbers in a worker as here
    assert here[0][0] != here[1][0] and here[0][1] == 200  # the mass reached the FMU


def test_plant_under_test_runs_the_fmu_on_the_wall_clock(cylinder_binding, cylinder_fmu):
    with PlantUnderTest(binding=cylinder_binding(), fmu=cylinder_fmu) as hil:
        with pytest.raises(ConfigError, match="an FMU plant's are set before the run"):
            hil.at(0.1, F0=100.0)
        trace = hil.run(0.3)
        steps, stats = len(hil.node.plant.step_durations), hil.stats
    assert stats is not None and steps == stats.ticks        # one FMU step per tick
    assert 295 <= stats.ticks + stats.skipped <= 302        # 1 ms absolute deadlines (late ones skipped)
    assert np.all(trace.signal("PistonPosition") == 0.0)   # no controller: the spool stays closed
    trace.assert_never_running()


def test_a_sweep_runs_the_fmu_on_the_process_pool(capsys, cylinder_binding):
    from hydrahil.cli import main

    status = main(["sweep", "--binding", str(cylinder_binding()), "--param", "m=8,20", "--duration", "0.3",
                   "--workers", "2", "--csv", "none", "--plot", "none", "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert status == 0 and summary["executor"] == "process" and summary["compiled_loop_runs"] == 0
    rows = {row["m"]: row for row in summary["table"]}
    assert set(rows) == {8.0, 20.0} and all(row["plant_state"] == "running" for row in rows.values())
    assert rows[8.0]["itse"] != rows[20.0]["itse"]      # each worker's FMU took its own mass
    assert all(abs(row["final_error_m"]) < 1e-3 for row in rows.values())
