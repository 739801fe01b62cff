"""FMUs built at test time: the C cylinder (FMI 2.0, both interfaces) and a Python first-order lag (FMI 3.0).

The cylinder's C source and model description are in ``cylinder/``; FMPy's source-FMU
machinery (:func:`fmpy.build.build_platform_binary`, CMake and gcc) compiles it. The
lag is built by pythonfmu3 from ``first_order.py``.
"""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
FOREIGN_DBC = HERE.parent / "data" / "foreign_cylinder.dbc"

#: The cylinder FMU bound onto the foreign cylinder axis (no spool feedback: the FMU has none).
CYLINDER_BINDING = """
dbc = "{dbc}"

[signals]
PistonPosition = "CYL_POS.Position"
PistonVelocity = "CYL_POS.Speed"
PressureA      = "CYL_PRESS.PressA"
PressureB      = "CYL_PRESS.PressB"
ValveCommand   = "VALVE_CMD.SpoolSetpoint"

[messages]
sensor = ["CYL_POS", "CYL_PRESS"]
command = ["VALVE_CMD"]

[constants]
"VALVE_CMD.Enable" = 1

[fmu]
file = "{fmu}"
{extra}
[fmu.inputs]
ValveCommand = "u"
supply_pressure = "p_s"

[fmu.outputs]
PistonPosition = "x"
PistonVelocity = "v"
PressureA = "p_a"
PressureB = "p_b"
"""


def build_source_fmu(source: Path, target: Path) -> Path:
    """Compile the FMU sources in ``source`` (modelDescription.xml, *.c) into ``target`` with FMPy."""
    from fmpy.build import build_platform_binary
    from fmpy.util import create_zip_archive

    unzipdir = target.parent / f"{target.stem}-unzipped"
    (unzipdir / "sources").mkdir(parents=True)
    shutil.copy(source / "modelDescription.xml", unzipdir)
    for file in source.glob("*.c"):
        shutil.copy(file, unzipdir / "sources")
    build_platform_binary(unzipdir, build_dir=None)
    create_zip_archive(target, unzipdir)
    return target


@pytest.fixture(scope="session")
def cylinder_fmu(tmp_path_factory) -> Path:
    """The C cylinder FMU (FMI 2.0, co-simulation and model exchange, linux64 binary)."""
    return build_source_fmu(HERE / "cylinder", tmp_path_factory.mktemp("cylinder") / "cylinder.fmu")


@pytest.fixture(scope="session")
def first_order_fmu(tmp_path_factory) -> Path:
    """The Python first-order lag FMU (FMI 3.0 co-simulation, pythonfmu3)."""
    from pythonfmu3 import FmuBuilder
    return FmuBuilder.build_FMU(HERE / "first_order.py", dest=tmp_path_factory.mktemp("first_order"))


@pytest.fixture
def cylinder_binding(tmp_path, cylinder_fmu):
    """``write(extra="", fmu=None)``: a binding file of the cylinder FMU (``extra`` lines in its [fmu] table)."""
    def write(extra: str = "", fmu: Path | None = None, name: str = "cylinder.toml") -> Path:
        path = tmp_path / name
        path.write_text(CYLINDER_BINDING.format(dbc=FOREIGN_DBC, fmu=fmu or cylinder_fmu, extra=extra))
        return path
    return write
