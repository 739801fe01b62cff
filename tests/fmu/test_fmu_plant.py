"""FMU plants step as FMPy's own simulation does, and the C cylinder's equations hold.

Each run through :class:`~hydrahil.plants.fmu.FmuPlant` (one step per 1 ms tick, the
command held since the tick before) equals :func:`fmpy.simulate_fmu` of the same FMU with
the same held inputs at the same step; the C cylinder's co-simulation and model-exchange
runs equal scipy's Radau (rtol 1e-10) of its equations written here.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from scipy.integrate import solve_ivp

from hydrahil.drives import get_drive
from hydrahil.matrix.binding import FmuTable, load_binding
from hydrahil.plants.fmu import fmu_plant_maker

DT = 1e-3
#: Spool command [%] held from each time [s] on.
COMMANDS = ((0.0, 30.0), (0.05, -20.0), (0.08, 0.0))
DURATION = 0.1
CONTRACT = get_drive("valve-cylinder").contract
BOUND = ("PistonPosition", "PistonVelocity", "PressureA", "PressureB", "ValveCommand")


def command_at(t: float) -> float:
    """The spool command [%] held at ``t`` [s]."""
    return [value for start, value in COMMANDS if start <= t + 1e-12][-1]


def run_plant(maker, names=("x", "v", "p_a", "p_b")) -> np.ndarray:
    """Rows ``t, outputs...`` [FMU units] of the plant stepped every DT with COMMANDS held."""
    plant = maker()
    rows = [(0.0, *plant.state)]
    for k in range(round(DURATION / DT)):
        plant.apply_command({"ValveCommand": command_at(k * DT)})
        plant.advance(DT)
        rows.append((plant.t, *plant.state))
    plant.close()
    return np.array(rows)


def held_input(name: str, scale: float) -> np.ndarray:
    """COMMANDS as FMPy's input table, a step at each change (``scale`` per %)."""
    rows = []
    for i, (start, value) in enumerate(COMMANDS):
        if i:
            rows.append((start, COMMANDS[i - 1][1] * scale))
        rows.append((start, value * scale))
    rows.append((DURATION, COMMANDS[-1][1] * scale))
    return np.array(rows, dtype=[("time", float), (name, float)])


def cylinder_maker(cylinder_binding, solver="rk4", interface=None):
    table = load_binding(cylinder_binding()).fmu
    assert table is not None
    return fmu_plant_maker(table.file, table, CONTRACT, BOUND, {}, solver, interface=interface)


def cylinder_rates(t, s, u):
    """The C cylinder's equations (tests/fmu/cylinder/cylinder.c) at its default parameters."""
    A, m, d, k, beta, V0, L, rho, Cd, w, xv_max, pt, dp_lam, ps = (6.33e-4, 12.3, 250.0, 30e3, 689e6, 88.7e-6, 0.5,
                                                                  847.0, 0.6, 20.75e-3, 1e-3, 0.0, 1e5, 17e6)
    x, v, pa, pb = s

    def root(dp):
        return dp / math.sqrt(math.sqrt(dp * dp + dp_lam * dp_lam))
    xv = max(-1.0, min(1.0, u)) * xv_max
    gain = Cd * w * xv * math.sqrt(2.0 / rho)
    qa, qb = (gain * root(ps - pa), gain * root(pb - pt)) if xv >= 0 else (gain * root(pa - pt), gain * root(ps - pb))
    return [v, (A * (pa - pb) - d * v - k * x) / m, beta / (V0 + A * x) * (qa - A * v),
            beta / (V0 + A * (L - x)) * (A * v - qb)]


def radau_reference() -> np.ndarray:
    """The cylinder's outputs at every DT by Radau (rtol 1e-10), one solve per held command."""
    state = [0.0, 0.0, 8.5e6, 8.5e6]
    rows = [(0.0, *state)]
    for k in range(round(DURATION / DT)):
        u = command_at(k * DT) / 100.0
        solution = solve_ivp(cylinder_rates, (k * DT, (k + 1) * DT), state, method="Radau", rtol=1e-10,
                             atol=[1e-13, 1e-11, 1e-3, 1e-3], args=(u,))
        state = list(solution.y[:, -1])
        rows.append(((k + 1) * DT, *state))
    return np.array(rows)


# co-simulation: the FMU's own RK4 at 10 us substeps; model exchange: hydrahil's RK4 at its 0.1 ms default
@pytest.mark.parametrize(("interface", "tolerance"), [("CoSimulation", 1e-5), ("ModelExchange", 1e-3)])
def test_c_cylinder_equals_radau_of_its_equations(cylinder_binding, interface, tolerance):
    ours = run_plant(cylinder_maker(cylinder_binding, interface=interface))
    reference = radau_reference()
    scale = np.array([1e-3, 1e-3, 1e5, 1e5])  # 1 mm, 1 mm/s, 1 bar: the errors below are relative to these
    error = np.max(np.abs(ours[:, 1:] - reference[:, 1:]) / scale, axis=0)
    assert np.all(error < tolerance), error
    assert np.ptp(ours[:, 1]) > 0.01  # the piston moved more than 1 cm


def test_co_simulation_equals_fmpy_simulate(cylinder_binding, cylinder_fmu):
    ours = run_plant(cylinder_maker(cylinder_binding, interface="CoSimulation"))
    theirs = simulate_fmu(str(cylinder_fmu), fmi_type="CoSimulation", stop_time=DURATION, step_size=DT,
                          output_interval=DT, input=held_input("u", 0.01), output=["x", "v", "p_a", "p_b"])
    reference = np.column_stack([theirs[name] for name in ("time", "x", "v", "p_a", "p_b")])
    assert ours.shape == reference.shape
    np.testing.assert_allclose(ours, reference, rtol=1e-12, atol=1e-15)


def test_model_exchange_cvode_equals_fmpy_simulate(cylinder_binding, cylinder_fmu):
    ours = run_plant(cylinder_maker(cylinder_binding, solver="cvode", interface="ModelExchange"))
    theirs = simulate_fmu(str(cylinder_fmu), fmi_type="ModelExchange", stop_time=DURATION, output_interval=DT,
                          relative_tolerance=1e-8, input=held_input("u", 0.01), output=["x", "v", "p_a", "p_b"])
    _, last = np.unique(theirs["time"][::-1], return_index=True)  # FMPy records both sides of each input step
    theirs = theirs[len(theirs) - 1 - last]
    reference = np.column_stack([theirs[name] for name in ("x", "v", "p_a", "p_b")])
    scale = np.array([1e-3, 1e-3, 1e5, 1e5])
    # CVode restarted at each tick (the inputs jump there) against one CVode run, both at rtol 1e-8
    assert np.max(np.abs(ours[:, 1:] - reference) / scale) < 5e-3


def test_python_fmi3_fmu_equals_fmpy_simulate_and_its_solution(first_order_fmu):
    table = FmuTable(first_order_fmu, {"ValveCommand": "u"}, {"PistonPosition": "y"})
    maker = fmu_plant_maker(first_order_fmu, table, CONTRACT, ("PistonPosition", "ValveCommand"), {"tau": 0.02})
    plant = maker()
    assert plant.interface == "CoSimulation" and plant.instance.fmi3
    ours = [0.0]
    for k in range(round(DURATION / DT)):
        plant.apply_command({"ValveCommand": command_at(k * DT)})
        plant.advance(DT)
        ours.append(plant.sensors()["PistonPosition"])
    plant.close()
    # validate=False: FMPy refuses pythonfmu3's model description (it declares no independent variable)
    theirs = simulate_fmu(str(first_order_fmu), stop_time=DURATION, step_size=DT, output_interval=DT,
                          input=held_input("u", 0.01), start_values={"tau": 0.02}, output=["y"], validate=False)
    np.testing.assert_allclose(ours, theirs["y"], rtol=1e-12, atol=1e-15)
    # K u held (30 % is 0.3 for a variable without unit): y = K u (1 - exp(-t / tau)) up to 50 ms
    assert ours[50] == pytest.approx(0.002 * 0.3 * (1 - math.exp(-0.05 / 0.02)), rel=1e-12)


def test_a_saved_state_restores_the_run(cylinder_binding):
    plant = cylinder_maker(cylinder_binding, interface="CoSimulation")()
    plant.apply_command({"ValveCommand": 40.0})
    plant.advance(DT)
    saved = plant.save_state()
    for _ in range(20):
        plant.advance(DT)
    first = list(plant.state)
    plant.restore_state(saved)
    assert plant.t == DT
    for _ in range(20):
        plant.advance(DT)
    assert plant.state == first
    plant.close()


def test_step_wall_times_are_kept_and_sensors_convert(cylinder_binding):
    plant = cylinder_maker(cylinder_binding)()
    plant.apply_command({"ValveCommand": 10.0})
    for _ in range(5):
        plant.advance(DT)
    assert len(plant.step_durations) == 5 and all(d > 0 for d in plant.step_durations)  # type: ignore[attr-defined]
    sensors = plant.sensors()
    assert sensors["PressureA"] == pytest.approx(plant.state[2] * 1e-5)  # Pa in the FMU, bar in the model
    assert plant.held_commands == [0.1]   # 10 % of the rated opening as the FMU's fraction
    plant.close()


def test_an_fmu_slower_than_the_period_counts_its_overruns(first_order_fmu):
    table = FmuTable(first_order_fmu, {"ValveCommand": "u"}, {"PistonPosition": "y"})
    maker = fmu_plant_maker(first_order_fmu, table, CONTRACT, ("PistonPosition", "ValveCommand"), {"busy": 1.5e-3})
    plant = maker()
    for _ in range(10):
        plant.apply_command({"ValveCommand": 10.0})
        plant.advance(DT)
    assert plant.overruns == 10 and min(plant.step_durations) > DT   # type: ignore[type-var]
    assert plant.sensors()["PistonPosition"] > 0.0                    # late, and still stepped
    plant.close()


def test_a_dropped_plant_frees_its_fmu_instance(cylinder_binding):
    import gc
    plant = cylinder_maker(cylinder_binding)()
    release = plant.instance._release
    assert release.alive
    del plant
    gc.collect()
    assert not release.alive          # terminated and freed when collected
