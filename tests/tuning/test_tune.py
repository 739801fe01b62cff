"""Tuning: robust-stability check, closed-form ITSE, SCA and PSO, objectives, ``hydrahil tune``."""
import json
import math
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from scipy.signal import lsim

from hydrahil.cli import main
from hydrahil.controllers.robust_pi import PRINTED_GAINS
from hydrahil.errors import ConfigError
from hydrahil.gain_search import LawGainObjective, PrintedGainObjective, make_trajectory
from hydrahil.plants.valve_cylinder import ValveCylinderParams
from hydrahil.tuning.costs import aggregate, evaluate_cost
from hydrahil.tuning.linear_step import step_errors, step_itse
from hydrahil.tuning.population import executor_for
from hydrahil.tuning.pso import particle_swarm
from hydrahil.tuning.robustness import printed_closed_loop_matrix
from hydrahil.tuning.sampled_design import OperatingPoint
from hydrahil.tuning.sca import sine_cosine

B = np.array([0.0, 0.0, 0.0, 1.0])
C = np.array([1.0, 0.0, 0.0, 0.0])


def shifted_sphere(x):
    """Minimum 0 at (1, -2)."""
    return float((x[0] - 1.0) ** 2 + (x[1] + 2.0) ** 2)


class CountingExecutor:
    """Any object with ``map`` will do: evaluates in the caller's thread and counts."""

    def __init__(self):
        self.calls = 0

    def map(self, fn, items):
        self.calls += 1
        return [fn(item) for item in items]


def run_cli(capsys, *args):
    assert main(list(args)) == 0
    return json.loads(capsys.readouterr().out)


# -- robust-stability check ------------------------------------------------------------------

def test_check_reports_hurwitz_verdicts_and_margins(capsys):
    eq39 = run_cli(capsys, "tune", "check", "--law", "robust-pi-printed", "--gains", "eq39", "--json")
    assert eq39["stable"] is True and eq39["mode"] == "continuous"
    assert eq39["worst_real_part"] == pytest.approx(-0.163, abs=2e-3)
    assert {"Ps", "m", "d", "beta", "k"} <= set(eq39["worst_point"])
    eq35 = run_cli(capsys, "tune", "check", "--gains", "eq35", "--json")
    assert eq35["stable"] is False and eq35["worst_real_part"] > 0.0 and eq35["unstable_points"] > 0
    assert eq35["worst_point"]["k"] == 1e3
    sampled = run_cli(capsys, "tune", "check", "--gains", "eq39", "--dt", "0.001", "--json")
    assert sampled["stable"] is False and sampled["worst_radius"] > 1.0 and "worst_real_part" not in sampled


# -- closed-form ITSE ----------------------------------------------------------------------

def test_closed_form_itse_matches_simulation():
    k1, k2 = PRINTED_GAINS["eq39"]
    a = printed_closed_loop_matrix(OperatingPoint(ValveCylinderParams()), k1, k2)
    t = np.linspace(0.0, 10.0, 100001)
    _, x, _ = lsim((a, B[:, None], C[None, :], np.zeros((1, 1))), np.full_like(t, 0.1), t)
    e = 0.1 - x
    assert np.max(np.abs(step_errors(a[None], B, C, 0.1, t[::1000])[0] - e[::1000])) < 1e-6
    assert step_itse(a[None], B, C, 0.1, 10.0)[0] == pytest.approx(np.trapezoid(t * e * e, t), rel=1e-4)


def test_grid_itse_of_the_printed_gains_against_the_book():
    objective = PrintedGainObjective()                 # mean ITSE over the 162-point grid, 10 s
    eq35, eq39 = (objective(objective.multipliers(*PRINTED_GAINS[eq])) for eq in ("eq35", "eq39"))
    print(f"\nmean ITSE over the grid: eq39 {eq39:.4f} (book 0.0216)")
    assert eq35 == math.inf                            # not Hurwitz everywhere: infeasible
    assert eq39 == pytest.approx(0.0216, rel=0.05)
    assert PrintedGainObjective(cost="mse")(objective.multipliers(*PRINTED_GAINS["eq39"])) > 0.0


# -- costs -----------------------------------------------------------------------------------

def test_costs_and_aggregates():
    t = np.linspace(0.0, 1.0, 11)
    e = np.full(11, 0.1)
    assert evaluate_cost("sum-abs", t, -e) == pytest.approx(1.1)
    assert evaluate_cost("mse", t, e) == pytest.approx(0.01)
    assert evaluate_cost("itse", t, e) == pytest.approx(0.005)
    assert evaluate_cost("mse", t, np.append(e[:-1], np.nan)) == math.inf
    assert aggregate("max", [1.0, 3.0]) == 3.0 and aggregate("mean", [1.0, 3.0]) == 2.0
    with pytest.raises(ConfigError):
        evaluate_cost("iae", t, e)


# -- searches ----------------------------------------------------------------------------------

@pytest.mark.parametrize("search, tolerance", [(sine_cosine, 0.2), (particle_swarm, 0.01)])
def test_search_finds_the_minimum_seeded_through_any_executor(search, tolerance):
    marks = []
    executor = CountingExecutor()
    result = search(shifted_sphere, [-5.0, -5.0], [5.0, 5.0], iterations=40, seed=3, executor=executor,
                    progress=lambda i, n, best: marks.append((i, n, best)))
    again = search(shifted_sphere, [-5.0, -5.0], [5.0, 5.0], iterations=40, seed=3, executor=CountingExecutor())
    assert np.allclose(result.best, [1.0, -2.0], atol=tolerance)   # SCA is the coarser of the two
    assert np.array_equal(result.best, again.best)                 # seeded
    assert executor.calls == 41 and len(marks) == 40 and marks[-1][:2] == (40, 40)
    assert all(b <= a for a, b in zip(result.history, result.history[1:], strict=False))


def evaluating_process(position) -> float:
    """A cost that is the id of the process that evaluates it."""
    return float(os.getpid())


def test_default_executor_is_a_process_pool():
    with executor_for(None) as pool:
        assert type(pool) is ProcessPoolExecutor
    # Every evaluation of a search without an executor runs in another process ...
    result = sine_cosine(evaluating_process, [0.0], [1.0], agents=3, iterations=1)
    assert result.evaluations == 6 and result.best_cost != os.getpid()
    # ... where the objectives of the laws arrive intact (they pickle).
    result = sine_cosine(PrintedGainObjective(points="nominal"), [0.5] * 4, [2.0] * 4, agents=3,
                         iterations=1, start=[1.0, 1.0, 1.0, 0.874])
    assert math.isfinite(result.best_cost) and result.evaluations == 6


# -- objectives ---------------------------------------------------------------------------------

def test_law_objective_ideal_and_over_can_agree_for_pid():
    ideal = LawGainObjective("identified", "pid", ("kp", "ki", "kd"), "sine", 0.5)
    can = LawGainObjective("identified", "pid", ("kp", "ki", "kd"), "sine", 0.5, evaluation="lockstep")
    gains = [20.57, 15.07, 2.22]
    assert can(gains) == pytest.approx(ideal(gains), rel=0.15)
    assert ideal([-1.0, 0.0, 0.0]) > 100 * ideal(gains)            # positive feedback runs away


def test_chaotic_trajectory_is_smooth_and_deterministic():
    ref = make_trajectory("chaotic", 5.0)
    t = np.arange(0.0, 5.0, 1e-3)
    x = ref(t)
    assert ref(0.0) == pytest.approx(0.0, abs=1e-12) and np.abs(x).max() <= 0.02
    assert np.abs(np.diff(x, 3)).max() / 1e-9 < 50.0               # bounded third derivative [m/s^3]
    assert np.array_equal(x, make_trajectory("chaotic", 5.0)(t))


# -- command line --------------------------------------------------------------------------------

def test_tune_sca_prints_tuned_gains_next_to_the_printed(capsys):
    args = ("tune", "sca", "--agents", "4", "--iterations", "3", "--seed", "1", "--executor", "thread", "--json")
    out = run_cli(capsys, *args)
    assert out == {**run_cli(capsys, *args), "wall_s": out["wall_s"]}      # seeded
    assert set(out["gains_tuned"]) == set(out["gains_eq39"]) == {"k1", "k2", "k3", "K2"}
    assert out["cost_eq35"] is None and math.isfinite(out["cost_eq39"])  # infinite (unstable): null in JSON
    assert out["evaluations"] == 16 and out["cost_tuned"] == out["history"][-1]
    # Each printed cost is the mean grid ITSE of those gains; the tuned one that of the tuned gains.
    objective = PrintedGainObjective()
    def cost_of(gains):
        return objective(objective.multipliers([gains["k1"], gains["k2"], gains["k3"]], gains["K2"]))
    assert out["cost_eq39"] == pytest.approx(cost_of(out["gains_eq39"]), rel=1e-9)
    assert out["cost_tuned"] == pytest.approx(cost_of(out["gains_tuned"]), rel=1e-9)
    assert math.isfinite(out["cost_tuned"])          # left the infeasible eq35 start


def test_tune_pso_small_run(capsys):
    out = run_cli(capsys, "tune", "pso", "--model", "identified", "--law", "pid", "--agents", "4",
                  "--iterations", "2", "--duration", "0.2", "--executor", "thread", "--json")
    assert out["gains_printed"] == {"kp": 20.57, "ki": 15.07, "kd": 2.22}
    assert out["evaluation"] == "ideal" and out["trajectory"] == "chaotic"
    # The reported costs are those of the reported gains on the same 0.2 s chaotic run ...
    objective = LawGainObjective("identified", "pid", ("kp", "ki", "kd"), "chaotic", 0.2, "sum-abs", "ideal")
    assert out["cost_printed"] == pytest.approx(objective([20.57, 15.07, 2.22]), rel=1e-9)
    tuned = [out["gains_tuned"][name] for name in ("kp", "ki", "kd")]
    assert out["cost_tuned"] == pytest.approx(objective(tuned), rel=1e-9)
    # ... and the swarm (started at the printed gains) found better ones.
    assert out["cost_tuned"] < 0.9 * out["cost_printed"] and tuned != [20.57, 15.07, 2.22]


def test_tune_refuses_unknown_pairs(capsys):
    assert main(["tune", "pso", "--model", "eha", "--law", "pid"]) == 2  # a bad value on the command line
    assert "no gain search" in capsys.readouterr().err


@pytest.mark.parametrize("trajectory", ["lorenz:0.02:0.5:0:7", "lorenz:0.02:x", "lorenz:nan"])
def test_tune_refuses_a_bad_chaotic_trajectory_in_one_line(trajectory):
    """The trajectory is checked before any candidate runs: one ``error:`` line, exit 2, no traceback."""
    import subprocess
    import sys

    result = subprocess.run([sys.executable, "-m", "hydrahil", "tune", "pso", "--agents", "1", "--iterations", "1",
                             "--trajectory", trajectory], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert lines == [f"error: bad chaotic trajectory {trajectory!r}; use lorenz:AMP:SCALE:OFFSET "
                     "(at most three finite numbers)"]
    assert result.stdout == ""
