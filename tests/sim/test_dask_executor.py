"""``--executor dask``: sweep, study and tune on a real dask.distributed cluster, as on the process pool.

The test starts a ``LocalCluster`` (a scheduler and two worker processes, one thread
each, on 127.0.0.1 only, no dashboard) and compares every command's output with the
process pool's.
"""
import json

import pytest

from hydrahil.cli import main

distributed = pytest.importorskip("distributed", reason="dask.distributed is not installed (extra: hydrahil[dask])")


@pytest.fixture(scope="module")
def scheduler():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  host="127.0.0.1", protocol="tcp") as cluster:
        with distributed.Client(cluster) as client:
            workers = client.scheduler_info()["workers"]
        assert len(workers) == 2 and all(address.startswith("tcp://127.0.0.1:") for address in workers)
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        yield cluster.scheduler_address


def _output(capsys, argv) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_sweep_on_dask_equals_the_process_pool(scheduler, capsys):
    argv = ["sweep", "--param", "Ps=8e6,10e6", "--jitter-us", "100", "--seeds", "2", "--duration", "0.15",
            "--csv", "none", "--plot", "none", "--chunk", "1", "--json"]
    on_pool = _output(capsys, [*argv, "--workers", "2"])
    on_dask = _output(capsys, [*argv, "--executor", "dask", "--scheduler", scheduler])
    assert on_dask["executor"] == "dask" and len(on_dask["table"]) == 4
    assert on_dask["table"] == on_pool["table"]


def test_study_on_dask_equals_the_process_pool(scheduler, capsys):
    argv = ["study", "--bitrates", "1000000,250000", "--cycles-ms", "1", "--resolutions", "1",
            "--duration", "0.15", "--plot", "none", "--json"]
    assert _output(capsys, [*argv, "--executor", "dask", "--scheduler", scheduler]) == _output(capsys, argv)


def test_tune_on_dask_equals_the_process_pool(scheduler, capsys):
    argv = ["tune", "sca", "--agents", "3", "--iterations", "2", "--seed", "4", "--points", "nominal", "--json"]
    on_pool = _output(capsys, [*argv, "--workers", "2"])
    on_dask = _output(capsys, [*argv, "--executor", "dask", "--scheduler", scheduler])
    for summary in (on_pool, on_dask):
        summary.pop("wall_s")
    assert on_dask == on_pool and on_dask["evaluations"] == 9


def test_an_unreachable_scheduler_is_one_error_line(capsys, monkeypatch):
    from hydrahil import executors
    monkeypatch.setattr(executors, "CONNECT_TIMEOUT_S", 1.0)
    argv = ["sweep", "--duration", "0.1", "--csv", "none", "--plot", "none", "--executor", "dask",
            "--scheduler", "tcp://127.0.0.1:9"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: cannot reach the dask scheduler at tcp://127.0.0.1:9")
