"""The deployment-price study: small sweeps, real lockstep runs, and ``hydrahil study``."""
import json
from concurrent.futures import ThreadPoolExecutor

import pytest
from pngcheck import assert_drawn_png

from hydrahil import study
from hydrahil.cli import main


def test_fast_bus_is_close_to_ideal_and_slow_bus_is_flagged():
    points = [study.StudyPoint(1_000_000, 1.0, 1.0, base=study.study_spec(duration_s=0.6)),
              study.StudyPoint(125_000, 1.0, 1.0, base=study.study_spec(duration_s=0.6))]
    with ThreadPoolExecutor(max_workers=1) as pool:  # any concurrent.futures executor
        fast, slow = study.run_study(points, executor=pool)
    assert fast.stable and 1.0 <= fast.itse_ratio < 1.5
    assert 0.2 < fast.bus_load < 0.5
    assert not slow.stable and "exceeds the bus" in slow.note
    table = study.format_table([fast, slow])
    assert "UNSTABLE" in table and table.count("\n") == 2


def test_coarse_resolution_costs_more_than_the_dbc_resolution():
    points = [study.StudyPoint(1_000_000, 1.0, 1.0, base=study.study_spec(duration_s=0.6)),
              study.StudyPoint(1_000_000, 1.0, 1000.0, base=study.study_spec(duration_s=0.6))]
    with ThreadPoolExecutor(max_workers=1) as pool:
        fine, coarse = study.run_study(points, executor=pool)
    assert coarse.itse_ratio > fine.itse_ratio


def _no_constant(name):
    raise AssertionError(f"{name} in JSON output")


def test_study_command_prints_the_sweep_and_draws_its_png(tmp_path, capsys):
    png = tmp_path / "study.png"
    assert main(["study", "--bitrates", "1000000,125000", "--cycles-ms", "1", "--resolutions", "1",
                 "--duration", "0.3", "--plot", str(png), "--json"]) == 0
    points = json.loads(capsys.readouterr().out, parse_constant=_no_constant)["points"]   # strict JSON
    assert [(p["bitrate"], p["cycle_ms"], p["resolution"]) for p in points] == [(1_000_000, 1.0, 1.0),
                                                                              (125_000, 1.0, 1.0)]
    fast, slow = points
    assert fast["stable"] and 1.0 <= fast["itse_ratio"] < 1.5
    assert fast["itse_ratio"] == pytest.approx(fast["itse_can"] / fast["itse_ideal"])
    assert not slow["stable"] and "exceeds the bus" in slow["note"]
    assert_drawn_png(png)
    # The text table: one row per point, the unstable one marked.
    assert main(["study", "--bitrates", "1000000,125000", "--cycles-ms", "1", "--resolutions", "1",
                 "--duration", "0.3", "--plot", "none"]) == 0
    table = capsys.readouterr().out
    assert "UNSTABLE" in table and "2 points, 1 unstable" in table
