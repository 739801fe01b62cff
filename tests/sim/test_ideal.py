"""Ideal reference loops (scipy on the nonlinear plant) and the step-response metrics."""
import math

import numpy as np
import pytest
from scipy.signal import lsim

from hydrahil.controllers.base import ControlLaw
from hydrahil.controllers.references import parse_reference
from hydrahil.controllers.robust_pi import PRINTED_GAINS, RobustPI
from hydrahil.metrics.performance import itse, overshoot, settling_time
from hydrahil.plants.valve_cylinder import ValveCylinderParams
from hydrahil.sim.ideal import simulate_continuous_printed, simulate_sampled
from hydrahil.tuning.robustness import printed_closed_loop_matrix
from hydrahil.tuning.sampled_design import OperatingPoint, closed_loop

NOMINAL = ValveCylinderParams()


# -- metrics ---------------------------------------------------------------------------

def test_itse_matches_closed_forms():
    t = np.linspace(0.0, 2.0, 20001)
    assert itse(t, np.full_like(t, 0.1)) == pytest.approx(0.01 * 2.0 ** 2 / 2, rel=1e-9)
    tau = 0.05
    t = np.linspace(0.0, 40 * tau, 200001)
    assert itse(t, np.exp(-t / tau)) == pytest.approx(tau ** 2 / 4, rel=1e-6)


def _second_order(t, zeta, wn):
    wd = wn * math.sqrt(1 - zeta ** 2)
    return 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t))


def test_overshoot_and_settling_of_a_second_order_step():
    zeta, wn = 0.3, 10.0
    t = np.linspace(0.0, 5.0, 500001)
    x = _second_order(t, zeta, wn)
    assert overshoot(t, x, 1.0, 0.0) == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)),
                                                      rel=1e-6)
    ts = settling_time(t, x, 1.0, band=0.02)
    after = t >= ts
    assert np.all(np.abs(x[after] - 1.0) <= 0.02)
    assert abs(x[np.searchsorted(t, ts) - 1] - 1.0) > 0.02
    # the envelope bound 4/(zeta wn) is an upper estimate of the 2 % settling time
    assert 0.5 * 4 / (zeta * wn) < ts < 4 / (zeta * wn)
    # mirrored step: same figures
    assert overshoot(t, -x, -1.0, 0.0) == pytest.approx(overshoot(t, x, 1.0, 0.0))
    assert settling_time(t, -x, -1.0) == pytest.approx(ts)


def test_settling_edge_cases():
    t = np.linspace(0.0, 1.0, 11)
    assert settling_time(t, 1.0 - np.exp(-t), 1.0, x0=0.0) == math.inf
    assert settling_time(t, np.ones_like(t), 1.0, x0=0.0) == 0.0
    assert overshoot(t, np.zeros_like(t), 0.0, 0.0) == 0.0


# -- continuous printed law -------------------------------------------------------------

def test_printed_law_continuous_is_slow_and_matches_its_linearisation():
    k1, k2 = PRINTED_GAINS["eq39"]
    ref = parse_reference("step:0.1")
    res = simulate_continuous_printed(NOMINAL, (k1, k2), ref, t_end=10.0)
    shortfall = 0.1 - res.position[-1]
    print(f"\nprinted eq39 nominal: ITSE {res.itse:.5f} m^2 s^2, "
          f"short by {shortfall * 1e3:.2f} mm at 10 s, peak spool {abs(res.command).max() * 1e3:.3f} mm")
    assert 0.3e-3 < shortfall < 3e-3                    # slow: still about 1 mm short at 10 s
    assert abs(res.command).max() < NOMINAL.xv_max       # never saturates
    assert res.overshoot() == 0.0
    # linear model of the same loop (states x, v, P_L, xi), reference into the integrator
    a = printed_closed_loop_matrix(OperatingPoint(NOMINAL), k1, k2)
    b = np.array([[0.0], [0.0], [0.0], [1.0]])
    c = np.array([[1.0, 0.0, 0.0, 0.0]])
    _, x_lin, _ = lsim((a, b, c, np.zeros((1, 1))), np.full_like(res.t, 0.1), res.t)
    lin = itse(res.t, 0.1 - x_lin)
    print(f"linearised ITSE {lin:.5f}")
    assert res.itse == pytest.approx(lin, rel=0.02)
    assert np.max(np.abs(x_lin - res.position)) < 2e-3


# -- sampled loop --------------------------------------------------------------------------

class _Pulse(ControlLaw):
    """50 % command in the first cycle only."""

    name = "pulse"

    def reset(self):
        self.k = 0

    def step(self, signals, reference):
        self.k += 1
        return {"ValveCommand": 50.0 if self.k == 1 else 0.0}


@pytest.mark.parametrize("delay", [0, 1, 2])
def test_command_reaches_the_valve_after_the_delay(delay):
    cycle = 1e-3
    res = simulate_sampled(NOMINAL, _Pulse(cycle), parse_reference("step:0"), t_end=5 * cycle,
                           delay_cycles=delay, substeps=4)
    spool = res.states[:-1, 4]
    cycle_index = np.floor(res.t[:-1] / cycle + 1e-9).astype(int)
    expected = np.where(cycle_index == delay, 0.5 * NOMINAL.xv_max, 0.0)
    assert np.array_equal(spool, expected)
    assert np.array_equal(res.command, res.states[:, 4])
    moved = res.position[-1] > 0.0
    assert moved == (delay < 5)


def test_explicit_and_implicit_integration_agree():
    law = RobustPI(NOMINAL, 1e-3)
    ref = parse_reference("step:0.1")
    fast = simulate_sampled(NOMINAL, law, ref, t_end=0.05)
    stiff = simulate_sampled(NOMINAL, law, ref, t_end=0.05, method="Radau")
    assert np.max(np.abs(fast.position - stiff.position)) < 1e-9
    assert fast.itse == pytest.approx(stiff.itse, rel=1e-6)


def test_small_step_follows_the_discrete_design_model():
    law = RobustPI(NOMINAL, 1e-3)
    step = 1e-3
    res = simulate_sampled(NOMINAL, law, parse_reference(f"step:{step}"), t_end=0.2, substeps=1)
    phi, g = closed_loop(OperatingPoint(NOMINAL), law.gains, delay_cycles=1)
    z = np.zeros(len(g))
    lin = []
    for _ in range(len(res.t)):
        lin.append(z[0])
        z = phi @ z + g * step
    assert np.max(np.abs(np.array(lin) - res.position)) < 0.01 * step


def test_sampled_robust_pi_takes_the_step_without_overshoot():
    res = simulate_sampled(NOMINAL, RobustPI(NOMINAL, 1e-3), parse_reference("step:0.1"), t_end=0.5)
    print(f"\nrobust-pi nominal 0.5 s: ITSE {res.itse:.3e}, overshoot {res.overshoot() * 100:.2f} %, "
          f"settling {res.settling_time() * 1e3:.0f} ms")
    assert res.overshoot() < 0.02
    assert res.settling_time() < 0.3
    assert abs(res.position[-1] - 0.1) < 1e-3 * 0.1
    assert abs(res.command).max() <= NOMINAL.xv_max
