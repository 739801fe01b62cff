"""The CRCs of the AUTOSAR E2E profiles, table-driven (one table step per byte).

``crccheck`` (which ``cantools.autosar``'s profile-2 and profile-5 CRCs use) computes bit
by bit, tens of microseconds per frame; the tables give the same values several times
faster. CRC-8 AUTOSAR (profile 2), CRC-8 SAE J1850 (profile 1), CRC-16 CCITT (profile
5) and CRC-32P4 (profile 4) run over a payload held as a little-endian ``int``
(``crc8_bytes`` ...), the same functions in the node engine and, compiled, in the
lockstep loop; :func:`profile2_crc` over bytes stays for tools that hold bytes.
"""
from __future__ import annotations

from collections.abc import Callable
from functools import cache
from typing import Any

from hydrahil.jit import jitable

CRC8_AUTOSAR_POLY = 0x2F


def _crc8_table(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


#: What a CRC is computed over: bytes of a frame's payload.
Payload = bytes | bytearray | memoryview

#: CRC-8 AUTOSAR (poly 0x2F, MSB first), one step per byte: ``crc = TABLE[crc ^ byte]``.
CRC8_AUTOSAR_TABLE = _crc8_table(CRC8_AUTOSAR_POLY)

#: A profile-2 CRC function: ``crc(payload, data_id)``, None for payloads below 2 bytes.
Profile2Crc = Callable[[Payload, int], int | None]


def profile2_crc(payload: Payload, data_id: int, _table: tuple[int, ...] = CRC8_AUTOSAR_TABLE) -> int | None:
    """E2E profile-2 CRC of ``payload`` (any bytes-like) and ``data_id``.

    CRC-8 AUTOSAR (init 0xFF, final XOR 0xFF) over ``payload[1:]`` followed by the data
    ID byte; equal to ``cantools.autosar.compute_profile2_crc(payload, data_id)``,
    including ``None`` for payloads shorter than 2 bytes.
    """
    if len(payload) < 2:
        return None
    if not 0 <= data_id <= 255:
        raise ValueError("byte must be in range(0, 256)")  # what cantools' bytearray raises
    crc = 0xFF
    for byte in payload[1:]:
        crc = _table[crc ^ byte]
    return _table[crc ^ data_id] ^ 0xFF


@cache
def profile2_crc_of_length(length: int) -> Profile2Crc:
    """:func:`profile2_crc` for payloads of exactly ``length`` bytes and data IDs 0..255, the
    byte loop unrolled (built once per length); :func:`profile2_crc` itself below 2 bytes."""
    if length < 2:
        return profile2_crc
    steps = "0xFF"
    for index in range(1, length):
        steps = f"t[{steps} ^ p[{index}]]"
    namespace: dict[str, Any] = {"_table": CRC8_AUTOSAR_TABLE}
    source = f"def crc(p, data_id, t=_table):\n    return t[{steps} ^ data_id] ^ 0xFF\n"
    exec(compile(source, f"<profile-2 CRC of {length} bytes>", "exec"), namespace)
    return namespace["crc"]


# -- the CRCs of every E2E profile over a payload held as a little-endian ``int`` (byte i is
# ``payload >> 8 * i & 0xFF``); one function per CRC, called by the node engine and the
# compiled loop alike (:mod:`hydrahil.matrix.e2e_profiles`)

CRC8_SAE_J1850_POLY = 0x1D
CRC16_CCITT_POLY = 0x1021
#: CRC-32P4 (AUTOSAR ``Crc_CalculateCRC32P4``, polynomial 0xF4ACFB13), reflected.
CRC32_P4_POLY_REFLECTED = 0xC8DF352F


def _crc16_table(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
        table.append(crc)
    return tuple(table)


def _crc32_reflected_table(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = (crc >> 1) ^ poly if crc & 1 else crc >> 1
        table.append(crc)
    return tuple(table)


#: CRC-8 SAE J1850 (poly 0x1D, MSB first), profile 1's.
CRC8_SAE_J1850_TABLE = _crc8_table(CRC8_SAE_J1850_POLY)
#: CRC-16 CCITT (poly 0x1021, MSB first), profile 5's: ``crc = (crc << 8 & 0xFFFF) ^ TABLE[crc >> 8 ^ byte]``.
CRC16_CCITT_TABLE = _crc16_table(CRC16_CCITT_POLY)
#: CRC-32P4 (reflected): ``crc = crc >> 8 ^ TABLE[(crc ^ byte) & 0xFF]``.
CRC32_P4_TABLE = _crc32_reflected_table(CRC32_P4_POLY_REFLECTED)
#: Rows of the CRC tables the E2E functions take, in this order.
T_CRC8_AUTOSAR, T_CRC8_SAE_J1850, T_CRC16_CCITT, T_CRC32_P4 = range(4)
CRC_TABLES = (CRC8_AUTOSAR_TABLE, CRC8_SAE_J1850_TABLE, CRC16_CCITT_TABLE, CRC32_P4_TABLE)


@jitable(inline=True)
def crc8_bytes(crc: int, payload: int, start: int, stop: int, table: Any) -> int:
    """CRC-8 register ``crc`` (no final XOR) after bytes ``start..stop-1`` of ``payload``, MSB first."""
    for index in range(start, stop):
        crc = table[crc ^ ((payload >> (8 * index)) & 0xFF)]
    return crc


@jitable(inline=True)
def crc16_byte(crc: int, byte: int, table: Any) -> int:
    """CRC-16 CCITT register ``crc`` after one more ``byte``."""
    return ((crc << 8) & 0xFFFF) ^ table[((crc >> 8) ^ byte) & 0xFF]


@jitable(inline=True)
def crc16_bytes(crc: int, payload: int, start: int, stop: int, table: Any) -> int:
    """CRC-16 CCITT register ``crc`` after bytes ``start..stop-1`` of ``payload``."""
    for index in range(start, stop):
        crc = crc16_byte(crc, (payload >> (8 * index)) & 0xFF, table)
    return crc


@jitable(inline=True)
def crc32_reflected_bytes(crc: int, payload: int, start: int, stop: int, table: Any) -> int:
    """Reflected CRC-32 register ``crc`` after bytes ``start..stop-1`` of ``payload``."""
    for index in range(start, stop):
        crc = (crc >> 8) ^ table[(crc ^ (payload >> (8 * index))) & 0xFF]
    return crc
