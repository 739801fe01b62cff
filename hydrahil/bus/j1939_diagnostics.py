"""J1939-73 diagnostics: DTCs, lamps, DM1/DM2 messages, DM3/DM11 clears, a fault table.

A diagnostic trouble code is 4 bytes (J1939-73 5.7.1, conversion method 0): SPN bits
0-15 in bytes 0-1 (least significant first), SPN bits 16-18 in bits 5-7 of byte 2, the
failure mode identifier FMI in bits 0-4 of byte 2, the occurrence count OC (7 bits) and
the SPN conversion method CM (bit 7, 0 here) in byte 3.

DM1 (PGN 65226) and DM2 (65227) are two lamp bytes (malfunction indicator, red stop,
amber warning, protect lamp: 2 status bits each in byte 0, 2 flash bits in byte 1)
followed by one DTC per active (DM1) or previously active (DM2) fault; with none, one
DTC of zeros fills the frame. More than one DTC makes it longer than 8 bytes: it goes
by the transport protocol (BAM to all, RTS/CTS to one requester). DM1 goes out every
second and on every change; DM2 on request (PGN 59904). A request for DM3 (65228)
clears the previously active DTCs, for DM11 (65235) the active ones (each answered
with a positive acknowledgement, PGN 59392).

:data:`FAULT_DTCS` gives each kind of :mod:`hydrahil.faults` its SPN and FMI (see its
docstring for the choice).
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

PGN_DM1, PGN_DM2, PGN_DM3, PGN_DM11 = 65226, 65227, 65228, 65235
PGN_ACKNOWLEDGEMENT = 0xE800
DM1_PERIOD_S = 1.0
DM_PRIORITY = 6
#: Lamp status values (2 bits) and the flash codes of byte 1.
LAMP_OFF, LAMP_ON = 0, 1
FLASH_SLOW, FLASH_FAST, FLASH_NONE = 0, 1, 3
#: Lamp order in bytes 0 and 1, from bit 0: protect, amber warning, red stop, malfunction indicator.
LAMPS = ("protect", "amber_warning", "red_stop", "malfunction")
SPN_LIMIT = 1 << 19
OC_LIMIT = 0x7E        # 127 = not available


@dataclass(frozen=True)
class Dtc:
    """One diagnostic trouble code: SPN (19 bits), FMI (5 bits), occurrence count (7 bits)."""

    spn: int
    fmi: int
    occurrences: int = 1

    def __post_init__(self) -> None:
        if not (0 <= self.spn < SPN_LIMIT and 0 <= self.fmi < 32 and 0 <= self.occurrences < 128):
            raise ValueError(f"not a J1939 DTC: SPN {self.spn}, FMI {self.fmi}, OC {self.occurrences}")

    def to_bytes(self) -> bytes:
        """The 4 bytes of the DTC (conversion method 0)."""
        return bytes([self.spn & 0xFF, (self.spn >> 8) & 0xFF, ((self.spn >> 16) & 0x07) << 5 | self.fmi,
                      self.occurrences & 0x7F])

    @classmethod
    def from_bytes(cls, data: bytes | bytearray) -> Dtc:
        """The DTC of 4 bytes."""
        return cls(data[0] | data[1] << 8 | (data[2] >> 5) << 16, data[2] & 0x1F, data[3] & 0x7F)

    @property
    def key(self) -> tuple[int, int]:
        """(SPN, FMI): what makes two DTCs the same fault."""
        return self.spn, self.fmi


@dataclass(frozen=True)
class Lamps:
    """Lamp states: each off or on (steady)."""

    malfunction: bool = False
    red_stop: bool = False
    amber_warning: bool = False
    protect: bool = False

    def to_bytes(self) -> bytes:
        """Bytes 0 (status) and 1 (flash: none, reserved bits set) of a DM1/DM2."""
        status = sum((LAMP_ON if getattr(self, lamp) else LAMP_OFF) << 2 * k for k, lamp in enumerate(LAMPS))
        return bytes([status, 0xFF])

    @classmethod
    def from_bytes(cls, data: bytes | bytearray) -> Lamps:
        """The lamps of a DM1/DM2's first byte."""
        return cls(**{lamp: (data[0] >> 2 * k) & 0x3 == LAMP_ON for k, lamp in enumerate(LAMPS)})


def dm_payload(lamps: Lamps, dtcs: Iterable[Dtc]) -> bytes:
    """DM1/DM2 data: the lamps, then each DTC; one DTC of zeros (and 0xFF filler) for none."""
    codes = b"".join(dtc.to_bytes() for dtc in dtcs)
    return lamps.to_bytes() + (codes or bytes(4) + b"\xff\xff")


def parse_dm(data: bytes | bytearray) -> tuple[Lamps, list[Dtc]]:
    """Lamps and DTCs of a DM1/DM2 payload (the all-zero DTC means none)."""
    dtcs = [Dtc.from_bytes(data[k:k + 4]) for k in range(2, len(data) - 3, 4)]
    return Lamps.from_bytes(data), [d for d in dtcs if d.spn or d.fmi]


#: First SPN of the manufacturer-assigned range (J1939-71: 520192..524287).
PROPRIETARY_SPN = 520192
#: J1939-71 SPN 639: J1939 network #1.
SPN_NETWORK = 639
#: The parameters of one valve section, in the order of their SPN offsets.
SECTION_PARAMETERS = ("command", "flow", "port_pressure", "supply_pressure", "sensor", "controller")
SPNS_PER_SECTION = 16


def section_spn(section: int, parameter: str) -> int:
    """The SPN of ``parameter`` (:data:`SECTION_PARAMETERS`) of valve section ``section``."""
    return PROPRIETARY_SPN + SPNS_PER_SECTION * section + SECTION_PARAMETERS.index(parameter)


#: Fault kind -> (parameter of the section, or "network", FMI). The SPNs are manufacturer
#: assigned (J1939 defines none per valve section): section n's parameters from
#: 520192 + 16 n on, in :data:`SECTION_PARAMETERS` order; bus faults on SPN 639. FMIs by
#: what the device observes: 2 erratic data, 13 out of calibration, 9 abnormal update
#: rate, 19 network data in error, 12 bad device, 7 mechanical system not responding,
#: 18 below normal (moderately severe), 1 below normal (most severe), 16 above normal
#: (moderately severe).
FAULT_DTCS: dict[str, tuple[str, int]] = {
    "stuck": ("sensor", 2), "offset": ("sensor", 13), "drift": ("sensor", 13), "noise": ("sensor", 2),
    "saturation": ("sensor", 2), "dropout": ("sensor", 9),
    "drop": ("network", 9), "delay": ("network", 9), "duplicate": ("network", 19),
    "freeze-counter": ("network", 19), "bad-crc": ("network", 19), "wrong-dlc": ("network", 19),
    "bus-off": ("network", 12), "flood": ("network", 9),
    "stuck-spool": ("flow", 7), "leakage": ("flow", 18), "supply-drop": ("supply_pressure", 1),
    "load-step": ("port_pressure", 16), "non-finite": ("controller", 12),
}
#: The valve's own detections: the command timed out (abnormal update rate), a command out of range.
COMMAND_TIMEOUT_DTC = ("command", 9)
COMMAND_INVALID_DTC = ("command", 19)


def section_spn_fmi(section: int, code: tuple[str, int]) -> tuple[int, int]:
    """(SPN, FMI) of a (parameter, FMI) ``code`` such as :data:`COMMAND_TIMEOUT_DTC` on ``section``."""
    parameter, fmi = code
    return section_spn(section, parameter), fmi


def fault_dtc(kind: str, section: int = 0) -> tuple[int, int]:
    """(SPN, FMI) of fault ``kind`` on valve section ``section``."""
    if kind not in FAULT_DTCS:
        raise ValueError(f"no DTC for fault kind {kind!r}; known: {', '.join(FAULT_DTCS)}")
    parameter, fmi = FAULT_DTCS[kind]
    return (SPN_NETWORK if parameter == "network" else section_spn(section, parameter)), fmi


class DiagnosticLog:
    """Active and previously active DTCs of one node, with occurrence counts.

    ``changed`` is set on every change of the active set (DM1 goes out on change).
    """

    def __init__(self) -> None:
        self.active: dict[tuple[int, int], Dtc] = {}
        self.previous: dict[tuple[int, int], Dtc] = {}
        self.changed = False

    def set(self, spn: int, fmi: int, active: bool) -> None:
        """Make (``spn``, ``fmi``) active or inactive; an activation counts one occurrence."""
        key = (spn, fmi)
        if active and key not in self.active:
            seen = self.previous.pop(key, None)
            count = min(OC_LIMIT, (seen.occurrences if seen else 0) + 1)
            self.active[key] = Dtc(spn, fmi, count)
            self.changed = True
        elif not active and key in self.active:
            self.previous[key] = self.active.pop(key)
            self.changed = True

    def clear_previous(self) -> None:
        """DM3: forget the previously active DTCs."""
        self.previous.clear()

    def clear_active(self) -> None:
        """DM11: the active DTCs become previously active (a fault still present comes back)."""
        for key in list(self.active):
            self.set(*key, active=False)

    def lamps(self) -> Lamps:
        """Amber warning while any DTC is active."""
        return Lamps(amber_warning=bool(self.active))

    def dm1(self) -> bytes:
        """The DM1 payload now."""
        return dm_payload(self.lamps(), self.active.values())

    def dm2(self) -> bytes:
        """The DM2 payload now (lamps as in DM1)."""
        return dm_payload(self.lamps(), self.previous.values())
