"""Pump-cylinder drive: plant against Radau, command guard, NDC and PID over CAN in the book's tests."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hydrahil.bus.link import CanLink
from hydrahil.drives import PUMP_CYLINDER
from hydrahil.errors import ConfigError
from hydrahil.metrics.report import controller_summary
from hydrahil.nodes.factory import build_controller_node, build_plant_node, load_matrix
from hydrahil.plants.integrators import jacobian
from hydrahil.plants.pump_cylinder import (
    OUTPUT_BOUNDS,
    RPM_PER_RAD_S,
    PumpCylinderParams,
    PumpCylinderPlant,
    derivatives,
    rest_state,
    spectral_bound,
)
from hydrahil.runtime.lockstep import drive_nodes

DT = 1e-3
SINE = "sine:0.1:0.1:0"                                      # xd = 0.1 sin(0.2 pi t) [m]
MULTISTEP = "smoothstep:0,0.05,0.1,0.05,0,-0.05,-0.1@1.5:1.4"
HARD_LOAD = {"p_load": 40e5}                                 # load cylinder relief at 40 bar: 7.9 kN


def _speed_profile(p, n=400):
    """Motor speed commands [rad/s]: a 2 Hz sine at 60 % then full reverse."""
    return [0.6 * p.w_max * math.sin(2 * math.pi * 2 * k * DT) if k < 250 else -p.w_max for k in range(n)]


@pytest.mark.parametrize("overrides", [{}, HARD_LOAD, {"tau_m": 5e-3}])
def test_plant_matches_radau_on_held_commands(overrides):
    p = PumpCylinderParams().with_overrides(**overrides)
    plant = PumpCylinderPlant(p)
    commands = _speed_profile(p)
    emulator = [plant.state[0]]
    for w in commands:
        plant.apply_command({"MotorSpeedCommand": w * RPM_PER_RAD_S})
        plant.advance(DT)
        emulator.append(plant.state[0])
    state, reference = rest_state(p), [0.0]
    scale = np.array([1e-9, 1e-9, 1e-1, 1e-1, 1e-6])
    for w in commands:
        sol = solve_ivp(derivatives, (0.0, DT), state, method="Radau", rtol=1e-10, atol=scale, args=((w,), p))
        state = sol.y[:, -1]
        reference.append(state[0])
    error = np.max(np.abs(np.array(emulator) - reference))
    print(f"{overrides}: max |x_emulator - x_radau| = {error * 1e6:.4f} um, travel {np.ptp(reference) * 1e3:.1f} mm")
    assert np.ptp(reference) > 0.01
    assert error < 1e-6


def test_spectral_bound_covers_jacobian():
    p = PumpCylinderParams(p_load=40e5)
    for x in (-0.14, 0.0, 0.14):
        for v in (-0.05, 0.0, 0.003, 0.05):
            state = rest_state(p, x)
            state[1] = v
            jac = jacobian(derivatives, state, (50.0,), p, [1e-3, 1e-3, 1e5, 1e5, 1.0])
            assert np.max(np.abs(np.linalg.eigvals(jac))) <= spectral_bound(state, 50.0, p)


def test_relief_valves_bound_the_pressures_and_end_stops_hold():
    p = PumpCylinderParams()
    plant = PumpCylinderPlant(p)
    plant.apply_command({"MotorSpeedCommand": 1500.0})
    for _ in range(4000):
        plant.advance(DT)
    assert plant.state[0] == pytest.approx(p.L / 2) and plant.end_stop
    assert p.p_relief < plant.state[2] < 1.05 * p.p_relief  # stalled against the stop: relief open
    assert plant.sensors()["MotorCurrent"] == pytest.approx(p.D * (plant.state[2] - plant.state[3]) / p.eta_m)


def test_bad_motor_commands_are_saturated_counted_and_never_integrated():
    plant = PumpCylinderPlant()
    plant.apply_command({"MotorSpeedCommand": 9000.0})
    assert plant.w_cmd == pytest.approx(plant.params.w_max)
    plant.apply_command({"MotorSpeedCommand": float("nan")})
    assert plant.w_cmd == 0.0
    plant.advance(DT)
    assert all(math.isfinite(s) for s in plant.state)
    assert plant.guard.saturated["MotorSpeedCommand"] == 1 and plant.guard.rejected["MotorSpeedCommand"] == 1


def test_codec_saturates_commands_at_the_dbc_range():
    codec = load_matrix(PUMP_CYLINDER).by_name["PumpCommandFrame"]
    assert codec.decode(codec.encode({"MotorSpeedCommand": -5000.0}))["MotorSpeedCommand"] == -1500.0
    assert codec.saturations["MotorSpeedCommand"] == 1


def test_bad_parameters_are_refused():
    with pytest.raises(ConfigError):
        PumpCylinderParams(A2=3e-3)
    with pytest.raises(ConfigError):
        PumpCylinderParams().with_overrides(bore=0.05)
    with pytest.raises(ConfigError):
        PumpCylinderPlant(x0=0.2)


def _over_can(law, reference, duration, params=None):
    plant = build_plant_node("pump-cylinder", params=params)
    controller = build_controller_node("pump-cylinder", law, reference)
    stats = drive_nodes({"plant": plant, "controller": controller}, CanLink(1_000_000, seed=0), duration)
    summary = controller_summary(controller, stats["controller"], horizon_s=duration)
    peak_bar = float(max(plant.trace["p1"].max(), plant.trace["p2"].max()) * 1e-5)
    print(f"{law:4s} {reference[:10]:10s} max {summary['max_error'] * 1e3:.3f} mm  rms "
          f"{summary['rms_error'] * 1e3:.3f} mm  violations {summary['bound_violations']}  peak {peak_bar:.1f} bar")
    return summary, plant


@pytest.fixture(scope="module")
def book_tests():
    return {(law, name): _over_can(law, reference, duration, params)
            for name, reference, duration, params in (("sine", SINE, 10.0, None),
                                                      ("multistep", MULTISTEP, 10.5, HARD_LOAD))
            for law in ("ndc", "pid")}


@pytest.mark.parametrize("test", ["sine", "multistep"])
def test_ndc_keeps_the_position_inside_its_bounds_over_can(book_tests, test):
    summary, plant = book_tests[("ndc", test)]
    assert PUMP_CYLINDER.position_bounds == (OUTPUT_BOUNDS,)
    assert summary["bound_violations"] == 0
    assert summary["rejected_total"] == 0 and plant.state.name == "RUNNING"
    assert summary["max_error"] < 3e-3
    pid, _ = book_tests[("pid", test)]
    print(f"{test}: PID bound violations {pid['bound_violations']}, max error {pid['max_error'] * 1e3:.3f} mm")
    assert summary["rms_error"] < pid["rms_error"]
