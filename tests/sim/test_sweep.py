"""``hydrahil sweep``: each run as the same run alone, the same table however it is split."""
import csv
import io
import json
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest
from pngcheck import assert_drawn_png

from hydrahil import sweep
from hydrahil.cli import main
from hydrahil.lockstep_run import run_lockstep
from hydrahil.run_spec import LinkSpec, RunSpec

FAULT = "drop:0.05:0.02:sender=controller"


def _sweep_json(capsys, *argv) -> tuple[dict, str]:
    assert main(["sweep", *argv, "--json"]) == 0
    out, err = capsys.readouterr()
    return json.loads(out), err


def test_a_sweep_run_equals_the_demo_run_with_its_seed_to_the_bit(tmp_path, capsys):
    out, _ = _sweep_json(capsys, "--param", "Ps=8e6,10e6", "--fault", "none", "--fault", FAULT,
                      "--jitter-us", "40", "--duration", "0.15", "--workers", "1",
                      "--csv", str(tmp_path / "s.csv"), "--plot", "none")
    rows = out["table"]
    assert [(r["Ps"], r["fault"]) for r in rows] == [(8e6, "none"), (8e6, FAULT), (10e6, "none"), (10e6, FAULT)]
    assert len({r["seed"] for r in rows}) == 4
    for row in (rows[1], rows[2]):
        demo = ["demo", "--clock", "virtual", "--seed", str(row["seed"]), "--param", f"Ps={row['Ps']}",
                "--jitter-us", "40", "--duration", "0.15", "--plot", "none", "--json"]
        assert main(demo + (["--fault", FAULT] if row["fault"] != "none" else [])) == 0
        alone = json.loads(capsys.readouterr().out)
        for key in ("itse", "mse_mm2", "overshoot_pct"):
            assert row[key] == alone[key], key  # equal, not approximately
        assert row["fail_safe_entries"] == alone["fail_safe_entries"]


def test_a_sweep_run_on_its_own_cycle_equals_the_run_spec_run():
    run = sweep.sweep_runs([{"m": 30.0}], [()], [500_000], [2.0], 1, root_seed=7, duration_s=0.15,
                           link={"jitter_s": 200e-6})[0]
    row = sweep.run_one(run).row
    spec = RunSpec(params={"m": 30.0}, duration_s=0.15, trigger="cycle", cycle_s=2e-3, timeout_cycles=6,
                   clock="virtual", link=LinkSpec(500_000, seed=run.seed, jitter_s=200e-6))
    from hydrahil.metrics.report import tracking_summary
    alone = tracking_summary(run_lockstep(spec, compiled=False).controller, horizon_s=0.15)
    assert row["itse"] == alone["itse"] and row["mse_mm2"] == alone["mse_mm2"]


def test_seeds_are_seed_sequence_children_by_run_index():
    seeds = sweep.run_seeds(5, 6)
    assert seeds[:3] == sweep.run_seeds(5, 3)
    child = np.random.SeedSequence(5, spawn_key=(4,))
    assert seeds[4] == int(child.generate_state(1, np.uint32)[0])
    assert len(set(seeds)) == 6 and sweep.run_seeds(6, 1) != seeds[:1]


def _jittered_runs():
    link = {"jitter_s": 300e-6}
    return sweep.sweep_runs([{}], [()], [1_000_000], [None], 5, root_seed=3, duration_s=0.15, link=link)


def test_the_table_is_the_same_however_the_sweep_is_split():
    runs = _jittered_runs()
    with ThreadPoolExecutor(1) as one:
        alone = [r.row for r in sweep.run_sweep(runs, one, chunk=1)]
    with ProcessPoolExecutor(2) as two:
        split = [r.row for r in sweep.run_sweep(runs, two, chunk=1)]
        chunked = [r.row for r in sweep.run_sweep(runs, two, chunk=3)]
    assert alone == split == chunked
    assert len({row["itse"] for row in alone}) == len(runs)  # the seeds matter: every run differs


def test_the_grid_is_the_162_parameter_sets():
    sets = sweep.parameter_sets(True, {"x0": (0.0,)})
    assert len(sets) == 162 and len({tuple(s.items()) for s in sets}) == 162
    assert set(sets[0]) == {*sweep.GRID_PARAMETERS, "x0"}
    assert len(sweep.parameter_sets(False, {"Ps": (7e6, 9e6), "m": (20.0, 30.0, 40.0)})) == 6


def test_sweep_writes_csv_json_with_null_and_png_and_shows_an_eta(tmp_path, capsys):
    table, png = tmp_path / "sweep.csv", tmp_path / "sweep.png"
    out, err = _sweep_json(capsys, "--bitrates", "1000000,125000", "--duration", "0.3", "--workers", "2",
                           "--csv", str(table), "--plot", str(png))
    assert "2/2 runs" in err and "ETA" in err
    fast, slow = out["table"]
    assert fast["stable"] and not slow["stable"] and slow["settling_time_s"] is None  # inf -> null
    assert out["runs"] == 2 and out["simulated_s"] == pytest.approx(0.6)
    assert out["aggregate_realtime_factor"] > 0 and "per run" in out["goal_note"]
    rows = list(csv.DictReader(io.StringIO(table.read_text())))
    assert [int(r["bitrate"]) for r in rows] == [1_000_000, 125_000] and float(rows[0]["itse"]) == fast["itse"]
    assert_drawn_png(png)


@pytest.mark.parametrize("argv, message", [
    (["--param", "Ps"], "NAME=V1,V2"),
    (["--param", "Ps=1,x"], "not a number"),
    (["--grid", "--param", "m=20"], "the grid varies it already"),
    (["--fault", "drop:zero:1"], "fault"),
    (["--executor", "dask"], "--scheduler ADDRESS"),
    (["--scheduler", "tcp://127.0.0.1:1"], "--executor dask only"),
])
def test_bad_sweep_input_is_one_error_line(argv, message, capsys):
    assert main(["sweep", *argv, "--duration", "0.1", "--csv", "none", "--plot", "none"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and message in err[0]


@pytest.mark.parametrize("command", [["sweep", "--csv", "none", "--plot", "none"],
                                     ["study", "--bitrates", "1000000", "--plot", "none"],
                                     ["tune", "sca", "--iterations", "1"]])
def test_dask_without_the_extra_says_how_to_install_it(command, monkeypatch, capsys):
    monkeypatch.setitem(__import__("sys").modules, "dask.distributed", None)  # import fails
    argv = [*command, "--executor", "dask", "--scheduler", "tcp://127.0.0.1:8786"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and 'pip install "hydrahil[dask]"' in err[0]
