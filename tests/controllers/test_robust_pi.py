"""Robust integral feedback: the book's printed law and the sampled-data design."""
import inspect
import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from hydrahil.controllers.references import parse_reference
from hydrahil.controllers.robust_pi import PRINTED_GAINS, RobustPI, RobustPIPrinted
from hydrahil.errors import ConfigError
from hydrahil.plants.valve_cylinder import UNCERTAINTY_BOX, ValveCylinderParams, linearised_matrices, uncertainty_grid
from hydrahil.sim.ideal import simulate_continuous_printed, simulate_sampled
from hydrahil.tuning import sampled_design
from hydrahil.tuning.robustness import (
    continuous_robustness,
    printed_characteristic_polynomial,
    printed_closed_loop_matrix,
    printed_sampled_gains,
    sampled_robustness,
)
from hydrahil.tuning.sampled_design import OperatingPoint, design_robust_pi, operating_points

NOMINAL = ValveCylinderParams()
CYCLE = 1e-3
STEP = parse_reference("step:0.1")


@pytest.fixture(scope="module")
def law():
    return RobustPI(NOMINAL, CYCLE)


def _signals(x=0.0, v=0.0, pa=85.0, pb=85.0):
    return {"PistonPosition": x, "PistonVelocity": v, "PressureA": pa, "PressureB": pb,
            "SpoolPosition": 0.0}


# -- sampled design ------------------------------------------------------------------------

def test_sampled_design_is_stable_with_margin_at_every_grid_point(law):
    report = design_robust_pi(CYCLE, NOMINAL)
    check = sampled_robustness(law.gains)
    decay = -math.log(check.worst_radius) / CYCLE
    print(f"\nrobust-pi at 1 ms: worst spectral radius {check.worst_radius:.6f} "
          f"(slowest decay {decay:.2f} 1/s) at {check.worst_point}")
    assert len(check.points) == len(operating_points(NOMINAL)) == len(check.radii)
    assert {pt.params for pt in check.points} == set(uncertainty_grid(NOMINAL))
    assert check.stable
    requested = inspect.signature(design_robust_pi).parameters["min_decay"].default
    assert report.min_decay == requested               # met without relaxing at 1 ms
    limit = math.exp(-report.min_decay * CYCLE)  # met as the design counts it: margin within TOLERANCE
    assert check.worst_radius <= limit + sampled_design.TOLERANCE * (1.0 - limit)
    # margins beyond the design set: a second cycle of delay, a finer stroke sweep
    assert sampled_robustness(law.gains, delay_cycles=2).stable
    assert sampled_robustness(law.gains, positions=np.linspace(0.0, NOMINAL.L, 11)).stable


HORIZON = 0.2


def _step_figures(p):
    """0.1 m step of robust-pi on the nonlinear plant ``p``: ITSE, overshoot, miss, peak spool."""
    res = simulate_sampled(p, RobustPI(NOMINAL, CYCLE), STEP, t_end=HORIZON, substeps=1)
    return res.itse, res.overshoot(), abs(res.position[-1] - 0.1), float(abs(res.command).max())


@pytest.mark.slow
def test_worst_itse_over_the_grid_on_the_nonlinear_plant(law):
    grid = uncertainty_grid(NOMINAL)
    # the design is cached in this process before the workers fork
    with ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("fork")) as pool:
        itse, over, miss, spool = zip(*pool.map(_step_figures, grid, chunksize=9), strict=False)
    worst = int(np.argmax(itse))
    printed = simulate_continuous_printed(NOMINAL, PRINTED_GAINS["eq39"], STEP, t_end=10.0).itse
    print(f"\nrobust-pi, 0.1 m step, {HORIZON} s, 162 points: worst ITSE {itse[worst]:.3e} at "
          f"{ {n: getattr(grid[worst], n) for n in UNCERTAINTY_BOX} }, median {np.median(itse):.3e}; "
          f"worst overshoot {max(over) * 100:.2f} %; printed eq39 nominal (10 s) {printed:.4f}")
    assert max(over) < 0.02
    assert max(miss) < 0.05 * 0.1                      # nearly settled at the horizon
    assert max(spool) <= NOMINAL.xv_max
    assert max(itse) < printed / 100.0


def test_anti_windup_limits_overshoot_under_saturation():
    big = parse_reference("step:0.3")
    runs = {}
    for flag in (True, False):
        res = simulate_sampled(NOMINAL, RobustPI(NOMINAL, CYCLE, anti_windup=flag), big, t_end=1.0)
        saturated = np.mean(np.abs(res.command) >= NOMINAL.xv_max * (1 - 1e-9))
        runs[flag] = (res.overshoot(), saturated, res.itse)
    print(f"\n0.3 m step: overshoot with anti-windup {runs[True][0] * 100:.2f} %, "
          f"without {runs[False][0] * 100:.2f} %")
    assert runs[True][1] > 0.0 and runs[False][1] > 0.0    # the spool did saturate
    assert runs[True][0] < 0.02
    assert runs[True][0] < runs[False][0] / 4
    assert runs[True][2] < runs[False][2]


# -- robust-pi law mechanics ---------------------------------------------------------------

def test_robust_pi_step_reset_and_cached_design(law):
    assert RobustPI(NOMINAL, CYCLE).gains == law.gains     # the cached design (tests/tuning/test_design_cache.py)
    assert law.kp == 0.0                                    # no pressure feedback
    law.reset()
    r, x, v = 0.1, 0.02, 0.3
    u = law.kr * r - law.kx * x - law.kv * v
    first = law.step(_signals(x, v), r)["ValveCommand"]
    assert first == pytest.approx(100.0 * min(max(u, -NOMINAL.xv_max), NOMINAL.xv_max) / NOMINAL.xv_max)
    sequence = [law.step(_signals(x, v, pa, 85.0), r)["ValveCommand"] for pa in (10.0, 150.0, 85.0)]
    law.reset()
    assert law.step(_signals(x, v), r)["ValveCommand"] == first
    assert [law.step(_signals(x, v), r)["ValveCommand"] for _ in range(3)] == sequence
    with pytest.raises(ConfigError):
        RobustPI(NOMINAL, CYCLE, gains="eq39")
    law.reset()
    assert law.step(_signals(x=-10.0), 10.0)["ValveCommand"] == 100.0
    assert law.step(_signals(x=10.0), -10.0)["ValveCommand"] == -100.0


# -- printed law ---------------------------------------------------------------------------

def test_printed_law_is_hurwitz_in_continuous_time_and_the_sign_reading():
    k1, k2 = PRINTED_GAINS["eq39"]
    check = continuous_robustness(k1, k2)
    print(f"\neq39 continuous: largest real part {check.worst_real_part:.4f} rad/s at {check.worst_point}")
    assert check.stable and check.worst_real_part < 0.0
    flipped = continuous_robustness(k1, -k2)
    assert np.all(flipped.real_parts > 0.0)             # +K2: unstable at every point
    k1_35, k2_35 = PRINTED_GAINS["eq35"]
    check35 = continuous_robustness(k1_35, k2_35)
    unstable = [pt.params for pt, real in zip(check35.points, check35.real_parts, strict=False) if real >= 0]
    print(f"eq35 continuous: unstable at {len(unstable)} of {len(check35.points)} points, largest real "
          f"part {check35.worst_real_part:.4f} rad/s at {check35.worst_point}")
    assert not check35.stable
    assert all(p.k == UNCERTAINTY_BOX["k"][0] for p in unstable)   # only with the softest load


def test_printed_polynomial_matches_the_state_matrix_and_has_the_fast_pole():
    k1, k2 = PRINTED_GAINS["eq39"]
    for point in operating_points(NOMINAL)[::37]:
        coefficients = printed_characteristic_polynomial(point, k1, k2)
        from_matrix = np.poly(printed_closed_loop_matrix(point, k1, k2))
        assert np.allclose(coefficients, from_matrix, rtol=1e-8)
    roots = np.roots(printed_characteristic_polynomial(OperatingPoint(NOMINAL), k1, k2))
    fast = roots.real.min()
    _, b = linearised_matrices(NOMINAL, 0.0)
    print(f"\nfastest closed-loop pole {fast:.4g} rad/s")
    assert 1e6 < -fast < 2e6
    assert fast == pytest.approx(-b[2, 0] * k1[2], rel=0.01)   # pressure gain through c Kq


def test_printed_law_is_unstable_when_sampled_at_1ms():
    k1, k2 = PRINTED_GAINS["eq39"]
    for delay in (0, 1):
        check = sampled_robustness(printed_sampled_gains(k1, k2, CYCLE), delay_cycles=delay)
        print(f"\nprinted eq39 sampled at 1 ms, delay {delay}: smallest radius {check.radii.min():.1f}")
        assert np.all(check.radii > 1.0)
    res = simulate_sampled(NOMINAL, RobustPIPrinted(NOMINAL, CYCLE), STEP, t_end=0.1, substeps=1)
    command = res.command[:-1]
    assert np.mean(np.abs(command) >= NOMINAL.xv_max * (1 - 1e-9)) > 0.5    # bang-bang spool
    assert np.count_nonzero(np.diff(np.sign(command))) > 20
    assert np.abs(res.position).max() < 0.01                           # never heads for 0.1 m


def test_printed_law_discrete_step_and_options():
    law = RobustPIPrinted(NOMINAL, CYCLE)
    assert law.equation == "eq39" and law.K2 == PRINTED_GAINS["eq39"][1]
    x, v, pa, pb, r = 0.01, 0.02, 85.001, 85.0, 0.1
    state = np.array([x, v, (pa - pb) * 1e5])
    first = law.step(_signals(x, v, pa, pb), r)["ValveCommand"]
    assert first == pytest.approx(-100.0 * law.K1 @ state / NOMINAL.xv_max)
    second = law.step(_signals(x, v, pa, pb), r)["ValveCommand"]
    assert second - first == pytest.approx(-100.0 * law.K2 * CYCLE * (r - x) / NOMINAL.xv_max)
    law.reset()
    assert law.step(_signals(x, v, pa, pb), r)["ValveCommand"] == pytest.approx(first)
    assert law.step(_signals(pa=300.0, pb=0.0), 0.0)["ValveCommand"] == -100.0
    assert RobustPIPrinted(NOMINAL, CYCLE, gains="eq35").K2 == PRINTED_GAINS["eq35"][1]
    with pytest.raises(ConfigError):
        RobustPIPrinted(NOMINAL, CYCLE, gains="eq36")
