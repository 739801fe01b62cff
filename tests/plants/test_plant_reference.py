"""The valve plant against references: scipy Radau on the same held inputs, and its linear model
against central differences of its own right-hand side."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hydrahil.errors import ConfigError
from hydrahil.plants.integrators import jacobian
from hydrahil.plants.valve_cylinder import (
    ValveCylinderParams,
    ValveCylinderPlant,
    derivatives,
    equilibrium_state,
    linearised_matrices,
    spectral_bound,
    uncertainty_grid,
)

DT = 1e-3


def _closed_loop_step(params, kp=0.01, target=0.1, t_end=0.4):
    """Sampled P loop on the emulator plant; returns commands and sampled positions."""
    plant = ValveCylinderPlant(params)
    commands, positions = [], [plant.state[0]]
    for _ in range(round(t_end / DT)):
        xv = kp * (target - plant.state[0])
        commands.append(xv)
        plant.apply_command({"ValveCommand": 100.0 * xv / params.xv_max})
        plant.advance(DT)
        positions.append(plant.state[0])
    return commands, np.array(positions)


def _reference(params, commands):
    """Radau (rtol 1e-9) interval by interval with the same zero-order-held spool commands."""
    state = equilibrium_state(params)
    scale = np.array([1e-9, 1e-9, 1e-1, 1e-1, 1e-12])
    positions = [state[0]]
    for xv in commands:
        sol = solve_ivp(derivatives, (0.0, DT), state, method="Radau", rtol=1e-9, atol=scale,
                        args=((xv,), params))
        state = sol.y[:, -1]
        positions.append(state[0])
    return np.array(positions)


@pytest.mark.parametrize("tau_v", [0.0, 2e-3])
def test_step_response_matches_radau_within_1um(tau_v):
    params = ValveCylinderParams(tau_v=tau_v)
    commands, emulator = _closed_loop_step(params)
    reference = _reference(params, commands)
    assert reference[-1] == pytest.approx(0.1, abs=2e-3)  # the step really happened
    error = np.max(np.abs(emulator - reference))
    print(f"tau_v={tau_v}: max |x_emulator - x_radau| = {error * 1e6:.4f} um over a 0.1 m step")
    assert error < 1e-6


def test_spectral_bound_covers_jacobian_over_the_box():
    worst = 0.0
    for params in uncertainty_grid()[::7]:
        for x0 in (0.0, 0.25, 0.5):
            for xv in (0.0, 0.5e-3, 1e-3):
                state = equilibrium_state(params, x0)
                state[4] = xv
                jac = jacobian(derivatives, state, (xv,), params, [1e-3, 1e-2, 1e5, 1e5, 1e-5])
                radius = np.max(np.abs(np.linalg.eigvals(jac)))
                bound = spectral_bound(state, xv, params)
                assert radius <= bound
                worst = max(worst, radius / bound)
    print(f"largest |eig| / bound = {worst:.3f}")


def _load_flow_rates(params, z):
    """``[dx, dv, dP_L]`` of :func:`derivatives` at ``z = [x, v, P_L, xv]``, with P1 + P2 = Ps + Pt."""
    x, v, p_load, xv = z
    mean = (params.Ps + params.Pt) / 2.0
    dx, dv, dp1, dp2, _ = derivatives(0.0, [x, v, mean + p_load / 2.0, mean - p_load / 2.0, 0.0], (xv,), params)
    return np.array([dx, dv, dp1 - dp2])


def central_difference_jacobian(params, x0, steps=(1e-4, 1e-4, 1e2, 1e-6)):
    """``[A | B]`` of the load-flow form at rest at ``x0``, by central differences.

    ``steps`` per variable ``x`` [m], ``v`` [m/s], ``P_L`` [Pa], ``xv`` [m].
    """
    z = np.array([x0, 0.0, 0.0, 0.0])
    columns = []
    for j, h in enumerate(steps):
        e = np.zeros(4)
        e[j] = h
        columns.append((_load_flow_rates(params, z + e) - _load_flow_rates(params, z - e)) / (2.0 * h))
    return np.column_stack(columns)


def test_linearised_matrices_equal_central_difference_jacobian_at_the_operating_points():
    worst = 0.0
    leaky = ValveCylinderParams(Cl=1e-12)  # internal leakage, 0 in Table 1, enters A[2, 2]
    for params in (*uncertainty_grid(), leaky):
        for x0 in (0.0, 0.1, params.L / 2.0):  # the design's stroke positions
            a, b = linearised_matrices(params, x0)
            model = np.hstack([a, b])
            numeric = central_difference_jacobian(params, x0)
            # Entry by entry (a zero entry against 1e-9 of its row's largest); the
            # orifice's laminar transition (1 bar against Ps / 2) makes the flow gain
            # 3e-5 smaller than Kq.
            scale = np.abs(model) + 1e-9 * np.abs(model).max(axis=1, keepdims=True)
            error = np.abs(numeric - model) / scale
            assert error.max() < 1e-4, (params, x0, model, numeric)
            worst = max(worst, float(error.max()))
    assert linearised_matrices(leaky, 0.1)[0][2, 2] < 0.0
    print(f"largest relative |J_fd - [A B]| = {worst:.2e}")


def test_linear_model_has_a_lightly_damped_hydraulic_mode_near_550_rad_s():
    params = ValveCylinderParams()
    a, _b = linearised_matrices(params, 0.0)
    eig = np.linalg.eigvals(a)
    omega = np.max(np.abs(eig.imag))
    assert 450 < omega < 650
    assert np.all(eig.real < 0)


def test_end_stops_hold_position_in_stroke():
    params = ValveCylinderParams(k=0.0)  # with the Table-1 spring the supply cannot reach L
    plant = ValveCylinderPlant(params)
    plant.apply_command({"ValveCommand": -100.0})
    for _ in range(50):
        plant.advance(DT)
    assert plant.state[0] == 0.0 and plant.end_stop
    plant.apply_command({"ValveCommand": 100.0})
    for _ in range(400):
        plant.advance(DT)
    assert plant.state[0] == params.L and plant.state[1] == 0.0
    assert max(plant.state[2], plant.state[3]) < 1.05 * params.Ps


def test_spool_saturates_at_rated_opening():
    plant = ValveCylinderPlant()
    plant.apply_command({"ValveCommand": 250.0})
    plant.advance(DT)
    assert plant.sensors()["SpoolPosition"] == pytest.approx(100.0)


def test_bad_parameters_are_refused():
    with pytest.raises(ConfigError):
        ValveCylinderParams(m=-1.0)
    with pytest.raises(ConfigError):
        ValveCylinderParams().with_overrides(mass=3.0)
    with pytest.raises(ConfigError):
        ValveCylinderPlant(x0=0.7)


def test_grid_has_162_distinct_points():
    grid = uncertainty_grid()
    assert len(grid) == 162 == len({(g.Ps, g.m, g.d, g.beta, g.k) for g in grid})
