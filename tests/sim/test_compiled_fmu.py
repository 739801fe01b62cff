"""The compiled lockstep loop with a co-simulation FMU plant against the node engine, bit for bit.

The C cylinder of ``tests/fmu/cylinder`` (FMI 2.0, its ``fail_at`` and ``nan_at`` parameters
make ``fmi2DoStep`` fail or its outputs NaN) and the cylinder in FMPy's FMI 3.0 source-FMU
template (``tests/fmus``) are bound onto the valve cylinder's own matrix and closed over CAN
by robust-pi: the compiled loop calls their ``SetReal``/``DoStep``/``GetReal`` from machine
code, the node engine through :class:`~hydrahil.plants.fmu.FmuPlant`; the controller's
trace, the wire time of every frame, the counters and the FMU's step count are the same.
"""
from __future__ import annotations

import importlib.util
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fmu_builders import require_tools, template_cylinder_fmu  # noqa: F401  (a fixture)
from test_compiled_lockstep import _assert_same

from hydrahil.cli import main
from hydrahil.commands.common import fmu_summary
from hydrahil.lockstep_run import LockstepRun, run_lockstep
from hydrahil.run_spec import LinkSpec, RunSpec
from hydrahil.sim.compiled import plan as compiled_plans
from hydrahil.sim.compiled import run as compiled_run

pytest.importorskip("numba")

TESTS = Path(__file__).resolve().parents[1]
DBC = TESTS.parent / "dbc" / "valve_cylinder.dbc"
DURATION_S = 0.4

#: An FMU bound onto the valve cylinder's own matrix, signal by signal ({inputs}, {outputs}: its variables).
NATIVE_BINDING = """
dbc = "{dbc}"

[signals]
PistonPosition = "PlantMotion.PistonPosition"
PistonVelocity = "PlantMotion.PistonVelocity"
PressureA      = "PlantPressure.PressureA"
PressureB      = "PlantPressure.PressureB"
ValveCommand   = "ValveCommandFrame.ValveCommand"

[messages]
sensor = ["PlantMotion", "PlantPressure"]
command = ["ValveCommandFrame"]
plant_status = "PlantStatus"
controller_status = "ControllerStatus"

[fmu]
file = "{fmu}"
{extra}
[fmu.inputs]
ValveCommand = "{command}"

[fmu.outputs]
PistonPosition = "{x}"
PistonVelocity = "{v}"
PressureA = "{p_a}"
PressureB = "{p_b}"
"""
#: The variables of the two FMUs.
CYLINDER_VARIABLES = {"command": "u", "x": "x", "v": "v", "p_a": "p_a", "p_b": "p_b"}
TEMPLATE_VARIABLES = {"command": "spool", "x": "position", "v": "velocity", "p_a": "pressure_a",
                      "p_b": "pressure_b"}
#: The template's spool input has no unit: a fraction of the opening (ValveCommand / 100) with
#: the rated opening and area gradient scaled to match (1 "m" of spool is the full opening).
TEMPLATE_PARAMS = {"xv_max": 1.0, "w": 20.75e-6}

LINKS = {  # name: the modelled link of a case
    "clean": LinkSpec(1_000_000, seed=3),
    "lossy": LinkSpec(500_000, seed=7, latency_s=20e-6, jitter_s=120e-6, drop=0.03, corrupt=0.05),
    "slow": LinkSpec(125_000, seed=2),  # overloaded: refused frames, counter jumps, fail-safe
}


@pytest.fixture(scope="session")
def cylinder_fmu(tmp_path_factory) -> Path:
    """The C cylinder of ``tests/fmu/cylinder`` (FMI 2.0, both interfaces), built by FMPy with gcc."""
    require_tools("gcc", "cmake", modules=("fmpy",))
    where = importlib.util.spec_from_file_location("fmu_cylinder_builder", TESTS / "fmu" / "conftest.py")
    assert where is not None and where.loader is not None
    builder = importlib.util.module_from_spec(where)
    where.loader.exec_module(builder)
    return builder.build_source_fmu(builder.HERE / "cylinder", tmp_path_factory.mktemp("cylinder") / "cylinder.fmu")


def _binding(folder: Path, fmu: Path, variables: dict, extra: str = "") -> Path:
    path = folder / f"{fmu.stem}-native.toml"
    path.write_text(NATIVE_BINDING.format(dbc=DBC, fmu=fmu, extra=extra, **variables))
    return path


def _spec(binding: Path, link: str = "clean", **fields) -> RunSpec:
    return RunSpec(binding=str(binding), clock="virtual", duration_s=DURATION_S, link=LINKS[link], **fields)


def _assert_fmu_run_same(spec: RunSpec):
    compiled = compiled_run.run_compiled(spec)
    assert compiled is not None, compiled_plans.compiled_plan(spec)
    nodes = run_lockstep(spec, compiled=False)
    assert isinstance(nodes, LockstepRun)
    _assert_same(compiled, nodes)
    ours, theirs = fmu_summary(compiled.plant.plant)["fmu"], fmu_summary(nodes.plant.plant)["fmu"]
    assert (ours["steps"], ours["failed"]) == (theirs["steps"], theirs["failed"])
    return compiled, nodes


CASES = [("clean", {}), ("lossy", {"reference": "multistep:0.05,0.12,0.02@0.1"}), ("slow", {}),
         ("clean", {"trigger": "cycle", "cycle_s": 2e-3, "law": "robust-pi-printed"})]


@pytest.mark.parametrize(("link", "fields"), CASES, ids=["clean", "lossy-multistep", "slow", "cycle-printed"])
def test_the_fmi2_cylinder_runs_compiled_to_the_bit(cylinder_fmu, tmp_path, link, fields):
    compiled, _ = _assert_fmu_run_same(_spec(_binding(tmp_path, cylinder_fmu, CYLINDER_VARIABLES), link, **fields))
    assert compiled.plant.plant.failed is False
    assert len(compiled.plant.plant.step_durations) == compiled.plant.ticks == 400  # one doStep per 1 ms tick
    if link == "clean" and not fields:
        x = compiled.controller.trace.to_numpy()[:, 2]
        assert abs(x[-1] - 0.1) < 1e-3  # the law has brought the FMU's piston to the step


def test_the_fmi3_template_cylinder_runs_compiled_to_the_bit(template_cylinder_fmu, tmp_path):  # noqa: F811
    binding = _binding(tmp_path, template_cylinder_fmu, TEMPLATE_VARIABLES)
    compiled, _ = _assert_fmu_run_same(_spec(binding, "lossy", params=TEMPLATE_PARAMS))
    assert compiled.plant.plant.instance.fmi3 and compiled.plant.plant.failed is False
    x = compiled.controller.trace.to_numpy()[:, 2]
    assert abs(x[-1] - 0.1) < 2e-3


#: (parameter, steps taken): doStep fails from 0.2 s on (its 201st step), or the outputs are NaN
#: at 0.2 s (after its 200th).
FAILURES = [("fail_at", 201), ("nan_at", 200)]


@pytest.mark.parametrize(("param", "steps"), FAILURES)
def test_a_failing_fmu_faults_the_plant_as_on_the_nodes(cylinder_fmu, tmp_path, param, steps):
    spec = _spec(_binding(tmp_path, cylinder_fmu, CYLINDER_VARIABLES), params={param: 0.2})
    compiled, nodes = _assert_fmu_run_same(spec)
    assert compiled.plant.state.name == nodes.plant.state.name == "FAULT"
    assert compiled.plant.plant.failed and nodes.plant.plant.failed
    assert len(compiled.plant.plant.step_durations) == steps  # none after the failed one
    assert isinstance(run_lockstep(spec), compiled_run.CompiledRun)


def test_the_compiled_fmu_run_is_run_lockstep_s(cylinder_fmu, tmp_path):
    spec = _spec(_binding(tmp_path, cylinder_fmu, CYLINDER_VARIABLES))
    run = run_lockstep(spec)
    assert isinstance(run, compiled_run.CompiledRun)
    summary = fmu_summary(run.plant.plant)["fmu"]
    assert summary["steps"] == 400 and summary["interface"] == "CoSimulation" and summary["step_us"]["max"] > 0
    again = run_lockstep(spec)
    assert np.array_equal(run.controller.trace.to_numpy(), again.controller.trace.to_numpy())


@pytest.mark.parametrize("link", ["clean", "lossy"])
def test_the_model_exchange_cylinder_runs_compiled_to_the_bit(cylinder_fmu, tmp_path, link):
    """Model exchange: the RK4 substeps of the plant's stepper (0.1 ms, ten per tick), in machine code."""
    binding = _binding(tmp_path, cylinder_fmu, CYLINDER_VARIABLES, 'interface = "model-exchange"\n')
    compiled, _ = _assert_fmu_run_same(_spec(binding, link))
    assert compiled.plant.plant.interface == "ModelExchange" and compiled.plant.plant.failed is False
    assert compiled.plant.plant.stepper is not None
    x = compiled.controller.trace.to_numpy()[:, 2]
    assert abs(x[-1] - 0.1) < 2e-3


def test_fmu_specs_the_compiled_loop_does_not_model_fall_back_with_the_reason(cylinder_fmu, tmp_path):
    binding = _binding(tmp_path, cylinder_fmu, CYLINDER_VARIABLES, 'interface = "model-exchange"\n')
    cvode = _spec(binding, fmu_solver="cvode")
    assert "CVode" in compiled_plans.compiled_plan(cvode)
    assert isinstance(run_lockstep(cvode), LockstepRun)
    foreign = TESTS / "fmu" / "conftest.py"   # the cylinder onto the foreign axis DBC (mm, kPa)
    where = importlib.util.spec_from_file_location("fmu_cylinder_binding", foreign)
    assert where is not None and where.loader is not None
    module = importlib.util.module_from_spec(where)
    where.loader.exec_module(module)
    path = tmp_path / "foreign.toml"
    path.write_text(module.CYLINDER_BINDING.format(dbc=module.FOREIGN_DBC, fmu=cylinder_fmu, extra=""))
    spec = replace(_spec(_binding(tmp_path, cylinder_fmu, CYLINDER_VARIABLES)), binding=str(path))
    assert isinstance(compiled_plans.compiled_plan(spec), str)
    assert isinstance(run_lockstep(spec), LockstepRun)


@pytest.mark.parametrize("fmi", ["3.0", "2.0"])
def test_the_exported_valve_cylinder_runs_compiled_to_the_bit(tmp_path, fmi):
    """hydrahil's own plant exported (pythonfmu3 / pythonfmu: Python inside the FMU) with the
    binding onto its drive's matrix that ``export-fmu --binding-out`` writes."""
    require_tools(modules=("pythonfmu3" if fmi == "3.0" else "pythonfmu", "fmpy"))
    fmu, binding = tmp_path / "plant.fmu", tmp_path / "plant.toml"
    assert main(["export-fmu", "--model", "valve-cylinder", "--fmi", fmi, "-o", str(fmu),
                 "--binding-out", str(binding)]) == 0
    compiled, _ = _assert_fmu_run_same(_spec(binding, "lossy", reference="step:0.1"))
    assert compiled.plant.plant.failed is False
