"""Test FMUs built at test time from tool chains independent of hydrahil.

Each builder writes one ``.fmu`` into a folder and returns its path:

- :func:`build_modelica_fmu`: a Modelica model compiled by ``rumoca`` to FMI 2.0 C sources
  (its ``fmi2`` target), the shared library built with gcc as rumoca's own ``build.sh`` does;
- :func:`build_c_fmu`: a hand-written FMI 2.0 source FMU (``sources/NAME.xml`` as its
  modelDescription, ``sources/NAME.c`` with ``sources/fmi2_frame.c``) whose binary
  ``fmpy.build.build_platform_binary`` compiles (CMake, gcc, -O2);
- :func:`build_python_fmu`: an FMI 3.0 Co-Simulation slave in Python packed by ``pythonfmu3``
  (its wheel carries the binaries that embed the interpreter).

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


def build_python_fmu(name: str, out_dir: Path) -> Path:
    """``NAME.fmu`` packed by pythonfmu3 from the slave class ``NAME`` in ``sources/NAME.py``."""
    from pythonfmu3.builder import FmuBuilder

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
#: The C accumulator charging circuit: time event, state events, discrete states, direct feedthrough.
c_accumulator_fmu = fmu_fixture(build_c_fmu, "accumulator_charger", "gcc", "cmake", modules=("fmpy",))
#: The Python valve amplifier by pythonfmu3 (FMI 3.0 CS): direct feedthrough, counter, time event.
python_amplifier_fmu = fmu_fixture(build_python_fmu, "ValveAmplifier", modules=("pythonfmu3", "fmpy"))
