"""A device's own EDS file for hydrahil's master: read it, and check it has what the master uses.

A real valve comes with its manufacturer's EDS (its own names, identity, PDO counts and
manufacturer objects). :func:`read_eds` imports it with ``canopen`` (one
:class:`~hydrahil.errors.EdsError` naming the file for a file that is missing, unreadable
or no EDS); :func:`eds_problems` lists what an object dictionary lacks of a list of
:class:`Need` (an object missing, of another data type, not writable or readable as the
master uses it, not PDO-mappable); :func:`device_profile` reads the CiA profile number of
0x1000 (its low 16 bits).
"""
from __future__ import annotations

import io
import logging
from collections.abc import Iterable
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import canopen
from canopen.objectdictionary import ODVariable, datatypes

from hydrahil.errors import EdsError

DEVICE_TYPE = 0x1000
TYPE_NAMES = {datatypes.INTEGER8: "INTEGER8", datatypes.INTEGER16: "INTEGER16", datatypes.INTEGER32: "INTEGER32",
              datatypes.UNSIGNED8: "UNSIGNED8", datatypes.UNSIGNED16: "UNSIGNED16",
              datatypes.UNSIGNED32: "UNSIGNED32", datatypes.BOOLEAN: "BOOLEAN", datatypes.REAL32: "REAL32",
              datatypes.VISIBLE_STRING: "VISIBLE_STRING"}
WRITABLE, READABLE = ("rw", "wo", "rww", "rwr"), ("ro", "rw", "rwr", "rww", "const")


@dataclass(frozen=True)
class Need:
    """One object the master uses: ``index``:``subindex``, what it is (``"control word"``), the
    data types it may have, and whether the master writes it and maps it into a PDO."""

    index: int
    subindex: int
    what: str
    types: tuple[int, ...]
    write: bool = False
    pdo: bool = False

    @property
    def where(self) -> str:
        """``0x6030 sub 1`` / ``0x6040``."""
        return f"0x{self.index:04X}" + (f" sub {self.subindex}" if self.subindex else "")


def object_of(od: canopen.ObjectDictionary, index: int, subindex: int = 0) -> ODVariable | None:
    """The variable ``index``:``subindex`` of ``od``, None when the EDS has none."""
    if index not in od:
        return None
    entry = od[index]
    if isinstance(entry, canopen.objectdictionary.ODVariable):
        return entry if subindex == 0 else None
    return entry.subindices.get(subindex)


def problem(od: canopen.ObjectDictionary, need: Need) -> str | None:
    """What keeps ``od``'s object from serving as ``need`` (None: it serves)."""
    var = object_of(od, need.index, need.subindex)
    if var is None:
        return f"no {need.where} ({need.what})"
    if var.data_type not in need.types:
        given = "no data type" if var.data_type is None else \
            TYPE_NAMES.get(var.data_type, f"data type 0x{var.data_type:04X}")
        return f"{need.where} ({need.what}) as {given}, not {' or '.join(TYPE_NAMES[t] for t in need.types)}"
    if need.write and var.access_type not in WRITABLE:
        return f"{need.where} ({need.what}) not writable (access {var.access_type})"
    if not need.write and var.access_type not in READABLE:
        return f"{need.where} ({need.what}) not readable (access {var.access_type})"
    if need.pdo and not var.pdo_mappable:
        return f"{need.where} ({need.what}) not PDO-mappable"
    return None


def eds_problems(od: canopen.ObjectDictionary, needs: Iterable[Need]) -> list[str]:
    """What ``od`` lacks of ``needs``, one text each, in their order."""
    return [text for text in (problem(od, need) for need in needs) if text is not None]


def fits(od: canopen.ObjectDictionary, needs: Iterable[Need]) -> bool:
    """Whether ``od`` has every one of ``needs``."""
    return not eds_problems(od, needs)


def device_profile(od: canopen.ObjectDictionary) -> int | None:
    """The CiA device profile of 0x1000 (its low 16 bits: 408, 406, 402), None when not given."""
    var = object_of(od, DEVICE_TYPE)
    default = None if var is None else var.default
    return default & 0xFFFF if isinstance(default, int) else None


def pdo_capacity(od: canopen.ObjectDictionary, mapping_index: int) -> int:
    """Entries the PDO mapping record ``mapping_index`` (0x1600, 0x1A00, ...) can hold (0: none)."""
    entry = od.get(mapping_index)
    if entry is None or isinstance(entry, canopen.objectdictionary.ODVariable):
        return 0
    return len([sub for sub in entry.subindices if sub > 0])


@contextmanager
def _quiet_canopen():
    """canopen logs a missing section as a warning on stderr: the checks report it instead."""
    log = logging.getLogger("canopen")
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        log.setLevel(level)


def read_eds(path: str, node_id: int) -> canopen.ObjectDictionary:
    """The object dictionary of the EDS file ``path`` for ``node_id`` (``$NODEID`` resolved).

    Raises
    ------
    EdsError
        The file is missing or unreadable, or does not import as an EDS.
    """
    file = Path(path)
    try:
        text = file.read_text(encoding="latin-1")   # EDS files are ASCII; any byte reads
    except OSError as exc:
        raise EdsError(f"EDS {path}: {exc.strerror or exc}") from None
    stream = io.StringIO(text)
    stream.name = f"{file.stem}.eds"   # canopen tells the format by the suffix; .EDS and .dcf alike
    try:
        with _quiet_canopen():
            od = canopen.import_od(stream, node_id)
    except Exception as exc:  # configparser and canopen raise many kinds on a damaged file
        raise EdsError(f"EDS {path}: does not import as an EDS: {exc}".splitlines()[0]) from None
    od.node_id = node_id
    return od
