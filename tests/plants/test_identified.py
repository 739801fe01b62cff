"""Identified third-order model (ch. 3): against the transfer function's analytic responses;
PID and FSMC with the printed gains, ideal and over CAN in lockstep."""
import json
import math

import numpy as np
import pytest
import scipy.linalg
from scipy.signal import residue

from hydrahil.cli import main
from hydrahil.controllers.fsmc import FSMC
from hydrahil.controllers.fuzzy_sign import FuzzySign, centroid
from hydrahil.controllers.pid import PID
from hydrahil.drives import IDENTIFIED
from hydrahil.errors import ConfigError
from hydrahil.lockstep_run import run_lockstep
from hydrahil.metrics.tracking import measured_errors
from hydrahil.nodes.factory import load_matrix
from hydrahil.plants.identified import BOOK_POSITION_UNIT_M, IdentifiedParams, IdentifiedPlant, state_matrices
from hydrahil.run_spec import RunSpec
from hydrahil.sim.drive_loop import run_sampled_loop

P = IdentifiedParams()
DT = 1e-3
SINE = "sine:0.02:0.5:0"


def inverse_laplace(numerator, denominator, t):
    """f(t) of a rational F(s) by partial fractions (repeated poles included)."""
    r, p, _ = residue(numerator, denominator)
    f = np.zeros_like(t, dtype=complex)
    k = 0
    while k < len(p):
        m = 1
        while k + m < len(p) and abs(p[k + m] - p[k]) < 1e-6 * max(1.0, abs(p[k])):
            m += 1
        for j in range(m):  # residue orders the terms of a repeated pole by rising power
            f += r[k + j] * t ** j / math.factorial(j) * np.exp(p[k] * t)
        k += m
    return f.real


def step_response(t, volts):
    """x(t) [m] for a voltage step at t = 0: X = a1 U0 / (s^2 (s^2 + a2 s + a3))."""
    return volts * inverse_laplace([P.a1], [1.0, P.a2, P.a3, 0.0, 0.0], np.asarray(t, dtype=float))


def test_transfer_function_is_read_in_millimetres():
    assert P.a1 / BOOK_POSITION_UNIT_M == pytest.approx(144400.0)
    velocity_per_volt = P.a1 / P.a3                     # steady speed per volt [m/s]
    assert velocity_per_volt == pytest.approx(0.01838, rel=1e-3)


def test_step_response_matches_the_transfer_function():
    plant = IdentifiedPlant()
    plant.apply_command({"ValveVoltage": 2.0})
    x = []
    for _ in range(300):
        plant.advance(DT)
        x.append(plant.state[0])
    t = DT * np.arange(1, 301)
    exact = step_response(t, 2.0)
    error = np.max(np.abs(np.array(x) - exact))
    print(f"\nstep: max |x - analytic| = {error * 1e9:.3f} nm over {exact[-1] * 1e3:.2f} mm")
    assert error < 1e-9
    assert np.gradient(exact, t)[-1] == pytest.approx(2.0 * P.a1 / P.a3, rel=5e-3)  # near the steady speed


def test_held_ramp_matches_the_superposed_steps_and_the_ramp():
    slope = 5.0                                         # V/s, held per cycle as the bus does
    n = 400
    plant = IdentifiedPlant()
    x = []
    for k in range(n):
        plant.apply_command({"ValveVoltage": slope * k * DT})
        plant.advance(DT)
        x.append(plant.state[0])
    t = DT * np.arange(1, n + 1)
    staircase = sum(step_response(np.maximum(t - k * DT, 0.0), slope * DT) for k in range(1, n))
    assert np.max(np.abs(np.array(x) - staircase)) < 1e-9
    # the held ramp is the continuous ramp half a cycle late
    ramp = slope * inverse_laplace([P.a1], [1.0, P.a2, P.a3, 0.0, 0.0, 0.0], np.maximum(t - DT / 2, 0.0))
    assert np.max(np.abs(np.array(x) - ramp)) < 1e-3 * np.max(np.abs(ramp))


def test_voltage_saturates_and_fail_safe_stops_the_motion():
    plant = IdentifiedPlant()
    plant.apply_command({"ValveVoltage": 25.0})
    for _ in range(500):
        plant.advance(DT)
    assert plant.state[1] == pytest.approx(P.u_max * P.a1 / P.a3, rel=1e-3)
    plant.fail_safe()
    for _ in range(500):
        plant.advance(DT)
    assert abs(plant.state[1]) < 1e-5           # decays with the slow pole, 23 1/s
    with pytest.raises(ConfigError):
        IdentifiedParams(a2=-1.0)
    with pytest.raises(ConfigError):
        P.with_overrides(b1=2.0)


def test_fuzzy_sign_is_a_smooth_saturated_sign():
    fuzz = FuzzySign(2.0)
    z = np.linspace(-3.0, 3.0, 601)
    values = np.array([fuzz(2.0 * v) for v in z])
    assert fuzz(0.0) == 0.0 and fuzz(2.0) == 1.0 and fuzz(-5.0) == -1.0
    assert np.all(np.diff(values) >= -1e-12)            # monotone
    assert np.allclose(values, -values[::-1])          # odd
    assert fuzz(1.0) == pytest.approx(centroid(0.5), abs=1e-6)
    assert 0.0 < centroid(0.5) < 1.0


def _discrete_radius(law_gains, delay):
    """Spectral radius of the linear sampled PID loop on the model (1 ms, ZOH)."""
    a, b = state_matrices(P)
    m = np.zeros((4, 4))
    m[:3, :3], m[:3, 3] = a * DT, b * DT
    e = scipy.linalg.expm(m)
    ad, bd = e[:3, :3], e[:3, 3]
    kp, ki, kd = (g / BOOK_POSITION_UNIT_M for g in law_gains)   # per metre
    k = np.array([kp, kd, 0.0, -ki])                           # u = -k [x, v, a, xi]
    f = np.zeros((5, 5))
    f[:3, :3], f[3, 3], f[3, 0] = ad, 1.0, -DT
    if delay:
        f[:3, 4], f[4, :4] = bd, -k
    else:
        f[:3, :4] -= np.outer(bd, k)
        f[4, :4] = -k
    return np.abs(np.linalg.eigvals(f)).max()


def test_printed_pid_needs_the_delay_free_loop():
    gains = (20.57, 15.07, 2.22)
    assert _discrete_radius(gains, delay=False) < 1.0
    assert _discrete_radius(gains, delay=True) > 1.02          # one cycle of delay: unstable


@pytest.mark.parametrize("law", [PID, FSMC])
def test_prediction_over_the_delay_restores_the_book_loop(law):
    ideal = run_sampled_loop(IdentifiedPlant(), law(delay_cycles=0), lambda t: 0.02 * math.sin(math.pi * t), 2.0)
    delayed = run_sampled_loop(IdentifiedPlant(), law(delay_cycles=1), lambda t: 0.02 * math.sin(math.pi * t),
                               2.0, delay_cycles=1)
    tail = slice(1000, None)
    mse_ideal = np.mean((ideal.error[tail] * 1e3) ** 2)
    mse_delayed = np.mean((delayed.error[tail] * 1e3) ** 2)
    print(f"\n{law.name}: tail MSE ideal {mse_ideal:.3g} mm^2, with one cycle of delay {mse_delayed:.3g}")
    assert mse_delayed < 1.2 * mse_ideal + 1e-6


@pytest.fixture(scope="module")
def over_can():
    runs = {}
    for law in ("pid", "fsmc"):
        run = run_lockstep(RunSpec(model="identified", law=law, reference=SINE, duration_s=2.0, clock="virtual"))
        plant, controller = run.plant, run.controller
        runs[law] = (plant, controller, *measured_errors(controller.trace))
    return runs


@pytest.mark.parametrize("law", ["pid", "fsmc"])
def test_laws_are_stable_over_can_at_1khz(over_can, law):
    plant, controller, t, e = over_can[law]
    assert plant.state.name == "RUNNING" and controller.steps >= 1990
    tail = e[t > 1.0] * 1e3
    rms = float(np.sqrt(np.mean(tail ** 2)))
    u = controller.trace["ValveVoltage"]
    print(f"\n{law} over CAN: tail RMS {rms:.4f} mm, tail |du| max {np.abs(np.diff(u[t > 1.0])).max():.3f} V")
    assert rms < (0.2 if law == "pid" else 0.01)
    assert np.abs(np.diff(u[t > 1.0])).max() < 0.2          # no chatter
    assert sum(plant.inbox.rejected.values()) == 0


def test_fsmc_beats_pid_over_can(over_can):
    mse = {law: np.mean((run[3][run[2] > 1.0] * 1e3) ** 2) for law, run in over_can.items()}
    assert mse["fsmc"] < mse["pid"]


def test_matrix_meets_the_contract():
    codec = load_matrix(IDENTIFIED)
    assert codec.by_name["ValveVoltageFrame"].signal_names == ("ValveVoltage",)
    assert codec.signal("ValveVoltage").scale <= 1e-3 and codec.signal("ValveVoltage").unit == "V"
    assert codec.signal("PistonPosition").scale <= 1e-6
    assert len({c.data_id for c in codec.by_name.values()}) == len(codec.by_name)


def test_demo_runs_each_law_through_the_nodes(capsys):
    for law in ("pid", "fsmc"):
        assert main(["demo", "--model", "identified", "--law", law, "--clock", "virtual", "--duration", "0.3",
                     "--reference", SINE, "--plot", "none", "--json"]) == 0
        summary = json.loads(capsys.readouterr().out)
        assert summary["law"] == law and summary["reference"] == SINE
        assert math.isfinite(summary["itse"]) and math.isfinite(summary["mse_mm2"])
        assert summary["plant_state"] == "running"
