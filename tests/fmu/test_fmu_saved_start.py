"""A sweep's FMU plants start from one saved initialised state, and a run restored from it is a fresh run.

The C cylinder can get, set and serialise its state: a sweep initialises it once per parameter
set in the main process and the workers restore the serialised bytes. Copies of it that
declare less fall back: without ``canSerializeFMUstate`` each worker initialises once and
restores its own state; without ``canGetAndSetFMUstate`` every run initialises it, with one
``warning:`` line. All three give the same table to the bit (three runs of each mass on two workers: a worker restores
an instance that ran a run before).
"""
from __future__ import annotations

import json
import pickle
import zipfile
from pathlib import Path

import numpy as np
import pytest
from test_fmu_checks import rezipped

from hydrahil.cli import main
from hydrahil.lockstep_run import run_lockstep
from hydrahil.plants.fmu import start as start_module
from hydrahil.plants.fmu.instance import FmuInstance
from hydrahil.plants.fmu.start import MODE_TEXT, PER_WORKER, SERIALIZED
from hydrahil.run_spec import RunSpec
from hydrahil.study import release_fmu_plant
from hydrahil.sweep import saved_start_base

SWEEP = ["sweep", "--param", "m=8,20", "--seeds", "3", "--duration", "0.2", "--csv", "none", "--plot", "none",
         "--json"]


def traces(spec: RunSpec) -> tuple[np.ndarray, np.ndarray, float]:
    """The plant's and the controller's trace of ``spec``'s lockstep run, its plant closed after,
    and the time the FMU plant took to start [s]."""
    run = run_lockstep(spec)
    start_s = run.plant.plant.start_s
    release_fmu_plant(run)
    return run.plant.trace.to_numpy(), run.controller.trace.to_numpy(), start_s


def no_warning(line: str) -> None:
    raise AssertionError(f"unexpected warning: {line}")


@pytest.mark.parametrize("extra", ["", 'interface = "model-exchange"'])
def test_a_run_restored_from_the_saved_state_equals_a_fresh_run(cylinder_binding, monkeypatch, extra):
    fresh = RunSpec(binding=str(cylinder_binding(extra)), clock="virtual", duration_s=0.2, params={"m": 8.0})
    base, start = saved_start_base(fresh, [()], no_warning)
    assert start is not None and start.mode == SERIALIZED and len(start.serialized) == 1
    *expected, _ = traces(fresh)
    initialised = []
    initialise = FmuInstance._initialise
    monkeypatch.setattr(FmuInstance, "_initialise",
                        lambda *args, **kwargs: initialised.append(args) or initialise(*args, **kwargs))
    *restored, _ = traces(base)                  # an instance of this process restored to the saved state
    *again, _ = traces(base)                     # the instance that ran the run before, restored
    assert not initialised
    # as a worker process does: the pickled start, no ready instance, the serialised state restored
    # into an instance that is never initialised
    monkeypatch.setattr(start_module, "_ready", {})
    monkeypatch.setattr(FmuInstance, "_initialise", lambda *_: pytest.fail("initialised"))
    *elsewhere, _ = traces(pickle.loads(pickle.dumps(base)))
    for trace in (restored, again, elsewhere):
        assert all(np.array_equal(ours, theirs) for ours, theirs in zip(trace, expected, strict=True))
    assert np.ptp(expected[0][:, 1]) > 0.01   # the piston moved


def declaring(fmu: Path, target: Path, **capabilities: str) -> Path:
    """A copy of ``fmu`` whose modelDescription declares ``capabilities`` (attribute -> "true"/"false")."""
    with zipfile.ZipFile(fmu) as source:
        text = source.read("modelDescription.xml").decode()
    for name, value in capabilities.items():
        assert f'{name}="true"' in text
        text = text.replace(f'{name}="true"', f'{name}="{value}"')
    return rezipped(fmu, target, replace={"modelDescription.xml": text.encode()})


def sweep(capsys, binding: Path, *extra: str) -> tuple[dict, list[str]]:
    """``hydrahil sweep`` of the binding: the summary, and the ``warning:`` lines."""
    assert main([*SWEEP, "--binding", str(binding), *extra]) == 0
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "error:" not in err
    return json.loads(out), [line for line in err.splitlines() if line.startswith("warning:")]


def test_every_mode_of_start_gives_the_same_sweep(capsys, cylinder_binding, cylinder_fmu, tmp_path):
    serialized, warnings = sweep(capsys, cylinder_binding(), "--workers", "2")
    assert not warnings and serialized["fmu_start"]["mode"] == MODE_TEXT[SERIALIZED]
    start = serialized["fmu_start"]
    assert start["saved_per_run_ms"] == pytest.approx(start["fresh_start_ms"] - start["run_start_ms"])
    assert start["run_start_ms"] < start["fresh_start_ms"]

    own = declaring(cylinder_fmu, tmp_path / "own.fmu", canSerializeFMUstate="false")
    per_worker, warnings = sweep(capsys, cylinder_binding(fmu=own, name="own.toml"), "--workers", "2")
    assert not warnings and per_worker["fmu_start"]["mode"] == MODE_TEXT[PER_WORKER]

    none = declaring(cylinder_fmu, tmp_path / "none.fmu", canGetAndSetFMUstate="false", canSerializeFMUstate="false")
    fresh, warnings = sweep(capsys, cylinder_binding(fmu=none, name="none.toml"), "--workers", "2")
    assert len(warnings) == 1 and "cannot get and set its state (canGetAndSetFMUstate is false)" in warnings[0]
    assert fresh["fmu_start"] == {"mode": "every run instantiates and initialises the FMU",
                                  "run_start_ms": fresh["fmu_start"]["run_start_ms"]}

    assert len(fresh["table"]) == 6 and len({row["itse"] for row in fresh["table"]}) == 2   # two masses
    assert serialized["table"] == per_worker["table"] == fresh["table"]


def test_a_sweep_runs_the_fmu_on_dask(capsys, cylinder_binding):
    """A local dask cluster of two worker processes: each instantiates the FMU and restores the
    serialised state; the table is the process pool's."""
    distributed = pytest.importorskip("distributed")
    binding = cylinder_binding()
    pool, _ = sweep(capsys, binding, "--workers", "2")
    with distributed.Client(processes=True, n_workers=2, threads_per_worker=1, dashboard_address=None) as client:
        on_dask, warnings = sweep(capsys, binding, "--executor", "dask", "--scheduler", client.scheduler.address)
    assert not warnings and on_dask["executor"] == "dask"
    assert on_dask["fmu_start"]["mode"] == MODE_TEXT[SERIALIZED]
    assert on_dask["table"] == pool["table"]
