"""``hydrahil study --fmu``: the deployment-price study with the C cylinder FMU as the plant.

The FMU has the book's parameters, so over a fast bus its loop costs what the native drive's
does against the ideal sampled loop of the drive's own model. What only the drive's own matrix
has (another of its matrices, its resolution variants) is one ``error:`` line.
"""
from __future__ import annotations

import json
import re

import pytest
from test_fmu_checks import one_error

from hydrahil.cli import main

STUDY = ["study", "--bitrates", "250000,1000000", "--cycles-ms", "2", "--resolutions", "1", "--duration", "0.3",
         "--plot", "none", "--json"]


def study(capsys, *extra: str) -> list[dict]:
    """The points of ``hydrahil study`` with ``extra`` options."""
    assert main([*STUDY, *extra]) == 0
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "error:" not in err and "warning:" not in err
    return json.loads(out)["points"]


def test_study_runs_the_fmu_plant_on_the_process_pool(capsys, cylinder_binding, cylinder_fmu, tmp_path):
    binding = cylinder_binding(fmu=tmp_path / "absent.fmu")  # --fmu names the file the table does not
    points = study(capsys, "--binding", str(binding), "--fmu", str(cylinder_fmu), "--workers", "2")
    assert [p["bitrate"] for p in points] == [250_000, 1_000_000]
    assert all(p["matrix"] == "foreign_cylinder.dbc" and p["stable"] for p in points)
    fast = points[1]
    assert 1.0 <= fast["itse_ratio"] < 1.2     # measured 1.03 at 2 ms: the FMU is the book's drive
    assert points[0]["bus_load"] > 3 * fast["bus_load"]


def test_study_runs_the_fmu_plant_on_dask(capsys, cylinder_binding):
    distributed = pytest.importorskip("distributed")
    binding = str(cylinder_binding(extra='interface = "model-exchange"'))
    here = study(capsys, "--binding", binding, "--fmu-solver", "cvode", "--workers", "2")
    with distributed.Client(processes=True, n_workers=2, threads_per_worker=1, dashboard_address=None) as client:
        there = study(capsys, "--binding", binding, "--fmu-solver", "cvode", "--executor", "dask",
                      "--scheduler", client.scheduler.address)
    assert there == here and all(p["stable"] for p in there)


@pytest.mark.parametrize(("extra", "says"), [
    (["--dbc", "dbc/valve_cylinder_j1939.dbc"], r"--dbc chooses one of the drive's own matrices; with --binding"),
    (["--resolutions", "1,10"], r"--resolutions varies the drive's own matrix; with --binding"),
])
def test_a_native_only_study_option_with_an_fmu_is_one_error(capsys, cylinder_binding, extra, says):
    status = main([*STUDY, "--binding", str(cylinder_binding()), *extra])
    out, err = capsys.readouterr()
    assert status != 0 and not out
    assert re.search(says, one_error(err)), err


def test_an_fmu_without_a_binding_is_one_error(capsys, cylinder_fmu):
    status = main([*STUDY, "--fmu", str(cylinder_fmu)])
    out, err = capsys.readouterr()
    assert status != 0 and not out
    assert "give --binding B.toml" in one_error(err)
