"""A device's own EDS or DCF file: read it, and check it has what the master uses.

A real valve or drive comes with its manufacturer's EDS (its own names, identity, PDO counts and
manufacturer objects). :func:`read_eds` imports it with ``canopen`` (one
:class:`~hydrahil.errors.EdsError` naming the file for a file that is missing, unreadable
or no EDS); :func:`eds_problems` lists what an object dictionary lacks of a list of
:class:`Need` (an object missing, of another data type, not writable or readable as the
master uses it, not PDO-mappable); :func:`device_profile` reads the CiA profile number of
0x1000 (its low 16 bits); :func:`check_device` refuses a file of another profile or
without what the master uses; :func:`check_identity` compares 0x1000 and 0x1018 read from
the device by SDO with the file. Files are read as UTF-8, else cp1252, else latin-1.
"""
from __future__ import annotations

import io
import logging
from collections.abc import Iterable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import canopen
from canopen.objectdictionary import ODVariable, datatypes

from hydrahil.errors import BusError, EdsError

DEVICE_TYPE, IDENTITY = 0x1000, 0x1018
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


def check_device(od: canopen.ObjectDictionary, source: str, profile: int, role: str, needs: Sequence[Need]) -> None:
    """Refuse (:class:`EdsError`) an EDS of another profile than ``profile`` or without ``needs``."""
    given = device_profile(od)
    if given and given != profile:   # 0: a generic file, the device itself tells (check_identity)
        raise EdsError(f"{source} describes a CiA {given} device (0x1000), not the CiA {profile} {role}")
    problems = eds_problems(od, needs)
    if problems:
        raise EdsError(f"{source} is no {role} the master can drive: it has {'; '.join(problems)}")


@contextmanager
def quiet_canopen():
    """canopen logs a missing section as a warning on stderr: the checks report it instead."""
    log = logging.getLogger("canopen")
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        log.setLevel(level)


#: Encodings tried in turn: EDS files are meant to be ASCII, makers' tools write UTF-8 or
#: Windows code page 1252; latin-1 reads any byte.
TEXT_ENCODINGS = ("utf-8-sig", "cp1252", "latin-1")


def decoded_text(data: bytes) -> str:
    """``data`` of an EDS/DCF file as text, in the first of :data:`TEXT_ENCODINGS` that fits."""
    for encoding in TEXT_ENCODINGS[:-1]:
        try:
            return data.decode(encoding)
        except UnicodeDecodeError:
            continue
    return data.decode(TEXT_ENCODINGS[-1])


def read_eds(path: str, node_id: int) -> canopen.ObjectDictionary:
    """The object dictionary of the EDS file ``path`` for ``node_id`` (``$NODEID`` resolved).

    Raises
    ------
    EdsError
        The file is missing or unreadable, or does not import as an EDS.
    """
    file = Path(path)
    try:
        text = decoded_text(file.read_bytes())
    except OSError as exc:
        raise EdsError(f"EDS {path}: {exc.strerror or exc}") from None
    stream = io.StringIO(text)
    stream.name = f"{file.stem}.eds"   # canopen tells the format by the suffix; .EDS and .dcf alike
    try:
        with quiet_canopen():
            od = canopen.import_od(stream, node_id)
    except Exception as exc:  # configparser and canopen raise many kinds on a damaged file
        raise EdsError(f"EDS {path}: does not import as an EDS: {exc}".splitlines()[0]) from None
    od.node_id = node_id
    return od


def check_identity(node: canopen.RemoteNode, source: str, profile: int) -> None:
    """Read 0x1000 and 0x1018 from the device by SDO and compare them with its EDS ``source``.

    Vendor ID and product code (0x1018 sub 1, 2) must be those the EDS gives its 0x1018
    entries, else those of its [DeviceInfo]; the device's 0x1000 must name CiA ``profile``
    and, where the EDS gives a device type other than 0, be that one.

    Raises
    ------
    BusError
        The device is not the one ``source`` describes.
    """
    od = node.object_dictionary
    info = od.device_information
    expected_ids = {1: ("vendor ID", info.vendor_number), 2: ("product code", info.product_number)}
    for subindex, (what, value) in expected_ids.items():
        entry = object_of(od, IDENTITY, subindex)
        if entry is None:
            continue
        value = next((v for v in (entry.value, entry.default) if isinstance(v, int)), value)   # the object first
        if value is None:
            continue
        actual = node.sdo[IDENTITY][subindex].raw
        if actual != value:
            raise BusError(f"CANopen node {node.id} has {what} 0x{actual:08X}, and "
                           f"{source} describes 0x{value:08X}: the EDS is not that device's")
    device_type = int(node.sdo[DEVICE_TYPE].raw)
    described = object_of(od, DEVICE_TYPE)
    given = described.default if described is not None and isinstance(described.default, int) else 0
    if device_type & 0xFFFF != profile or given not in (0, device_type):
        expected = f"0x{given:08X}" if given else f"CiA {profile}"
        raise BusError(f"CANopen node {node.id} has device type 0x{device_type:08X} (0x1000), and {source} "
                       f"describes {expected}: the EDS is not that device's")
