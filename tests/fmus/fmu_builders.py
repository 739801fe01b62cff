"""Test FMUs built at test time from tool chains independent of hydrahil.

Each builder writes one ``.fmu`` into a folder and returns its path:

- :func:`build_modelica_fmu`: a Modelica model compiled by ``rumoca`` to FMI 2.0 C sources
  (its ``fmi2`` target; :func:`build_modelica_fmi3_fmu` its ``fmi3`` one), the shared
  library built with gcc as rumoca's own ``build.sh`` does;
- :func:`build_c_fmu`: a hand-written FMI 2.0 source FMU (``sources/NAME.xml`` as its
  modelDescription, ``sources/NAME.c`` with ``sources/fmi2_frame.c``) whose binary
  ``fmpy.build.build_platform_binary`` compiles (CMake, gcc, -O2);
- :func:`build_template_fmu`: FMPy's own FMI 3.0 source-FMU template, edited into the
  cylinder as a user would, built the same way;
- :func:`build_python_fmu`: an FMI 3.0 Co-Simulation slave in Python packed by ``pythonfmu3``
  (its wheel carries the binaries that embed the interpreter); :func:`build_python_fmi2_fmu`
  an FMI 2.0 one by ``pythonfmu``.

:func:`fmu_fixture` turns a builder into a session-scoped pytest fixture that builds once per
session into a temporary folder; it skips with the reason where gcc, cmake or the Python
package is missing and fails instead when ``CI`` is set. Other test folders import the
fixtures from here (``from fmu_builders import c_cylinder_fmu``) to run these FMUs.
"""
from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest

SOURCES = Path(__file__).resolve().parent / "sources"

#: The C sources' FMI 2.0 frame, copied beside each model file.
FRAME = "fmi2_frame.c"

#: Compiler flags of every binary built here.
C_FLAGS = "-O2"


def require_tools(*programs: str, modules: tuple[str, ...] = ()) -> None:
    """Skip the calling test where a program is off the PATH or a Python package is not
    installed, with the reason; fail instead under ``CI``."""
    absent = [p for p in programs if shutil.which(p) is None]
    absent += [m for m in modules if importlib.util.find_spec(m) is None]
    if absent:
        reason = f"{', '.join(absent)} not found: the test FMU cannot be built"
        if os.environ.get("CI"):
            pytest.fail(reason)
        pytest.skip(reason)


def build_c_fmu(name: str, out_dir: Path) -> Path:
    """``NAME.fmu`` from ``sources/NAME.xml`` and ``sources/NAME.c`` (with the frame and the
    shared headers), its binary built by ``fmpy.build`` with gcc at -O2."""
    unzipped = out_dir / f"{name}.unzipped"
    shutil.rmtree(unzipped, ignore_errors=True)
    (unzipped / "sources").mkdir(parents=True)
    shutil.copy(SOURCES / f"{name}.xml", unzipped / "modelDescription.xml")
    shutil.copy(SOURCES / f"{name}.c", unzipped / "sources")
    return compile_and_pack(name, unzipped, out_dir)


def compile_and_pack(name: str, unzipped: Path, out_dir: Path) -> Path:
    """``out_dir/NAME.fmu`` from the unzipped source FMU: the frame and the shared headers copied
    into its ``sources/``, its binary built by ``fmpy.build.build_platform_binary`` (CMake, gcc
    -O2); the sources stay in the FMU."""
    from fmpy.build import build_platform_binary
    from fmpy.util import create_zip_archive

    for shared in (SOURCES / FRAME, *sorted(SOURCES.glob("*.h"))):
        shutil.copy(shared, unzipped / "sources")
    build_dir = out_dir / f"{name}.cmake"
    build_dir.mkdir(exist_ok=True)
    build_platform_binary(unzipped, build_dir, cmake_options={"CMAKE_C_FLAGS_RELEASE:STRING": C_FLAGS,
                                                              "CMAKE_C_COMPILER:FILEPATH": shutil.which("gcc") or "gcc"})
    fmu = out_dir / f"{name}.fmu"
    create_zip_archive(fmu, unzipped)
    return fmu


def build_modelica_fmu(name: str, out_dir: Path, target: str = "fmi2") -> Path:
    """``NAME.fmu`` from model ``NAME`` of ``sources/NAME.mo``: rumoca's ``fmi2`` (or ``fmi3``)
    target, Model Exchange and a forward-Euler Co-Simulation of its own, compiled by gcc at -O2."""
    import fmpy
    import rumoca
    from fmpy.util import create_zip_archive

    unzipped = out_dir / f"{name}.unzipped"
    shutil.rmtree(unzipped, ignore_errors=True)
    rumoca.load(str(SOURCES / f"{name}.mo"), model=name).codegen(target).save_all(str(unzipped))
    (unzipped / "build.sh").unlink()  # rumoca's packing script; the same gcc line runs here
    binaries = unzipped / "binaries" / (fmpy.platform if target == "fmi2" else fmpy.platform_tuple)
    binaries.mkdir(parents=True)
    library = binaries / f"{name}{fmpy.sharedLibraryExtension}"
    subprocess.run(["gcc", "-shared", "-fPIC", C_FLAGS, "-o", str(library),
                    str(unzipped / "sources" / f"{name}.c"), "-lm"], check=True, capture_output=True)
    fmu = out_dir / f"{name}.fmu"
    create_zip_archive(fmu, unzipped)
    return fmu


def build_modelica_fmi3_fmu(name: str, out_dir: Path) -> Path:
    """:func:`build_modelica_fmu` with rumoca's ``fmi3`` target."""
    return build_modelica_fmu(name, out_dir, target="fmi3")


#: Variables of the template cylinder: name, causality, variability, start, unit, description
#: (the template writes no unit attributes: the unit goes into the description).
TEMPLATE_CYLINDER_VARIABLES = (
    ("time", "independent", "continuous", None, "s", "simulation time"),
    ("spool", "input", "continuous", "0", "m", "spool position command, clipped to +-xv_max"),
    ("load_force", "input", "continuous", "0", "N", "external load force against the piston"),
    ("position", "output", "continuous", None, "m", "piston position"),
    ("velocity", "output", "continuous", None, "m/s", "piston velocity"),
    ("pressure_a", "output", "continuous", None, "Pa", "chamber A pressure"),
    ("pressure_b", "output", "continuous", None, "Pa", "chamber B pressure"),
    *((name, "parameter", "fixed", start, unit, description) for name, start, unit, description in (
        ("Ps", "17e6", "Pa", "supply pressure"), ("Pt", "0", "Pa", "tank pressure"),
        ("m", "12.3", "kg", "moving mass"), ("d", "250", "N.s/m", "viscous friction"),
        ("beta", "689e6", "Pa", "bulk modulus of the oil"), ("k", "30e3", "N/m", "load stiffness"),
        ("A", "6.33e-4", "m2", "piston area, both sides"), ("V0", "88.7e-6", "m3", "line volume per side"),
        ("rho", "847", "kg/m3", "oil density"), ("Cd", "0.6", None, "discharge coefficient"),
        ("w", "20.75e-3", "m", "orifice area gradient"), ("L", "0.5", "m", "stroke"),
        ("dp_lam", "1e5", "Pa", "laminar transition of the orifice"), ("xv_max", "1e-3", "m", "rated spool opening"),
        ("max_step", "1e-5", "s", "longest RK4 substep"))),
)

#: The template's placeholder bodies and what replaces them (the user's edits of ``sources/model.c``).
TEMPLATE_EDITS = (
    ("fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {\n    UNUSED(instance);\n    return fmi3OK;\n}",
     '#include "valve_cylinder_fmi3_step.c"\n\n'
     "fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {\n"
     "    cylinder_initialize((Model*)instance);\n    return fmi3OK;\n}"),
    ("    UNUSED(instance);\n    UNUSED(currentCommunicationPoint);\n    UNUSED(communicationStepSize);\n"
     "    UNUSED(noSetFMUStatePriorToCurrentPoint);\n    UNUSED(eventHandlingNeeded);\n"
     "    UNUSED(terminateSimulation);\n    UNUSED(earlyReturn);\n    UNUSED(lastSuccessfulTime);\n",
     "    UNUSED(noSetFMUStatePriorToCurrentPoint);\n"
     "    cylinder_step((Model*)instance, currentCommunicationPoint, communicationStepSize);\n"
     "    *eventHandlingNeeded = fmi3False;\n    *terminateSimulation = fmi3False;\n    *earlyReturn = fmi3False;\n"
     "    *lastSuccessfulTime = currentCommunicationPoint + communicationStepSize;\n"),
)


def build_template_fmu(name: str, out_dir: Path) -> Path:
    """``NAME.fmu``: FMPy's own FMI 3.0 Co-Simulation source-FMU template
    (``fmpy.template.create_fmu``) for the cylinder's variables, its placeholder
    initialisation and step replaced as a user edits them (:data:`TEMPLATE_EDITS`, the code in
    ``sources/valve_cylinder_fmi3_step.c``), built by ``fmpy.build``."""
    import fmpy
    from fmpy.model_description import (
        CoSimulation,
        DefaultExperiment,
        ModelDescription,
        ModelVariable,
        Unknown,
    )
    from fmpy.template import create_fmu

    description = ModelDescription(fmiVersion="3.0", modelName=name, instantiationToken=f"{{hydrahil-test-{name}}}",
                                   description="Valve-controlled symmetric cylinder from FMPy's source-FMU template",
                                   generationTool="fmpy.template, edited",
                                   generationDateAndTime="2026-01-01T00:00:00Z")
    description.coSimulation = CoSimulation(modelIdentifier="model")
    description.defaultExperiment = DefaultExperiment(startTime="0", stopTime="0.2", stepSize="1e-3")
    for vr, (variable, causality, variability, start, unit, text) in enumerate(TEMPLATE_CYLINDER_VARIABLES):
        entry = ModelVariable(name=variable, valueReference=vr, type="Float64", causality=causality,
                              variability=variability, start=start,
                              description=f"{text} [{unit}]" if unit else text)
        description.modelVariables.append(entry)
        if causality == "output":
            description.outputs.append(Unknown(variable=entry))
            description.initialUnknowns.append(Unknown(variable=entry))
    template = out_dir / f"{name}.template.fmu"
    create_fmu(description, template)
    unzipped = Path(fmpy.extract(str(template), str(out_dir / f"{name}.unzipped")))
    model_c = unzipped / "sources" / "model.c"
    source = model_c.read_text()
    for placeholder, edit in TEMPLATE_EDITS:
        if source.count(placeholder) != 1:
            raise RuntimeError(f"FMPy's template changed: the placeholder to edit is not found once:\n{placeholder}")
        source = source.replace(placeholder, edit)
    model_c.write_text(source)
    shutil.copy(SOURCES / "valve_cylinder_fmi3_step.c", unzipped / "sources")
    return compile_and_pack(name, unzipped, out_dir)


def build_python_fmu(name: str, out_dir: Path) -> Path:
    """``NAME.fmu`` (FMI 3.0) packed by pythonfmu3 from the slave class ``NAME`` in ``sources/NAME.py``."""
    from pythonfmu3.builder import FmuBuilder

    return Path(FmuBuilder.build_FMU(SOURCES / f"{name}.py", dest=out_dir))


def build_python_fmi2_fmu(name: str, out_dir: Path) -> Path:
    """``NAME.fmu`` (FMI 2.0) packed by pythonfmu from the slave class ``NAME`` in ``sources/NAME.py``."""
    from pythonfmu.builder import FmuBuilder

    return Path(FmuBuilder.build_FMU(SOURCES / f"{name}.py", dest=out_dir))


def fmu_fixture(builder: Callable[[str, Path], Path], name: str, *programs: str,
                modules: tuple[str, ...] = ()) -> Callable[..., Path]:
    """A session-scoped fixture that builds ``name`` with ``builder`` once into a temporary folder.

    Skips with the reason where one of ``programs`` or ``modules`` is missing; fails instead
    under ``CI``, so a CI run never passes without the FMUs.
    """
    @pytest.fixture(scope="session")
    def fixture(tmp_path_factory) -> Path:
        require_tools(*programs, modules=modules)
        return builder(name, tmp_path_factory.mktemp(name))

    return fixture


#: The Modelica valve-controlled cylinder by rumoca (FMI 2.0 ME + Euler CS).
modelica_cylinder_fmu = fmu_fixture(build_modelica_fmu, "ValveCylinder", "gcc", modules=("rumoca", "fmpy"))
#: The same model by rumoca's FMI 3.0 target: an FMU a plant must refuse (FMPy's validation lists
#: 35 problems, its binary lacks ``fmi3ActivateModelPartition``).
modelica_cylinder_fmi3_fmu = fmu_fixture(build_modelica_fmi3_fmu, "ValveCylinder", "gcc", modules=("rumoca", "fmpy"))
#: The C valve-controlled cylinder (FMI 2.0 ME + RK4 CS).
c_cylinder_fmu = fmu_fixture(build_c_fmu, "valve_cylinder", "gcc", "cmake", modules=("fmpy",))
#: The C valve-controlled cylinder in FMPy's FMI 3.0 source-FMU template (CS, RK4).
template_cylinder_fmu = fmu_fixture(build_template_fmu, "template_cylinder", "gcc", "cmake", modules=("fmpy",))
#: The C accumulator charging circuit: time event, state events, discrete states, direct feedthrough.
c_accumulator_fmu = fmu_fixture(build_c_fmu, "accumulator_charger", "gcc", "cmake", modules=("fmpy",))
#: The Python valve amplifier by pythonfmu3 (FMI 3.0 CS): direct feedthrough, counter, time event.
python_amplifier_fmu = fmu_fixture(build_python_fmu, "ValveAmplifier", modules=("pythonfmu3", "fmpy"))
#: The Python servo valve by pythonfmu (FMI 2.0 CS): a first-order lag, a discrete output, no units.
python_servo_valve_fmu = fmu_fixture(build_python_fmi2_fmu, "ServoValve", modules=("pythonfmu", "fmpy"))
