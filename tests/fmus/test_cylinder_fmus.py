"""The valve-controlled cylinder as FMUs from two tool chains, against scipy and hydrahil's plant.

The Modelica model (``sources/ValveCylinder.mo``, compiled by rumoca) and the C source FMU
(``sources/valve_cylinder.c``, built by ``fmpy.build``) write the same equations, restated
below independently for scipy. A held input sequence at 1 ms (spool steps of both signs, one
beyond the rated opening, a load force step) drives ``fmpy.simulate_fmu`` of each.

Tolerances are relative to each quantity's range over the run (7 cm, 3.7 m/s, 16 MPa):

- Model Exchange through FMPy's CVode at ``relative_tolerance=1e-10`` equals the Radau
  reference (rtol 1e-10) within 1e-7 (measured 1.2e-8, the pressures): both are adaptive,
  the figure is what their error controls leave;
- the C FMU's own Co-Simulation (RK4 at 10 us substeps) within 1e-7 (measured 1.3e-8), and
  the same in FMPy's FMI 3.0 template;
- the Modelica and the C FMU agree within 1e-7 (both through CVode; measured below 1e-9);
- hydrahil's ``ValveCylinderPlant`` (RK4 substeps from its spectral bound) within 1e-3
  (measured 8e-7 position, 4e-6 velocity, 2.7e-4 pressure A near supply pressure).

The sequence keeps both chambers between 1 and 17.1 MPa and the piston inside the stroke, so
neither the cavitation floor nor the end stops of hydrahil's plant act (the FMUs have neither).
"""
from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import fmpy
import fmpy.validation
import numpy as np
import pytest
from fmpy.model_description import ValidationError
from held_inputs import simulate_held
from scipy.integrate import solve_ivp

from hydrahil.plants.valve_cylinder import ValveCylinderParams, ValveCylinderPlant

DT = 1e-3  # the plant tick [s]
SPOOL = np.repeat([3e-4, 1e-4, -2e-4, 1.5e-3, 5e-4], 20)  # held spool [m]; 1.5 mm clips to 1 mm
LOAD_FORCE = np.repeat([0.0, 100.0], 50)  # held load force [N]
OUTPUTS = ("position", "velocity", "pressure_a", "pressure_b")

# Table 1 of the book's chapter 1, the laminar transition and rated opening of hydrahil's plant.
PS, PT, M, D, BETA, K, A, V0, RHO, CD, W, L, DP_LAM, XV_MAX = (
    17e6, 0.0, 12.3, 250.0, 689e6, 30e3, 6.33e-4, 88.7e-6, 847.0, 0.6, 20.75e-3, 0.5, 1e5, 1e-3)
X_START = 0.05  # [m], at rest without load force
START = (X_START, 0.0, (PS + K * X_START / A) / 2, (PS - K * X_START / A) / 2)


def cylinder_rates(t: float, state: np.ndarray, spool: float, load_force: float) -> list[float]:
    """``d/dt [x, v, p1, p2]`` [SI] of the cylinder with the spool [m] and load force [N] held."""
    x, v, p1, p2 = state
    xv = min(max(spool, -XV_MAX), XV_MAX)

    def edge(dp: float) -> float:  # flow of one metering edge [m^3/s]
        return CD * W * xv * math.sqrt(2.0 / RHO) * dp / (dp * dp + DP_LAM * DP_LAM) ** 0.25

    q1, q2 = (edge(PS - p1), edge(p2 - PT)) if xv >= 0 else (edge(p1 - PT), edge(PS - p2))
    return [v, (A * (p1 - p2) - D * v - K * x - load_force) / M,
            BETA / (V0 + A * x) * (q1 - A * v), BETA / (V0 + A * (L - x)) * (A * v - q2)]


@pytest.fixture(scope="module")
def reference() -> np.ndarray:
    """Radau (rtol 1e-10) of :func:`cylinder_rates`, restarted where a held input changes,
    sampled every tick: shape ``(n + 1, 4)``."""
    rows = [np.array(START)]
    k = 0
    while k < len(SPOOL):
        end = k
        while end < len(SPOOL) and (SPOOL[end], LOAD_FORCE[end]) == (SPOOL[k], LOAD_FORCE[k]):
            end += 1
        sol = solve_ivp(cylinder_rates, (k * DT, end * DT), rows[-1], method="Radau", rtol=1e-10,
                        atol=[1e-12, 1e-10, 1e-3, 1e-3], args=(SPOOL[k], LOAD_FORCE[k]),
                        t_eval=DT * np.arange(k + 1, end + 1))
        assert sol.success, sol.message
        rows.extend(sol.y.T)
        k = end
    return np.array(rows)


def run(fmu, **options) -> np.ndarray:
    return simulate_held(fmu, DT, {"spool": SPOOL, "load_force": LOAD_FORCE}, OUTPUTS, **options)


def relative_error(states: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Largest error of each column over the run, relative to the column's range in ``reference``."""
    return np.abs(states - reference).max(axis=0) / np.ptp(reference, axis=0)


def test_the_sequence_stays_clear_of_cavitation_and_end_stops(reference):
    position, pressures = reference[:, 0], reference[:, 2:]
    assert 0.0 < position.min() and position.max() < L
    assert pressures.min() > 0.5e6


def test_modelica_fmu_is_refused_by_fmpy_validation_for_its_relation_start_values(modelica_cylinder_fmu):
    """rumoca 0.9.13 writes the relation memory of an ``if`` as ``start="[0]"``, which the FMI
    schema refuses; FMPy's words are quoted. Every other run here passes ``validate=False``."""
    problems = fmpy.validation.validate_fmu(str(modelica_cylinder_fmu))
    assert problems and all("'[0]' is not a valid value of the atomic type 'xs:double'" in p for p in problems)
    with pytest.raises(ValidationError, match=r"Failed to validate modelDescription\.xml"):
        fmpy.read_model_description(str(modelica_cylinder_fmu))


def test_modelica_fmi3_fmu_is_refused_by_fmpy(modelica_cylinder_fmi3_fmu, monkeypatch):
    """rumoca's FMI 3.0 target: its modelDescription fails FMPy's validation (no independent
    variable, units not defined, start values of calculated variables) and FMPy cannot load
    its binary, which lacks a function of the standard."""
    problems = fmpy.validation.validate_fmu(str(modelica_cylinder_fmi3_fmu))
    assert "Exactly one independent variable must be defined." in problems
    assert 'The unit "Pa" of variable "pressure_a" (line 75) is not defined.' in problems
    # FMPy changes into the binary's folder to load it and stays there when loading fails:
    # the working directory comes back at teardown.
    monkeypatch.chdir(Path.cwd())
    with pytest.raises(AttributeError, match="undefined symbol: fmi3ActivateModelPartition"):
        fmpy.simulate_fmu(str(modelica_cylinder_fmi3_fmu), validate=False, fmi_type="ModelExchange", stop_time=DT)


def test_c_fmu_passes_fmpy_validation(c_cylinder_fmu):
    assert fmpy.validation.validate_fmu(str(c_cylinder_fmu)) == []


def test_modelica_model_exchange_equals_scipy(modelica_cylinder_fmu, reference):
    states = run(modelica_cylinder_fmu, fmi_type="ModelExchange", relative_tolerance=1e-10, validate=False)
    assert relative_error(states, reference).max() < 1e-7


def test_c_model_exchange_equals_scipy(c_cylinder_fmu, reference):
    states = run(c_cylinder_fmu, fmi_type="ModelExchange", relative_tolerance=1e-10)
    assert relative_error(states, reference).max() < 1e-7


def test_c_co_simulation_equals_scipy(c_cylinder_fmu, reference):
    states = run(c_cylinder_fmu, fmi_type="CoSimulation")
    assert relative_error(states, reference).max() < 1e-7


def test_template_fmi3_co_simulation_equals_scipy(template_cylinder_fmu, reference):
    """The same rates in FMPy's own FMI 3.0 source-FMU template, RK4 at 10 us substeps."""
    assert fmpy.validation.validate_fmu(str(template_cylinder_fmu)) == []
    states = run(template_cylinder_fmu, fmi_type="CoSimulation")
    assert relative_error(states, reference).max() < 1e-7


def test_modelica_and_c_fmus_agree(modelica_cylinder_fmu, c_cylinder_fmu):
    modelica = run(modelica_cylinder_fmu, fmi_type="ModelExchange", relative_tolerance=1e-10, validate=False)
    c = run(c_cylinder_fmu, fmi_type="ModelExchange", relative_tolerance=1e-10)
    assert relative_error(modelica, c).max() < 1e-7


def test_hydrahil_plant_follows_the_fmus(c_cylinder_fmu, reference):
    """hydrahil's own plant, one ``advance`` per tick with the same held inputs."""
    plant = ValveCylinderPlant(ValveCylinderParams(), x0=X_START)
    assert np.allclose(plant.state[:4], START, rtol=1e-15)
    states = [list(plant.state[:4])]
    for spool, load_force in zip(SPOOL, LOAD_FORCE, strict=True):
        if plant.params.F0 != load_force:
            plant.params = plant.params.with_overrides(F0=float(load_force))
        plant.apply_command({"ValveCommand": 100.0 * spool / XV_MAX})
        plant.advance(DT)
        states.append(list(plant.state[:4]))
    fmu = run(c_cylinder_fmu, fmi_type="CoSimulation")
    assert relative_error(np.array(states), reference).max() < 1e-3
    assert relative_error(np.array(states), fmu).max() < 1e-3


def test_c_fmu_state_restored_repeats_the_run_bit_for_bit(c_cylinder_fmu, tmp_path):
    """``canGetAndSetFMUstate``: a state saved after 50 steps, restored (also through its
    serialized bytes), gives the same next 50 steps to the bit."""
    description = fmpy.read_model_description(str(c_cylinder_fmu))
    refs = {v.name: v.valueReference for v in description.modelVariables}
    assert description.coSimulation.canGetAndSetFMUstate and description.coSimulation.canSerializeFMUstate
    fmu = fmpy.instantiate_fmu(fmpy.extract(str(c_cylinder_fmu), str(tmp_path)), description,
                               fmi_type="CoSimulation")
    outputs = [refs[name] for name in OUTPUTS]

    def steps(first: int, last: int) -> list[list[float]]:
        rows = []
        for k in range(first, last):
            fmu.setReal([refs["spool"], refs["load_force"]], [SPOOL[k], LOAD_FORCE[k]])
            fmu.doStep(currentCommunicationPoint=k * DT, communicationStepSize=DT)
            rows.append(fmu.getReal(outputs))
        return rows

    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        steps(0, 50)
        saved = fmu.getFMUstate()
        first = steps(50, 100)
        fmu.setFMUstate(saved)
        assert steps(50, 100) == first
        fmu.setFMUstate(fmu.deSerializeFMUstate(fmu.serializeFMUstate(saved)))
        assert steps(50, 100) == first
        fmu.freeFMUstate(saved)
        fmu.terminate()
    finally:
        fmu.freeInstance()


def test_c_fmu_step_with_a_value_not_finite_returns_fmi2error(c_cylinder_fmu):
    """The frame checks every value after a step: a parameter set to NaN makes ``fmi2DoStep``
    return ``fmi2Error`` (what an FMU plant must turn into a fail-safe).

    Run in a process of its own: in a process that had loaded the pythonfmu FMUs of
    ``tests/fmu_export`` and used this C FMU's saved states, this error path died of SIGSEGV
    inside ``fmi2DoStep``; alone it does not."""
    script = (f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
              "from fmpy.fmi1 import FMICallException\n"
              "from test_cylinder_fmus import run\n"
              "try:\n"
              f"    run({str(c_cylinder_fmu)!r}, fmi_type='CoSimulation', start_values={{'beta': float('nan')}})\n"
              "except FMICallException as exc:\n"
              "    print(exc)\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert re.search(r"fmi2DoStep failed with status 3 \(error\)", done.stdout), done.stdout
