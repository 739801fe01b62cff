"""The compiled plant kernels against their Python path: identical states, frames and
recordings; fallbacks with one warning; a disk cache that outlives the process."""
import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from hydrahil import jit
from hydrahil.bus.link import CanLink
from hydrahil.commands.common import frame_logger
from hydrahil.nodes.factory import build_controller_node, build_plant_node
from hydrahil.plants.arm2 import Arm2Plant
from hydrahil.plants.base import PlantDiverged
from hydrahil.plants.eha import EHAParams, EHAPlant
from hydrahil.plants.pump_cylinder import PumpCylinderParams, PumpCylinderPlant
from hydrahil.plants.valve_cylinder import ADVANCE_HELD, ValveCylinderParams, ValveCylinderPlant
from hydrahil.runtime.lockstep import drive_nodes

ROOT = Path(__file__).resolve().parents[2]
numba = pytest.importorskip("numba")




def _valve(k, x):
    return {"ValveCommand": 3e4 * (0.25 - x) + 40.0 * math.sin(k / 30.0)}


def _voltage(k, x):
    return {"ValveVoltage": 200.0 * (0.25 - x) + 4.0 * math.sin(k / 25.0) + (12.0 if (k // 700) % 2 else 0.0)}


def _speed(k, x):
    square = 1500.0 if (k // 900) % 2 else -1500.0
    return {"MotorSpeedCommand": 2e4 * (0.05 - x) + 600.0 * math.sin(k / 40.0) + square}


def _trajectory(make_plant=lambda: ValveCylinderPlant(x0=0.1), command=_valve, steps=1500):
    """Every state, substep count and end-stop flag of a plant under a moving command."""
    plant = make_plant()
    rows = []
    for k in range(steps):
        plant.apply_command(command(k, plant.state[0]))
        plant.advance(1e-3)
        rows.append((*plant.state, plant.substeps_used, plant.end_stop))
    return rows


CASES = {
    "valve-table1": (lambda: ValveCylinderPlant(x0=0.1), _valve),
    "valve-spool-lag": (lambda: ValveCylinderPlant(ValveCylinderParams(tau_v=2e-3), x0=0.1), _valve),
    "valve-leakage-no-spring": (lambda: ValveCylinderPlant(ValveCylinderParams(k=0.0, Cl=1e-12), x0=0.1), _valve),
    "valve-end-stops": (lambda: ValveCylinderPlant(ValveCylinderParams(k=0.0)),
                        lambda k, x: {"ValveCommand": 100.0 if (k // 400) % 2 else -100.0}),
    "eha": (lambda: EHAPlant(x0=0.1), _voltage),
    "eha-load-no-spring": (lambda: EHAPlant(EHAParams(k=0.0, FL=500.0), x0=0.2), _voltage),
    "eha-end-stops": (lambda: EHAPlant(EHAParams(k=0.0), x0=0.1),
                      lambda k, x: {"ValveVoltage": 10.0 if (k // 600) % 2 == 0 else -10.0}),
    "pump": (lambda: PumpCylinderPlant(), _speed),
    "pump-motor-lag-relief": (lambda: PumpCylinderPlant(PumpCylinderParams(tau_m=5e-3, p_relief=40e5, F0=2e3),
                                                        x0=-0.1), _speed),
    "pump-end-stops": (lambda: PumpCylinderPlant(x0=0.1),
                       lambda k, x: {"MotorSpeedCommand": 1500.0 if k < 1000 else -1500.0}),
    "arm2": (lambda: Arm2Plant(x0=(0.5, -0.4)), lambda k, x: {
        "ValveCommand1": 300.0 * (0.8 - x) + 30.0 * math.sin(k / 50.0),
        "ValveCommand2": 80.0 if (k // 500) % 2 else -80.0}),
    "arm2-end-stops": (lambda: Arm2Plant(x0=2.0), lambda k, x: {
        "ValveCommand1": 100.0 if (k // 500) % 2 == 0 else -100.0, "ValveCommand2": 100.0}),
}


@pytest.mark.parametrize("case", CASES)
def test_compiled_and_python_paths_give_identical_states(kernel_path, case):
    make_plant, command = CASES[case]
    kernel_path(False)
    python = _trajectory(make_plant, command)
    kernel_path(True)
    compiled = _trajectory(make_plant, command)
    assert compiled == python  # bit for bit, substep counts and end-stop flags too
    if case.endswith("end-stops"):
        assert sum(row[-1] for row in python) > 100


def _recorded_run(path, compiled, kernel_path):
    kernel_path(compiled)
    plant = build_plant_node()
    controller = build_controller_node(reference="step:0.1")
    with frame_logger(str(path)) as logger:
        drive_nodes({"plant": plant, "controller": controller},
                     CanLink(1_000_000, seed=3, jitter_s=2e-5, drop=0.01), 0.4, logger=logger)
    return plant.trace.to_numpy().copy(), path.read_bytes()


def test_lockstep_recordings_are_byte_identical_on_both_paths(tmp_path, kernel_path):
    trace_py, log_py = _recorded_run(tmp_path / "python.log", False, kernel_path)
    trace_jit, log_jit = _recorded_run(tmp_path / "compiled.log", True, kernel_path)
    assert len(log_py) > 20000
    assert log_jit == log_py
    assert trace_jit.tobytes() == trace_py.tobytes()


def test_a_failed_compilation_warns_once_and_runs_the_python_path(monkeypatch, capsys, kernel_path):
    kernel_path(False)
    expected = _trajectory(steps=200)

    def broken(fn, signature):
        raise numba.core.errors.TypingError("no typing for this")

    monkeypatch.setenv(jit.ENV, "1")
    monkeypatch.setenv(jit.AFTER_ENV, "0")
    monkeypatch.setattr(jit, "_compile", broken)
    monkeypatch.setattr(jit, "_warned", False)
    jit.reset_kernels()
    assert _trajectory(steps=200) == expected
    assert not ADVANCE_HELD.compiled
    err = capsys.readouterr().err
    assert err.count("warning:") == 1 and "TypingError" in err and "Traceback" not in err


def test_an_error_inside_the_compiled_call_falls_back_once(monkeypatch, capsys, kernel_path):
    kernel_path(False)
    expected = _trajectory(steps=50)
    kernel_path(True)
    monkeypatch.setattr(jit, "_warned", False)

    def failing(*args):
        raise TypeError("No matching definition for argument type(s)")

    monkeypatch.setattr(ADVANCE_HELD, "_impl", failing)
    assert _trajectory(steps=50) == expected
    assert ADVANCE_HELD._impl is ADVANCE_HELD.pure
    err = capsys.readouterr().err
    assert err.count("warning:") == 1 and "Traceback" not in err


def test_the_python_path_on_request_warns_nothing(monkeypatch, capsys, kernel_path):
    monkeypatch.setattr(jit, "_warned", False)
    kernel_path(False)
    _trajectory(steps=10)
    assert capsys.readouterr().err == ""


def test_cache_dir_falls_back_to_the_temporary_directory(monkeypatch, tmp_path):
    blocker = tmp_path / "not-a-directory"
    blocker.write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    import tempfile
    monkeypatch.setattr(tempfile, "tempdir", None)
    directory = jit.cache_dir()
    assert directory is not None and directory.is_dir()
    assert directory.parent == tmp_path / "tmp"


PROBE = textwrap.dedent("""
    import json, sys
    from hydrahil.plants.valve_cylinder import ADVANCE_HELD, ValveCylinderPlant
    plant = ValveCylinderPlant(x0=0.2)
    plant.apply_command({"ValveCommand": 30.0})
    for _ in range(100):
        plant.advance(1e-3)
    numba_loaded = "numba" in sys.modules
    stats = ADVANCE_HELD.resolve().stats if ADVANCE_HELD.compiled else None
    print(json.dumps({"compiled": ADVANCE_HELD.compiled, "state": plant.state, "numba_loaded": numba_loaded,
                      "hits": sum(stats.cache_hits.values()) if stats else None,
                      "misses": sum(stats.cache_misses.values()) if stats else None}))
""")


def _probe(env_changes: dict, tmp_path) -> tuple[dict, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", jit.ENV)}
    env.update(PYTHONPATH=os.pathsep.join([*env_changes.pop("path", []), str(ROOT)]), **env_changes)
    done = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, timeout=300,
                          cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout), done.stderr


def test_a_short_run_never_loads_numba_a_long_one_changes_path_unseen(tmp_path, monkeypatch, kernel_path):
    short, _ = _probe({"XDG_CACHE_HOME": str(tmp_path / "cache")}, tmp_path)
    assert not short["numba_loaded"] and short["compiled"]
    kernel_path(False)
    expected = _trajectory(steps=60)
    monkeypatch.setenv(jit.ENV, "1")
    monkeypatch.setenv(jit.AFTER_ENV, "25")
    jit.reset_kernels()
    assert _trajectory(steps=60) == expected
    assert ADVANCE_HELD._impl not in (None, ADVANCE_HELD.pure)  # compiled after 25 calls


REALTIME_PROBE = textwrap.dedent("""
    import json
    import can
    from hydrahil.nodes.factory import build_plant_node
    from hydrahil.plants.valve_cylinder import ADVANCE_HELD
    from hydrahil.runtime.realtime import run_realtime
    node = build_plant_node()
    with can.Bus(interface="virtual", channel="kernel-probe") as bus:
        stats = run_realtime(node, bus, 0.05)
    print(json.dumps({"ticks": node.ticks, "compiled": ADVANCE_HELD._impl not in (None, ADVANCE_HELD.pure)}))
""")


NODE_PROBE = textwrap.dedent("""
    import json, sys
    from hydrahil.run_spec import RunSpec
    RunSpec(model="valve-cylinder", duration_s=1.0, clock=sys.argv[1]).plant_node()
    from hydrahil.plants.valve_cylinder import ADVANCE_HELD
    print(json.dumps(ADVANCE_HELD._impl not in (None, ADVANCE_HELD.pure)))
""")


@pytest.mark.parametrize("clock, loaded", [("realtime", True), ("virtual", False)])
def test_a_wall_clock_node_is_built_with_its_kernel_loaded(tmp_path, clock, loaded):
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", jit.ENV, jit.AFTER_ENV)}
    env.update(PYTHONPATH=str(ROOT), XDG_CACHE_HOME=str(tmp_path / "cache"))
    done = subprocess.run([sys.executable, "-c", NODE_PROBE, clock], capture_output=True, text=True, env=env,
                          timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout) is loaded  # a wall-clock node: before any bus is opened


def test_a_real_time_run_loads_its_kernels_before_the_clock_starts(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", jit.ENV, jit.AFTER_ENV)}
    env.update(PYTHONPATH=str(ROOT), XDG_CACHE_HOME=str(tmp_path / "cache"))
    done = subprocess.run([sys.executable, "-c", REALTIME_PROBE], capture_output=True, text=True, env=env,
                          timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert 0 < result["ticks"] < jit.PYTHON_CALLS and result["compiled"]


THREADS_PROBE = textwrap.dedent("""
    import json
    from hydrahil.bus.transport import open_bus
    from hydrahil.nodes.factory import build_plant_node
    from hydrahil.plants.valve_cylinder import ADVANCE_HELD
    from hydrahil.runtime.inprocess import run_nodes
    loaded_at_open = []
    def open_one():
        loaded_at_open.append(ADVANCE_HELD._impl not in (None, ADVANCE_HELD.pure))
        return open_bus("virtual", "kernel-threads-probe")
    run_nodes({"a": build_plant_node(), "b": build_plant_node()}, 0.05, open_one=open_one)
    print(json.dumps(loaded_at_open))
""")


def test_nodes_side_by_side_load_their_kernels_before_any_thread_starts(tmp_path):
    """One thread loading numba would hold up the others' deadlines (a topology's devices)."""
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", jit.ENV, jit.AFTER_ENV)}
    env.update(PYTHONPATH=str(ROOT), XDG_CACHE_HOME=str(tmp_path / "cache"))
    done = subprocess.run([sys.executable, "-c", THREADS_PROBE], capture_output=True, text=True, env=env,
                          timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout) == [True, True]


def test_a_second_process_loads_the_kernel_from_the_disk_cache(tmp_path):
    cache_home = tmp_path / "cache"
    first, _ = _probe({"XDG_CACHE_HOME": str(cache_home)}, tmp_path)
    second, err = _probe({"XDG_CACHE_HOME": str(cache_home)}, tmp_path)
    assert first["compiled"] and second["compiled"] and err == ""
    assert first["misses"] == 1 and first["hits"] == 0
    assert second["hits"] == 1 and second["misses"] == 0
    assert list((cache_home / "hydrahil" / "numba").rglob("*.nbi"))
    assert second["state"] == first["state"]


def test_without_numba_one_warning_and_the_same_states(tmp_path):
    fake = tmp_path / "fake"
    (fake / "numba").mkdir(parents=True)
    (fake / "numba" / "__init__.py").write_text("raise ImportError('numba is not installed here')\n")
    compiled, _ = _probe({"XDG_CACHE_HOME": str(tmp_path / "cache")}, tmp_path)
    python, err = _probe({"path": [str(fake)]}, tmp_path)
    assert not python["compiled"]
    assert python["state"] == compiled["state"]
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("warning:") and "numba is not installed here" in lines[0]


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_a_state_too_stiff_to_integrate_diverges_alike_on_both_paths(kernel_path, compiled):
    kernel_path(compiled)
    plant = ValveCylinderPlant(ValveCylinderParams(beta=1e300))  # ~1e146 substeps per ms
    with pytest.raises(PlantDiverged, match="more RK4 substeps"):
        plant.advance(1e-3)
