"""The compiled lockstep loop against the node engine: the same trace, table row and counters, bit for bit."""
import json
import math
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from hydrahil import sweep
from hydrahil.lockstep_run import LockstepRun, run_lockstep
from hydrahil.run_spec import LinkSpec, RunSpec
from hydrahil.sim.compiled import laws as compiled_laws
from hydrahil.sim.compiled import loop as compiled_loop
from hydrahil.sim.compiled import plan as compiled_plans
from hydrahil.sim.compiled import run as compiled_run

pytest.importorskip("numba")

GRID = sweep.grid_parameter_sets()
#: Links of the cases: clean, delayed and jittered, lossy and corrupting, unbounded queues.
LINKS = {"clean": {}, "latency-jitter": {"latency_s": 30e-6, "jitter_s": 150e-6},
         "drop-corrupt": {"drop": 0.03, "corrupt": 0.05}}
CASES = [  # (grid point, bit rate, controller cycle [ms] or None (event), link, reference, x0)
    (0, 1_000_000, None, "clean", None, 0.0),
    (81, 1_000_000, 2.0, "clean", None, 0.0),
    (161, 500_000, None, "latency-jitter", None, 0.0),
    (40, 250_000, None, "clean", None, 0.0),           # overloaded: refused frames, counter jumps
    (7, 125_000, 3.0, "drop-corrupt", None, 0.0),
    (120, 1_000_000, None, "drop-corrupt", "multistep:0.05,0.12,0.02@0.1", 0.0),
    (3, 1_000_000, 1.0, "latency-jitter", "step:0.2@0.05", 0.1),
]
DURATION_S = 0.4


def _spec(point, bitrate, cycle_ms, link, reference, x0, seed=11) -> RunSpec:
    run = sweep.SweepRun(0, seed, tuple(GRID[point].items()), (), bitrate, cycle_ms,
                         sweep.sweep_spec(reference=reference, duration_s=DURATION_S, link=LINKS[link]))
    return replace(run.spec(), x0=x0)


def _same(a, b) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


@pytest.mark.parametrize("case", CASES, ids=[f"p{c[0]}-{c[1] // 1000}k-{c[2]}-{c[3]}" for c in CASES])
def test_the_compiled_run_is_the_node_run_to_the_bit(case):
    spec = _spec(*case)
    compiled = compiled_run.run_compiled(spec)
    assert compiled is not None, compiled_plans.compiled_plan(spec)
    _assert_same(compiled, run_lockstep(spec, compiled=False))


def _assert_same(compiled, nodes) -> None:
    assert np.array_equal(compiled.controller.trace.to_numpy(), nodes.controller.trace.to_numpy())
    assert compiled.controller.trace.names() == nodes.controller.trace.names()
    assert compiled.plant.state == nodes.plant.state
    assert compiled.plant.fail_safe_entries == nodes.plant.fail_safe_entries
    assert compiled.plant.ticks == nodes.plant.ticks and compiled.controller.ticks == nodes.controller.ticks
    assert compiled.controller.state == nodes.controller.state
    assert compiled.controller.stale_entries == nodes.controller.stale_entries
    assert (compiled.link.dropped, compiled.link.corrupted, compiled.link.tx_overflow) == \
        (nodes.link.dropped, nodes.link.corrupted, nodes.link.tx_overflow)
    assert np.array_equal(compiled.link.busy_intervals(), nodes.link.busy_intervals())
    assert compiled.link.busy_time_s == nodes.link.busy_time_s


PRINTED_CASES = [CASES[0], CASES[3], CASES[4], CASES[6]]
#: Multipliers of Eq. (35)'s gains, as a gain search's candidate (None: the printed Eq. (39) set).
CANDIDATES = [None, (1.7, 0.6, 1.2, 1.9)]


@pytest.mark.parametrize("multipliers", CANDIDATES, ids=["eq39", "candidate"])
@pytest.mark.parametrize("case", PRINTED_CASES, ids=[f"p{c[0]}-{c[1] // 1000}k-{c[2]}-{c[3]}" for c in PRINTED_CASES])
def test_the_printed_law_runs_compiled_to_the_bit(case, multipliers):

    from hydrahil.controllers.robust_pi import gains_from_multipliers
    from hydrahil.runtime.lockstep import drive_nodes

    spec = replace(_spec(*case), law="robust-pi-printed")
    plant, controller = spec.nodes()
    row = None
    if multipliers is not None:
        k1, k2 = gains_from_multipliers(np.array(multipliers, dtype=float))
        controller.law.K1, controller.law.K2 = np.asarray(k1, dtype=float), float(k2)
        row = compiled_laws.printed_gains_row(k1, k2)
    compiled = compiled_run.run_compiled(spec, law_gains=row)
    assert compiled is not None, compiled_plans.compiled_plan(spec)
    link = spec.link.build()
    stats = drive_nodes({"plant": plant, "controller": controller}, link, spec.duration_s)
    _assert_same(compiled, LockstepRun(spec, plant, controller, link, stats, None, 0.0))


@pytest.mark.parametrize("law", ["robust-pi", "robust-pi-printed"])
def test_a_plant_with_another_rated_opening_than_the_law_runs_compiled_to_the_bit(law):

    spec = _spec(*CASES[0])
    nominal = spec.drive.make_plant().params.xv_max
    spec = replace(spec, law=law, params={**spec.params, "xv_max": 1.5 * nominal})  # the law keeps the nominal one
    compiled = compiled_run.run_compiled(spec)
    assert compiled is not None, compiled_plans.compiled_plan(spec)
    _assert_same(compiled, run_lockstep(spec, compiled=False))


CASE_DURATION_S = 0.3  # simulated seconds of each EHA and pump-cylinder case
EHA_CASES = {  # name: RunSpec fields of the EHA with its flatness law
    "clean": {"link": LinkSpec(1_000_000, seed=5)},
    "drop-corrupt-jitter": {"link": LinkSpec(500_000, seed=7, latency_s=20e-6, jitter_s=120e-6, drop=0.03,
                                             corrupt=0.05)},
    "slow-link": {"link": LinkSpec(125_000, seed=2)},  # overloaded: refused frames, counter jumps, fail-safe
    "cycle-multistep": {"link": LinkSpec(1_000_000, seed=1), "trigger": "cycle", "cycle_s": 2e-3,
                        "reference": "multistep:0.05,0.12,0.02@0.1", "x0": 0.05},
    "other-plant-gains": {"link": LinkSpec(500_000, seed=9), "params": {"k": 45e3, "Ps": 15e6},
                          "law_settings": {"K1": 40.0, "K2": 120.0, "K3": 300.0, "K4": 500.0}},
}


def test_the_eha_cases_reach_what_they_are_there_for():
    lossy = compiled_run.run_compiled(_eha_spec("drop-corrupt-jitter"))
    assert lossy.link.dropped > 0 and lossy.link.corrupted > 0
    slow = compiled_run.run_compiled(_eha_spec("slow-link"))
    assert slow.link.tx_overflow > 0
    tracking = compiled_run.run_compiled(_eha_spec("clean")).controller.trace.to_numpy()
    assert abs(tracking[-1, 2] - 0.1) < 0.02  # the law has driven the piston towards the step


def test_the_reference_fit_sums_in_the_compiled_loop_s_order():
    """The node engine's least-squares derivatives (numpy) are the compiled loop's (a loop) to the bit."""
    from hydrahil.controllers.reference_derivatives import fitted_derivatives, summed_in_order

    weights = _eha_spec("clean").nodes()[1].law.reference.weights
    rng = np.random.default_rng(4)
    for scale in (1e-6, 0.1, 3.0):
        samples = scale * rng.standard_normal(weights.shape[1])
        looped = np.empty(weights.shape[0])
        fitted_derivatives(weights, samples, looped)
        assert np.array_equal(summed_in_order(weights, samples), looped)


def test_what_the_loop_does_not_model_of_the_eha_says_why():
    prefiltered = replace(_eha_spec("clean"), law_settings={"reference_bandwidth": 60.0})
    reason = compiled_plans.compiled_plan(prefiltered)
    assert isinstance(reason, str) and "prefilter" in reason
    assert compiled_run.run_compiled(prefiltered) is None
    assert isinstance(run_lockstep(prefiltered), LockstepRun)


PUMP_CASES = {  # name: RunSpec fields of the pump cylinder with its NDC law
    "clean": {"link": LinkSpec(1_000_000, seed=5)},
    "drop-corrupt-jitter": {"link": LinkSpec(500_000, seed=7, latency_s=20e-6, jitter_s=120e-6, drop=0.03,
                                             corrupt=0.05)},
    "slow-link": {"link": LinkSpec(125_000, seed=2)},  # overloaded: refused frames, counter jumps, fail-safe
    "cycle-multistep": {"link": LinkSpec(1_000_000, seed=1), "trigger": "cycle", "cycle_s": 2e-3,
                        "reference": "multistep:0.05,0.08,0.02@0.1", "x0": 0.02},
    "other-plant-bounds": {"link": LinkSpec(500_000, seed=9), "params": {"m": 130.0, "b1": 2e4},
                          "law_settings": {"bounds": (-0.09, 0.095)}},
}


#: Each compiled drive besides the valve cylinder: its cases and the command its law sends.
DRIVE_CASES = {"eha": (EHA_CASES, "ValveVoltage"), "pump-cylinder": (PUMP_CASES, "MotorSpeedCommand")}


def _drive_spec(model: str, name: str) -> RunSpec:
    return RunSpec(model=model, duration_s=CASE_DURATION_S, clock="virtual", **DRIVE_CASES[model][0][name])


def _eha_spec(name: str) -> RunSpec:
    return _drive_spec("eha", name)


def _pump_spec(name: str) -> RunSpec:
    return _drive_spec("pump-cylinder", name)


@pytest.mark.parametrize(("model", "name"), [(model, name) for model, (cases, _) in DRIVE_CASES.items()
                                             for name in cases])
def test_the_drive_s_law_runs_compiled_to_the_bit(model, name):
    """EHA (flatness) and pump cylinder (NDC): the dispatch takes the compiled loop, which equals the nodes."""
    spec = _drive_spec(model, name)
    compiled = run_lockstep(spec)
    assert not isinstance(compiled, LockstepRun), compiled_plans.compiled_plan(spec)
    nodes = run_lockstep(spec, compiled=False)
    _assert_same(compiled, nodes)
    assert compiled.controller.steps > 0 and nodes.controller.trace.names("command") == (DRIVE_CASES[model][1],)


def test_the_pump_cylinder_cases_reach_what_they_are_there_for():
    lossy = compiled_run.run_compiled(_pump_spec("drop-corrupt-jitter"))
    assert lossy.link.dropped > 0 and lossy.link.corrupted > 0
    slow = compiled_run.run_compiled(_pump_spec("slow-link"))
    assert slow.link.tx_overflow > 0 and slow.plant.fail_safe_entries > 0
    tracking = compiled_run.run_compiled(_pump_spec("clean")).controller.trace.to_numpy()
    assert tracking[-1, 2] > 0.015  # the law drives the piston towards the step (0.1 m),
    assert np.max(tracking[:, 3]) > 1400.0  # with the motor near its full speed (1500 rpm)


def test_a_gain_search_over_can_costs_the_same_by_either_engine(monkeypatch):
    from hydrahil.gain_search import PrintedGainObjective

    objective = PrintedGainObjective(cost="itse", evaluation="lockstep", points="nominal", horizon_s=0.5)
    candidates = [np.ones(4), np.array([1.7, 0.6, 1.2, 1.9])]
    fast = [objective(x) for x in candidates]
    monkeypatch.setattr(compiled_run, "run_compiled", lambda spec, law_gains=None: None)
    assert [objective(x) for x in candidates] == fast
    assert fast[0] != fast[1]


def test_a_gain_search_s_candidates_share_one_compiled_plan():
    """Gains set on the made law are not part of the plan: candidates differ only in the gain row."""

    from hydrahil.controllers.robust_pi import gains_from_multipliers

    spec = replace(_spec(*PRINTED_CASES[0]), law="robust-pi-printed")
    runs, before = [], len(compiled_plans._plans)
    for multipliers in (np.ones(4), np.array([1.7, 0.6, 1.2, 1.9])):
        k1, k2 = gains_from_multipliers(multipliers)
        candidate = replace(spec, law_settings={"K1": k1, "K2": k2})
        runs.append(compiled_run.run_compiled(candidate))
        _assert_same(runs[-1], run_lockstep(candidate, compiled=False))
    assert len(compiled_plans._plans) - before <= 1
    assert not np.array_equal(runs[0].controller.trace.to_numpy(), runs[1].controller.trace.to_numpy())


def test_the_cases_reach_what_they_are_there_for():
    """The cases exercise what the loop must get right: refused frames, drops, corruption, fail-safe."""
    runs = {case: compiled_run.run_compiled(_spec(*case)) for case in CASES}
    assert runs[CASES[3]].link.tx_overflow > 0 and runs[CASES[3]].plant.fail_safe_entries > 0
    lossy = runs[CASES[4]].link
    assert lossy.dropped > 0 and lossy.corrupted > 0
    assert all(run.controller.steps > 0 for run in runs.values())


def test_a_sweep_row_is_the_same_by_either_engine(monkeypatch):
    runs = sweep.sweep_runs([GRID[5], GRID[150]], [()], [1_000_000, 250_000], [None], 1, root_seed=3,
                            duration_s=0.3, link={"jitter_s": 50e-6, "drop": 0.01})
    fast = [sweep.run_one(run).row for run in runs]
    monkeypatch.setattr(compiled_run, "run_compiled", lambda spec: None)
    slow = [sweep.run_one(run).row for run in runs]
    for a, b in zip(fast, slow, strict=False):
        assert a.keys() == b.keys()
        assert all(_same(a[key], b[key]) for key in a), {k: (a[k], b[k]) for k in a if not _same(a[k], b[k])}


def test_what_the_loop_does_not_model_runs_on_the_nodes():
    base = RunSpec(duration_s=0.2, clock="virtual")

    from hydrahil.faults import parse_fault
    reasons = {
        "faults": replace(base, faults=(parse_fault("drop:0.05:0.02:sender=controller"),)),
        "model": replace(base, model="arm2"),
        "law": replace(base, model="pump-cylinder", law="pid"),
        "reference": replace(base, reference="sine:0.05"),
        "ideal link": replace(base, link=LinkSpec(None)),
    }
    for what, spec in reasons.items():
        assert isinstance(compiled_plans.compiled_plan(spec), str), what
        assert compiled_run.run_compiled(spec) is None, what
        assert isinstance(run_lockstep(spec), LockstepRun), what


def test_a_run_that_outgrows_the_loop_is_left_to_the_nodes():
    """Unbounded transmit queues on an overloaded link grow past what the loop keeps: the nodes run it."""
    spec = RunSpec(duration_s=0.3, clock="virtual", link=LinkSpec(125_000, tx_queue_depth=None))
    assert not isinstance(compiled_plans.compiled_plan(spec), str)
    assert compiled_run.run_compiled(spec) is None
    run = run_lockstep(spec)
    assert isinstance(run, LockstepRun) and len(run.controller.trace) > 0


def test_without_numba_the_nodes_run_everything(monkeypatch):
    monkeypatch.setattr(compiled_loop, "_engine", None)
    monkeypatch.setenv("HYDRAHIL_JIT", "0")
    spec = RunSpec(duration_s=0.2, clock="virtual", link=LinkSpec(500_000, seed=4))
    assert compiled_run.run_compiled(spec) is None
    assert isinstance(run_lockstep(spec), LockstepRun)


def test_prepare_counts_the_runs_the_compiled_loop_takes(monkeypatch):

    from hydrahil.faults import parse_fault
    base = RunSpec(duration_s=0.2, clock="virtual")
    specs = [base, replace(base, params={"m": 20.0}), replace(base, faults=(parse_fault("drop:0.05:0.02"),))]
    monkeypatch.delenv("HYDRAHIL_JIT", raising=False)
    monkeypatch.setattr(compiled_loop, "_engine", None)  # as a fresh process has it
    assert compiled_run.prepare(specs) == 2
    # compiled in this process for the arguments' types (numba does it at the first call), for the workers forked after
    assert compiled_loop._engine.signatures
    monkeypatch.setattr(compiled_loop, "_engine", None)
    monkeypatch.setenv("HYDRAHIL_JIT", "0")
    assert compiled_run.prepare(specs) == 0


def test_a_sweep_says_how_many_runs_the_compiled_loop_took(tmp_path):
    """With an empty numba cache (a fresh install): the loop compiles once, the sweep says so
    in one line, and numba's notes on the inlined helpers stay out of the user's way."""
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "HYDRAHIL_JIT")}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    proc = subprocess.run([sys.executable, "-m", "hydrahil", "sweep", "--param", "m=10,20", "--fault", "none",
                           "--fault", "drop:0.05:0.02", "--duration", "0.2", "--workers", "2", "--json",
                           "--csv", "none", "--plot", "none"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=600, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    summary = json.loads(proc.stdout)
    summary = summary.get("summary", summary)
    assert summary["runs"] == 4 and summary["compiled_loop_runs"] == 2
    assert "sweep: compiling the lockstep loop (about 30 s, once" in proc.stderr
    assert "sweep: compiling the lockstep loop: done in" in proc.stderr
    assert "Warning" not in proc.stderr and "Traceback" not in proc.stderr, proc.stderr[-2000:]


def test_an_ideal_link_runs_on_the_nodes_whatever_was_planned_before():
    """The plan cache leaves the link out of its key: a planned spec must not hand its plan to an ideal link."""
    planned = RunSpec(duration_s=0.2, clock="virtual", link=LinkSpec(500_000))
    assert not isinstance(compiled_plans.compiled_plan(planned), str)
    ideal = replace(planned, link=LinkSpec(None))
    assert "ideal link" in compiled_plans.compiled_plan(ideal)
    assert isinstance(run_lockstep(ideal), LockstepRun)
    assert not isinstance(compiled_plans.compiled_plan(planned), str)  # and the other way round


def test_a_loop_that_fails_to_compile_at_its_first_call_warns_once_and_the_nodes_run(monkeypatch, capsys):
    """numba compiles the loop at its first call: an error there is one warning line, never a traceback."""
    import numba

    from hydrahil import jit

    def fails_to_compile(*args):
        raise numba.core.errors.TypingError("no typing for this")

    monkeypatch.delenv("HYDRAHIL_JIT", raising=False)
    monkeypatch.setattr(compiled_loop, "_engine", fails_to_compile)
    monkeypatch.setattr(jit, "_warned", False)
    spec = RunSpec(duration_s=0.2, clock="virtual")
    assert compiled_run.run_compiled(spec) is None
    assert compiled_run.run_compiled(spec) is None   # given up: not tried again
    assert compiled_loop._engine is False
    assert isinstance(run_lockstep(spec), LockstepRun)  # the node engine runs it
    err = capsys.readouterr().err
    assert err.count("warning:") == 1 and "TypingError" in err and "Traceback" not in err


def test_a_loop_that_fails_to_build_warns_once_and_the_nodes_run(monkeypatch, capsys):
    """The same when numba refuses the loop when it is built (before any call)."""
    import numba

    from hydrahil import jit

    def broken(fn, signature, **options):
        raise numba.core.errors.TypingError("no typing for this")

    monkeypatch.delenv("HYDRAHIL_JIT", raising=False)
    monkeypatch.setattr(compiled_loop, "_engine", None)
    monkeypatch.setattr(jit, "_compile", broken)
    monkeypatch.setattr(jit, "_warned", False)
    spec = RunSpec(duration_s=0.2, clock="virtual")
    assert "numba missing" in compiled_plans.compiled_plan(spec)
    assert compiled_run.run_compiled(spec) is None
    assert compiled_loop._engine is False
    err = capsys.readouterr().err
    assert err.count("warning:") == 1 and "TypingError" in err and "Traceback" not in err


def test_profile_5_and_profile_2_messages_run_compiled_to_the_bit_through_a_corrupting_link():
    # the valve cylinder's command and motion in profile 5, its pressure and status frames in profile 2
    spec = _spec(7, 125_000, 3.0, "drop-corrupt", None, 0.0)
    plan = compiled_plans.compiled_plan(spec)
    assert not isinstance(plan, str), plan
    assert sorted(set(plan.codec.msg_profile.tolist())) == [2, 5]
    compiled = compiled_run.run_compiled(spec)
    nodes = run_lockstep(spec, compiled=False)
    _assert_same(compiled, nodes)
    assert compiled.link.corrupted > 0  # corrupted frames were judged by the CRCs of both profiles
