"""Every test FMU run as hydrahil's plant equals FMPy's own ``simulate_fmu`` of it.

Each FMU of this folder runs as :class:`~hydrahil.plants.fmu.FmuPlant` ticks as the plant
engine steps it (the input held since the tick before, then one ``doStep``, or the RK4 or
CVode substeps of model exchange, then the outputs read), and through ``simulate_fmu`` with
the same held inputs as a step table (:func:`held_inputs.held_signal`), sampled after each
step (:func:`fmpy_as_sampled`), at the same step. The bounds, relative to each output's
range over the run, measured figures in brackets:

- **co-simulation** within 1e-12 (6e-15 or less): both make the same FMI calls in the same
  order. The last bits differ as the communication points do: the plant adds ``dt`` to its
  time each tick, FMPy multiplies ``n dt`` and steps by the difference. rumoca's forward
  Euler at a tenth of the step amplifies those bits (it is near its stability limit here):
  within 1e-9 (4.6e-11);
- **model exchange** against FMPy's CVode at ``relative_tolerance`` 1e-10, the solution an
  integrator should meet: FMPy's only fixed-step solver is forward Euler, whose own (first
  order) error would swamp RK4's. hydrahil's RK4 at 10 us substeps (the C Co-Simulation's)
  within 1e-7 for the cylinders (1.2e-8 C, 1.3e-8 Modelica); at its default 0.1 ms for the
  accumulator, whose pressure is piecewise linear (RK4 is exact there) and whose state
  events it locates by bisection, within 1e-8 (2.7e-10, CVode's own error); hydrahil's
  CVode (rtol 1e-8, restarted every tick) within 5e-6 (7.2e-7 both cylinders, 2.7e-10
  accumulator).

After each tick only: at the start FMPy has set the first input during initialisation, the
plant has had no command yet (a direct feedthrough output differs there).

The Real outputs are compared (the plant binds Real/Float64 variables); the discrete ones
(the accumulator's ``pump_on`` and ``starts``, the amplifier's counter and flag) are the
subject of ``test_event_fmus.py``. rumoca's FMI 3.0 FMU cannot be loaded at all (its test
in ``test_cylinder_fmus.py``); its FMI 2.0 one fails FMPy's validation, so FMPy runs it with
``validate=False`` (hydrahil quotes the problems as warnings and runs it); its Co-Simulation
is forward Euler and inaccurate, and still equals FMPy's run of it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import fmpy
import numpy as np
import pytest
from held_inputs import held_signal
from test_cylinder_fmus import LOAD_FORCE, SPOOL
from test_event_fmus import AMPLIFIER_STEP, COMMAND, DEMAND, SERVO_COMMAND

from hydrahil.plants.fmu import FmuPlant
from hydrahil.plants.fmu.archive import open_fmu
from hydrahil.plants.fmu.solvers import DEFAULT_MAX_STEP
from hydrahil.plants.fmu.variables import BoundVariable, FmuVariables

DT = 1e-3  # the plant tick [s]
CYLINDER = {"spool": SPOOL, "load_force": LOAD_FORCE}
CYLINDER_OUTPUTS = ("position", "velocity", "pressure_a", "pressure_b")


@dataclass(frozen=True)
class Case:
    """One FMU through one interface (and integrator), its held inputs and Real outputs."""

    fixture: str
    interface: str
    inputs: dict
    outputs: tuple[str, ...]
    bound: float
    solver: str = "rk4"
    max_step: float = DEFAULT_MAX_STEP
    step: float = DT
    options: dict = field(default_factory=dict)

    def __str__(self) -> str:
        solver = f"-{self.solver}" if self.interface == "ModelExchange" else ""
        return f"{self.fixture}-{self.interface}{solver}"


CO_SIMULATION = 1e-12
RK4_CYLINDER = 1e-7
CVODE = 5e-6
CASES = [
    Case("c_cylinder_fmu", "CoSimulation", CYLINDER, CYLINDER_OUTPUTS, CO_SIMULATION),
    Case("c_cylinder_fmu", "ModelExchange", CYLINDER, CYLINDER_OUTPUTS, RK4_CYLINDER, max_step=1e-5),
    Case("c_cylinder_fmu", "ModelExchange", CYLINDER, CYLINDER_OUTPUTS, CVODE, solver="cvode"),
    Case("modelica_cylinder_fmu", "CoSimulation", CYLINDER, CYLINDER_OUTPUTS, 1e-9, options={"validate": False}),
    Case("modelica_cylinder_fmu", "ModelExchange", CYLINDER, CYLINDER_OUTPUTS, RK4_CYLINDER, max_step=1e-5,
         options={"validate": False}),
    Case("modelica_cylinder_fmu", "ModelExchange", CYLINDER, CYLINDER_OUTPUTS, CVODE, solver="cvode",
         options={"validate": False}),
    Case("template_cylinder_fmu", "CoSimulation", CYLINDER, CYLINDER_OUTPUTS, CO_SIMULATION),
    Case("c_accumulator_fmu", "CoSimulation", {"demand": DEMAND}, ("pressure", "net_flow"), CO_SIMULATION),
    Case("c_accumulator_fmu", "ModelExchange", {"demand": DEMAND}, ("pressure", "net_flow"), 1e-8),
    Case("c_accumulator_fmu", "ModelExchange", {"demand": DEMAND}, ("pressure", "net_flow"), CVODE, solver="cvode"),
    Case("python_servo_valve_fmu", "CoSimulation", {"command": SERVO_COMMAND}, ("spool",), CO_SIMULATION),
    Case("python_amplifier_fmu", "CoSimulation", {"command": COMMAND}, ("current",), CO_SIMULATION,
         step=AMPLIFIER_STEP),
]


def run_as_plant(fmu, case: Case) -> np.ndarray:
    """The outputs of ``fmu`` as hydrahil's plant, at the start and after each tick: ``(n + 1, outputs)``."""
    archive = open_fmu(fmu, case.interface)
    refs = {v.name: v.valueReference for v in archive.description.modelVariables}
    commands = tuple(BoundVariable(name, name, refs[name], "", 1.0) for name in case.inputs)
    outputs = tuple(BoundVariable(name, name, refs[name], "", 1.0) for name in case.outputs)
    plant = FmuPlant(archive, FmuVariables(commands, outputs, ()), case.solver, case.max_step)
    assert plant.interface == case.interface
    rows = [list(plant.state)]
    try:
        for k in range(len(next(iter(case.inputs.values())))):
            plant.apply_command({name: float(values[k]) for name, values in case.inputs.items()})
            plant.advance(case.step)
            rows.append(list(plant.state))
    finally:
        plant.close()
    return np.array(rows)


def fmpy_as_sampled(fmu, case: Case, **options) -> np.ndarray:
    """``simulate_fmu`` of ``fmu`` with the case's held inputs, at each tick's end as the plant
    samples it: ``(n + 1, outputs)``. Where FMPy records two rows at a time, the plant's is the
    last (after the FMU's own event there) except at a step of the held inputs, where the
    plant samples before the input steps (the first row: a direct feedthrough shows the old input)."""
    n = len(next(iter(case.inputs.values())))
    result = fmpy.simulate_fmu(str(fmu), stop_time=n * case.step, output_interval=case.step,
                               input=held_signal(case.step, case.inputs), output=list(case.outputs), **options)
    times = case.step * np.arange(n + 1)
    tolerance = 1e-9 * case.step
    last = np.searchsorted(result["time"], times + tolerance, side="right") - 1
    first = np.searchsorted(result["time"], times - tolerance, side="left")
    held = np.array([case.inputs[name] for name in case.inputs])
    stepped = np.zeros(n + 1, dtype=bool)
    stepped[1:n] = np.any(held[:, 1:] != held[:, :-1], axis=0)
    rows = np.where(stepped, first, last)
    assert np.allclose(result["time"][rows], times, rtol=0.0, atol=tolerance)
    return np.column_stack([np.asarray(result[name][rows], dtype=float) for name in case.outputs])


@pytest.mark.parametrize("case", CASES, ids=str)
def test_fmu_as_plant_equals_fmpy_simulate_fmu(case, request):
    fmu = request.getfixturevalue(case.fixture)
    ours = run_as_plant(fmu, case)
    if case.interface == "ModelExchange":
        options = {"relative_tolerance": 1e-10, **case.options}
    else:
        options = case.options
    theirs = fmpy_as_sampled(fmu, case, fmi_type=case.interface, **options)
    assert ours.shape == theirs.shape
    # after each tick; at the start FMPy has set the first input, the plant has had no command yet
    ours, theirs = ours[1:], theirs[1:]
    error = np.abs(ours - theirs).max(axis=0) / np.ptp(theirs, axis=0)
    assert np.all(error <= case.bound), error
    assert np.all(np.ptp(theirs, axis=0) > 0)   # every compared output moves
