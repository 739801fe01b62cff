"""A maker's EDS or DCF file as the object dictionary of an emulated device.

``hydrahil plant --device cia402 --eds FILE`` emulates the device the file describes:
every object with the access type, default (a DCF's ParameterValue), limits and data type
the file gives, its PDO counts and default mappings, identity 0x1018 and device name.
:func:`maker_od` imports the file (:func:`~hydrahil.devices.eds_check.read_eds`: any of
the usual text encodings, EDS or DCF) and checks it:

- 0x1000 device type 0 or without a default: the profile's own value, and a warning;
  another profile in its low 16 bits: refused.
- Objects without a default get one (:func:`fill_defaults`): a device answers every read.
- Everything the profile needs of the file (:class:`~hydrahil.devices.eds_check.Need`,
  plus alternatives such as heartbeat 0x1017 or node guarding 0x100C/0x100D): one
  :class:`~hydrahil.errors.EdsError` naming every object missing.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import canopen

from hydrahil.devices.eds_check import DEVICE_TYPE, Need, device_profile, eds_problems, object_of, read_eds
from hydrahil.errors import EdsError

PRODUCER_TIME, GUARD_TIME, LIFE_TIME_FACTOR = 0x1017, 0x100C, 0x100D


@dataclass(frozen=True)
class OneOf:
    """Needs of which one group must be met: ``groups[i]`` is all of them, named ``what``."""

    what: str
    groups: tuple[tuple[Need, ...], ...]


#: NMT error control: a heartbeat producer, else node guarding (CiA 301 life guarding).
ERROR_CONTROL = OneOf("NMT error control", (
    (Need(PRODUCER_TIME, 0, "producer heartbeat time", (canopen.objectdictionary.UNSIGNED16,), write=True),),
    (Need(GUARD_TIME, 0, "guard time", (canopen.objectdictionary.UNSIGNED16,), write=True),
     Need(LIFE_TIME_FACTOR, 0, "life time factor", (canopen.objectdictionary.UNSIGNED8,), write=True)),
))


@dataclass
class MakerOd:
    """A maker's object dictionary and what was made of it.

    Attributes
    ----------
    od : canopen.ObjectDictionary
    source : str
        The file's path.
    warnings : list of str
        What was taken from the profile instead of the file (one line each).
    """

    od: canopen.ObjectDictionary
    source: str
    warnings: list[str] = field(default_factory=list)


#: Communication parameter index of the first RPDO and TPDO.
PDO_COMMUNICATION = {"RPDO": 0x1400, "TPDO": 0x1800}


def pdo_problems(od: canopen.ObjectDictionary, kinds: Sequence[str] = ("RPDO", "TPDO")) -> list[str]:
    """The first PDO of each of ``kinds`` (communication and mapping records) ``od`` lacks, one text each."""
    problems = []
    for kind in kinds:
        communication = PDO_COMMUNICATION[kind]
        if not any(index in od and index + 0x200 in od for index in range(communication, communication + 0x200)):
            problems.append(f"no {kind} (communication 0x{communication:04X}, mapping 0x{communication + 0x200:04X})")
    return problems


def missing(od: canopen.ObjectDictionary, needs: Sequence[Need | OneOf]) -> list[str]:
    """What ``od`` lacks of ``needs``: one text per need; a :class:`OneOf` names its groups."""
    problems = []
    for need in needs:
        if isinstance(need, Need):
            problems.extend(eds_problems(od, [need]))
        elif all(eds_problems(od, group) for group in need.groups):
            names = " or ".join(" and ".join(n.where for n in group) for group in need.groups)
            problems.append(f"no {need.what} ({names})")
    return problems


#: [DeviceInfo] fields of each identity 0x1018 entry.
IDENTITY_INFO = {1: "vendor_number", 2: "product_number", 3: "revision_number"}


def fill_defaults(od: canopen.ObjectDictionary) -> None:
    """Give every object without a default one, as a device answers a read of each: the
    identity entries 0x1018 sub 1-3 those of [DeviceInfo], a number 0, a string empty."""
    for entry in od.values():
        variables = [entry] if isinstance(entry, canopen.objectdictionary.ODVariable) else list(entry.values())
        for var in variables:
            if var.default is not None or var.value is not None:
                continue
            if var.index == 0x1018 and var.subindex in IDENTITY_INFO:
                var.default = getattr(od.device_information, IDENTITY_INFO[var.subindex]) or 0
            elif var.data_type in canopen.objectdictionary.NUMBER_TYPES:
                var.default = 0.0 if var.data_type in (canopen.objectdictionary.REAL32,
                                                      canopen.objectdictionary.REAL64) else 0
            elif var.data_type in (canopen.objectdictionary.VISIBLE_STRING, canopen.objectdictionary.UNICODE_STRING):
                var.default = ""
            elif var.data_type in (canopen.objectdictionary.OCTET_STRING, canopen.objectdictionary.DOMAIN):
                var.default = b""


def maker_od(path: str, node_id: int, profile: int, device_type: int, role: str,
             needs: Sequence[Need | OneOf], profile_values: dict[int, int] | None = None,
             pdo_kinds: Sequence[str] = ("RPDO", "TPDO")) -> MakerOd:
    """The object dictionary of the maker's file ``path`` for the emulated ``role`` at ``node_id``.

    Parameters
    ----------
    profile : int
        The CiA profile the emulation runs (402, 408).
    device_type : int
        The profile's own 0x1000 value, for a file that gives 0 or none.
    role : str
        What the device is, for the messages (``"CiA 402 drive"``).
    needs : sequence of Need or OneOf
        What the emulation needs of the file.
    profile_values : dict of int to int, optional
        The profile's value of objects (index, sub 0) for a file that has them without a
        default (e.g. the supported modes 0x6502), each with a warning.
    pdo_kinds : sequence of str
        The PDOs the device needs at least one of each: ``"RPDO"``, ``"TPDO"``.

    Raises
    ------
    EdsError
        The file does not import, describes another profile, or lacks what the
        emulation needs (every missing object named in one message).
    """
    od = read_eds(path, node_id)
    made = MakerOd(od, path)
    entry = object_of(od, DEVICE_TYPE)
    given = device_profile(od)
    if entry is not None and isinstance(entry.value, int) and entry.value:
        given = entry.value & 0xFFFF
    if given is not None and given not in (0, profile):
        raise EdsError(f"{path} describes a CiA {given} device (0x1000), not a {role}")
    problems = missing(od, needs) + pdo_problems(od, pdo_kinds)
    if entry is None:
        problems.insert(0, "no 0x1000 (device type)")
    if problems or entry is None:
        raise EdsError(f"{path} cannot be emulated as a {role}: it has {'; '.join(problems)}")
    for index, value in (profile_values or {}).items():
        var = object_of(od, index)
        if var is not None and var.default is None and var.value is None:
            var.default = value
            made.warnings.append(f"{path}: 0x{index:04X} ({var.name}) has no default; the emulated {role} "
                                 f"answers 0x{value:08X}")
    fill_defaults(od)
    if not given and not entry.value:   # a DCF's ParameterValue is the value the device has
        shown = "no default" if entry.default is None else "0"
        entry.default, entry.value = device_type, None
        made.warnings.append(f"{path}: 0x1000 (device type) has {shown}; the emulated {role} "
                             f"answers the profile's 0x{device_type:08X}")
    return made
