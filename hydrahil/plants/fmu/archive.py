"""Opening an FMU file: the zip, its model description, the interface and the platform binary.

Every problem is one :class:`~hydrahil.errors.ConfigError` naming the file, before any
frame: no such file, a damaged zip, a model description FMPy cannot read, FMI other than
2.0 or 3.0, neither co-simulation nor model exchange (or not the one asked for), no binary
for this platform. FMPy's own validation (:func:`fmpy.validation.validate_fmu`) is quoted
as warnings.
"""
from __future__ import annotations

import atexit
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydrahil.errors import ConfigError

#: FMI interfaces by the name FMPy gives them, and how a user asks for them.
INTERFACES = {"CoSimulation": "co-simulation", "ModelExchange": "model exchange"}


def import_fmpy() -> Any:
    """The fmpy module; a :class:`ConfigError` naming the extra when it is not installed."""
    try:
        import fmpy
    except ImportError:
        raise ConfigError("an FMU plant needs FMPy: pip install 'hydrahil[fmu]'") from None
    return fmpy


@dataclass(frozen=True)
class FmuArchive:
    """An FMU file opened and extracted.

    Attributes
    ----------
    path : Path
    description : fmpy ModelDescription
    unzipdir : str
        Where it is extracted (one directory per process and file).
    interface : {"CoSimulation", "ModelExchange"}
    warnings : tuple of str
        FMPy's validation problems, one line each.
    """

    path: Path
    description: Any
    unzipdir: str
    interface: str
    warnings: tuple[str, ...]

    @property
    def name(self) -> str:
        """The file name."""
        return self.path.name


_opened: dict[tuple[str, float, str], FmuArchive] = {}


def open_fmu(path: str | Path, interface: str | None = None) -> FmuArchive:
    """The FMU at ``path``, checked and extracted (once per process); ``interface`` asks for one
    (None: co-simulation where the FMU has it, else model exchange)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"FMU file not found: {path}")
    key = (str(path.resolve()), path.stat().st_mtime, interface or "")
    if key not in _opened:
        _opened[key] = _open(path, interface)
    return _opened[key]


def _open(path: Path, interface: str | None) -> FmuArchive:
    fmpy = import_fmpy()
    from fmpy.validation import validate_fmu
    if not zipfile.is_zipfile(path):
        raise ConfigError(f"FMU {path.name}: not a zip archive (damaged or no FMU)")
    try:
        with zipfile.ZipFile(path) as archive:
            damaged = archive.testzip()
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ConfigError(f"FMU {path.name}: damaged zip archive: {exc}") from None
    if damaged is not None:
        raise ConfigError(f"FMU {path.name}: damaged zip archive: {damaged} fails its CRC")
    try:
        description = fmpy.read_model_description(str(path), validate=False)
    except Exception as exc:  # FMPy raises bare exceptions for every kind of bad XML
        raise ConfigError(f"FMU {path.name}: modelDescription.xml unreadable: {exc}") from None
    if description.fmiVersion not in ("2.0", "3.0"):
        raise ConfigError(f"FMU {path.name}: FMI {description.fmiVersion}; hydrahil runs FMI 2.0 and 3.0")
    offered = [name for name in INTERFACES if getattr(description, name[0].lower() + name[1:]) is not None]
    if not offered:
        raise ConfigError(f"FMU {path.name}: neither co-simulation nor model exchange")
    if interface is not None and interface not in offered:
        raise ConfigError(f"FMU {path.name}: no {INTERFACES[interface]} interface (it has "
                          f"{' and '.join(INTERFACES[n] for n in offered)})")
    chosen = interface or offered[0]
    platforms = fmpy.supported_platforms(str(path))
    wanted = fmpy.platform  # FMPy names FMI 3.0 binaries (x86_64-linux) as FMI 2.0 ones (linux64)
    if wanted not in platforms:
        raise ConfigError(f"FMU {path.name}: no binary for this platform ({wanted}); it has "
                          f"{', '.join(p for p in platforms if p not in ('c-code',)) or 'none'}"
                          f"{' and C sources (compile them: fmpy compile)' if 'c-code' in platforms else ''}")
    problems = tuple(" ".join(str(p).split()) for p in validate_fmu(str(path)))
    unzipdir = tempfile.mkdtemp(prefix=f"hydrahil-fmu-{path.stem}-")
    atexit.register(shutil.rmtree, unzipdir, True)
    try:
        fmpy.extract(str(path), unzipdir=unzipdir)
    except Exception as exc:
        raise ConfigError(f"FMU {path.name}: cannot extract: {exc}") from None
    return FmuArchive(path, description, unzipdir, chosen, tuple(f"FMU {path.name}: FMPy validation: {p}"
                                                                 for p in problems))
