"""Write a drive's plant as an FMI co-simulation FMU: pythonfmu3 (3.0) or pythonfmu (2.0).

The FMU's ``resources`` carry a small generated script (the slave class, handing its
work to :mod:`.fmi3_slave` or :mod:`.fmi2_slave`), the plant's
interface (``plant_interface.json``) and the hydrahil modules the plant needs (the
package root, ``errors``, ``jit``, ``plants`` and this unit): the FMU runs the plant's
own code in the Python that loads it (pythonfmu's binaries embed the host's Python,
which needs numpy). Both tools are the optional extra ``fmu-export``.
"""
from __future__ import annotations

import importlib
import re
import shutil
import sys
import tempfile
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import hydrahil
from hydrahil.drives import get_drive
from hydrahil.errors import ConfigError, OutputError
from hydrahil.fmu_export.describe import interface_of
from hydrahil.fmu_export.interface import INTERFACE_FILE, PlantInterface
from hydrahil.fmu_export.model_description import with_units

#: How to install the tools the export writes FMUs with.
INSTALL = 'pip install "hydrahil[fmu-export]"'
#: Parts of the hydrahil package an FMU carries (relative to the package folder).
BUNDLED = ("__init__.py", "errors.py", "jit.py", "plants", "fmu_export")
_MODEL_DESCRIPTION = "modelDescription.xml"


@dataclass(frozen=True)
class FmiTool:
    """The package that writes FMUs of one FMI version, its slave base class and hydrahil's slave module."""

    package: str
    slave_module: str
    base_class: str


TOOLS = {
    "3.0": FmiTool("pythonfmu3", "hydrahil.fmu_export.fmi3_slave", "Fmi3Slave"),
    "2.0": FmiTool("pythonfmu", "hydrahil.fmu_export.fmi2_slave", "Fmi2Slave"),
}


def model_identifier(model: str) -> str:
    """The FMU's model identifier (and slave class) of ``model``: ``valve-cylinder`` ->
    ``HydrahilValveCylinder``."""
    return "Hydrahil" + "".join(part.capitalize() for part in re.split(r"[^A-Za-z0-9]+", model) if part)


def export_fmu(model: str, output: str | Path, fmi: str = "3.0", params: dict[str, float] | None = None,
               x0: float = 0.0) -> PlantInterface:
    """Write ``model``'s plant to ``output`` as an FMI ``fmi`` co-simulation FMU.

    ``params`` [SI] and ``x0`` [m or rad] are the start values of those variables.
    Returns the interface written.

    Raises
    ------
    ConfigError
        Unknown model, FMI version or parameter; the tool of the version is not installed.
    OutputError
        ``output`` cannot be written.
    """
    if fmi not in TOOLS:
        raise ConfigError(f"unknown FMI version {fmi!r}; choose from: {', '.join(TOOLS)}")
    interface = interface_of(get_drive(model), params, x0)
    tool = TOOLS[fmi]
    build_fmu = _fmu_builder(tool, fmi)
    output = Path(output)
    if not output.parent.is_dir():
        raise OutputError(f"cannot write the FMU {output}: folder {output.parent} does not exist")
    module = f"{model_identifier(model).lower()}_fmi{fmi[0]}"
    with tempfile.TemporaryDirectory(prefix="hydrahil-fmu-") as folder:
        work = Path(folder)
        script = work / f"{module}.py"
        script.write_text(_script(interface, tool, fmi), encoding="utf-8")
        (work / INTERFACE_FILE).write_text(interface.to_json(), encoding="utf-8")
        package = _bundle(work / "bundle")
        sys_path = list(sys.path)
        try:
            built = Path(str(build_fmu(script, dest=work / "built", project_files=[work / INTERFACE_FILE, package],
                                        canHandleVariableCommunicationStepSize=True)))
        finally:
            sys.path[:] = sys_path          # pythonfmu leaves the script's folder on the path
            sys.modules.pop(module, None)   # and its module imported
        _write_with_units(built, output, interface)
    return interface


def _fmu_builder(tool: FmiTool, fmi: str) -> Callable[..., object]:
    """The tool's ``FmuBuilder.build_FMU``; refused when the tool is not installed."""
    try:
        return importlib.import_module(f"{tool.package}.builder").FmuBuilder.build_FMU
    except ImportError:
        raise ConfigError(f"export-fmu --fmi {fmi} needs {tool.package}, which is not installed: {INSTALL}") from None


def _script(interface: PlantInterface, tool: FmiTool, fmi: str) -> str:
    name = model_identifier(interface.model)
    module = tool.slave_module.rpartition(".")[2]
    return (f'"""hydrahil\'s {interface.model} plant as an FMI {fmi} co-simulation FMU (hydrahil export-fmu)."""\n'
            f"from {tool.package} import {tool.base_class}\n\n"
            f"from {tool.slave_module.rpartition('.')[0]} import {module}\n\n\n"
            f"class {name}({tool.base_class}):\n"
            f'    """The plant of resources/{INTERFACE_FILE}."""\n\n'
            f"    def __init__(self, **kwargs):\n"
            f"        super().__init__(**kwargs)\n"
            f"        self.exported = {module}.attach(self)\n\n"
            f"    def exit_initialization_mode(self):\n"
            f"        self.exported.build()\n\n"
            f"    def do_step(self, current_time, step_size):\n"
            f"        return {module}.do_step(self, self.exported, current_time, step_size)\n")


def _bundle(folder: Path) -> Path:
    """A copy of the hydrahil modules an FMU carries, as ``folder/hydrahil``."""
    source = Path(hydrahil.__file__).resolve().parent
    target = folder / "hydrahil"
    target.mkdir(parents=True)
    for part in BUNDLED:
        if (source / part).is_dir():
            shutil.copytree(source / part, target / part, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(source / part, target / part)
    return target


def _write_with_units(built: Path, output: Path, interface: PlantInterface) -> None:
    """``built`` copied to ``output`` with the units in its model description."""
    try:
        with zipfile.ZipFile(built) as source, zipfile.ZipFile(output, "w", zipfile.ZIP_DEFLATED) as target:
            for entry in source.infolist():
                data = source.read(entry)
                if entry.filename == _MODEL_DESCRIPTION:
                    data = with_units(data, interface)
                target.writestr(entry, data, zipfile.ZIP_DEFLATED)
    except OSError as exc:
        raise OutputError(f"cannot write the FMU {output}: {exc.strerror or exc}") from None
