"""CRC-8 AUTOSAR and the E2E profile-2 CRC, table-driven (one table step per byte).

``crccheck`` (which ``cantools.autosar.compute_profile2_crc`` uses) computes bit by bit,
tens of microseconds per frame; the table gives the same values several times faster.

Twin: the compiled lockstep loop computes the profile-2 CRC over a payload held as an
``int`` (``crc8_profile2`` of :mod:`hydrahil.sim.compiled.e2e`); the node engine
keeps the unrolled byte version below, which a shared loop over an ``int`` would slow.
"""
from __future__ import annotations

from collections.abc import Callable
from functools import cache
from typing import Any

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
