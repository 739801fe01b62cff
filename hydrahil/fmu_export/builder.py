"""Write a drive's plant as an FMI co-simulation FMU: pythonfmu3 (3.0) or pythonfmu (2.0).

The FMU's ``resources`` carry a small generated script (the slave class, handing its
work to :mod:`.fmi3_slave` or :mod:`.fmi2_slave`), the plant's interface
(``plant_interface.json``) and a copy of the hydrahil modules the plant runs on (the
package root, ``errors``, ``jit``, ``plants`` and the FMU side of this unit) as a package
of its own, ``hydrahil_fmu_<digest of the copied sources>``, its imports renamed. So the
FMU runs the plant's own code in the Python that loads it (pythonfmu's binaries embed
the host's Python, which needs numpy), whichever hydrahil that Python has imported, if
any. Both tools are the optional extra ``fmu-export``.
"""
from __future__ import annotations

import hashlib
import importlib
import re
import sys
import tempfile
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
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
#: The modules an FMU carries, relative to the hydrahil package folder (a folder: all its modules).
BUNDLED = ("__init__.py", "errors.py", "jit.py", "plants", "fmu_export/__init__.py", "fmu_export/interface.py",
           "fmu_export/exported_plant.py", "fmu_export/fmi3_slave.py", "fmu_export/fmi2_slave.py")
#: Prefix of the name of the package an FMU carries.
BUNDLE_PREFIX = "hydrahil_fmu_"
_IMPORT = re.compile(r"^(\s*(?:from|import) )hydrahil(?=[.\s])", flags=re.M)
_MODEL_DESCRIPTION = "modelDescription.xml"


@dataclass(frozen=True)
class FmiTool:
    """The package that writes FMUs of one FMI version, its slave base class and hydrahil's slave module."""

    package: str
    base_class: str
    slave_module: str
    state_option: str       # the CoSimulation attribute that declares get and set FMU state


TOOLS = {
    "3.0": FmiTool("pythonfmu3", "Fmi3Slave", "fmi3_slave", "canGetAndSetFMUState"),
    "2.0": FmiTool("pythonfmu", "Fmi2Slave", "fmi2_slave", "canGetAndSetFMUstate"),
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
    sources = bundled_sources()
    package = BUNDLE_PREFIX + _digest(sources)
    with tempfile.TemporaryDirectory(prefix="hydrahil-fmu-") as folder:
        work = Path(folder)
        script = work / f"{module}.py"
        script.write_text(_script(interface, tool, fmi, package), encoding="utf-8")
        (work / INTERFACE_FILE).write_text(interface.to_json(), encoding="utf-8")
        for relative, text in sources.items():
            target = work / package / relative
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(_IMPORT.sub(rf"\g<1>{package}", text), encoding="utf-8")
        with _imports_undone(package, module):
            built = Path(str(build_fmu(script, dest=work / "built",
                                       project_files=[work / INTERFACE_FILE, work / package],
                                       canHandleVariableCommunicationStepSize=True,
                                       **{tool.state_option: True})))
        _write_with_units(built, output, interface)
    return interface


@contextmanager
def _imports_undone(package: str, script: str) -> Iterator[None]:
    """The import path and the loaded copies of ``package`` as they were, after the block.

    pythonfmu imports the script from its folder to describe the model (and leaves the
    folder on the path); a copy of ``package`` loaded before (an FMU of the same
    sources run in this process, its folder maybe gone) must not answer for this one.
    """
    path = list(sys.path)
    loaded = {name: m for name, m in sys.modules.items() if name == package or name.startswith(package + ".")}
    for name in loaded:
        del sys.modules[name]
    try:
        yield
    finally:
        sys.path[:] = path
        for name in [n for n in sys.modules if n == script or n == package or n.startswith(package + ".")]:
            del sys.modules[name]
        sys.modules.update(loaded)


def bundled_sources() -> dict[str, str]:
    """The text of every module an FMU carries, by its path in the package (POSIX)."""
    root = Path(hydrahil.__file__).resolve().parent
    files: list[Path] = []
    for part in BUNDLED:
        files += sorted((root / part).glob("*.py")) if (root / part).is_dir() else [root / part]
    return {path.relative_to(root).as_posix(): path.read_text(encoding="utf-8") for path in files}


def _digest(sources: dict[str, str]) -> str:
    digest = hashlib.sha256()
    for relative, text in sources.items():
        digest.update(relative.encode() + b"\0" + text.encode() + b"\0")
    return digest.hexdigest()[:12]


def _fmu_builder(tool: FmiTool, fmi: str) -> Callable[..., object]:
    """The tool's ``FmuBuilder.build_FMU``; refused when the tool is not installed."""
    try:
        return importlib.import_module(f"{tool.package}.builder").FmuBuilder.build_FMU
    except ImportError:
        raise ConfigError(f"export-fmu --fmi {fmi} needs {tool.package}, which is not installed: {INSTALL}") from None


def _script(interface: PlantInterface, tool: FmiTool, fmi: str, package: str) -> str:
    """The FMU's script: the slave class, a direct subclass of the tool's (pythonfmu 0.7
    cannot instantiate twice in one process a slave whose script holds another subclass).

    FMUs of the same sources share ``package`` once one of them imported it; the script
    first lets the loaded copy find its modules in this FMU's resources too (the first
    FMU's folder may be gone, and this one may need a module that one did not).
    """
    name, module = model_identifier(interface.model), tool.slave_module
    return (f'"""hydrahil\'s {interface.model} plant as an FMI {fmi} co-simulation FMU (hydrahil export-fmu)."""\n'
            f"import os\n"
            f"import sys\n\n"
            f"from {tool.package} import {tool.base_class}\n\n"
            f"for _name, _module in list(sys.modules.items()):\n"
            f"    if _name.split('.')[0] == {package!r} and hasattr(_module, '__path__'):\n"
            f"        _module.__path__.insert(0, os.path.join(os.path.dirname(__file__), *_name.split('.')))\n\n"
            f"from {package}.fmu_export import {module}  # noqa: E402\n\n\n"
            f"class {name}({tool.base_class}):\n"
            f'    """The plant of resources/{INTERFACE_FILE}."""\n\n'
            f"    def __init__(self, **kwargs):\n"
            f"        super().__init__(**kwargs)\n"
            f"        self.exported = {module}.attach(self)\n\n"
            f"    def exit_initialization_mode(self):\n"
            f"        self.exported.build()\n\n"
            f"    def do_step(self, current_time, step_size):\n"
            f"        return {module}.do_step(self, self.exported, current_time, step_size)\n\n"
            f"    def _get_fmu_state(self):\n"
            f"        return {module}.get_state(self, self.exported)\n\n"
            f"    def _set_fmu_state(self, state):\n"
            f"        {module}.set_state(self, self.exported, state)\n")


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
