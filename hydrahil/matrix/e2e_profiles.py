"""The arithmetic of AUTOSAR E2E profiles 1, 2, 4 and 5 over a payload held as a little-endian ``int``.

One set of :func:`~hydrahil.jit.jitable` functions, called per frame by the node engine
(:class:`hydrahil.matrix.e2e.E2EReceiver`, :mod:`hydrahil.matrix.compiled_codec`) and,
compiled, by the lockstep loop (:mod:`hydrahil.sim.compiled`): seal a payload (counter,
CRC and the profile's other header fields), judge whether a received one is intact and
read its counter (the counter check is :func:`hydrahil.matrix.e2e.counter_check`). The
per-profile dispatchers are compiled as calls, not inlined: inlined at every site of the
loop their four CRC loops would multiply its compile time. ``tables`` is
:data:`hydrahil.matrix.crc.CRC_TABLES` (tuples) or the same rows as an array.

Layouts (byte ``i`` of the frame is bits ``8 i .. 8 i + 7`` of the ``int``):

* profile 1: CRC-8 SAE J1850 in byte 0, 4-bit counter 0..14 in the low nibble of byte 1;
  the CRC covers the 16-bit data ID (by its data ID mode: both bytes, alternating by the
  counter's parity, the low byte only, or the low byte plus the low nibble of the high
  byte sent in the high nibble of byte 1), then bytes 1.. (``E2E_P01Protect``);
* profile 2: CRC-8 AUTOSAR in byte 0, 4-bit counter 0..15 in the low nibble of byte 1;
  the CRC covers bytes 1.. then the 8-bit data ID (one ID for every counter value);
* profile 4: 16-bit length, 16-bit counter, 32-bit data ID and CRC-32P4, big-endian, in
  bytes 0-11 (frames of 12 bytes or more: CAN FD); the CRC covers bytes 0-7 and 12..;
* profile 5: CRC-16 CCITT little-endian in bytes 0-1, 8-bit counter in byte 2; the CRC
  covers bytes 2.. then the 16-bit data ID, low byte first (``E2E_P05Protect``, equal
  to ``cantools.autosar.compute_profile5_crc``).
"""
from __future__ import annotations

from typing import Any

from hydrahil.jit import jitable
from hydrahil.matrix.crc import (
    T_CRC8_AUTOSAR,
    T_CRC8_SAE_J1850,
    T_CRC16_CCITT,
    T_CRC32_P4,
    crc8_bytes,
    crc16_byte,
    crc16_bytes,
    crc32_reflected_bytes,
)

PROFILES = (1, 2, 4, 5)
#: Profile 1's data ID modes (AUTOSAR ``E2E_P01DataIDMode``), the DBC's ``E2E_DataIDMode`` values.
DATA_ID_BOTH, DATA_ID_ALT, DATA_ID_LOW, DATA_ID_NIBBLE = range(4)
DATA_ID_MODES = {"both": DATA_ID_BOTH, "alt": DATA_ID_ALT, "low": DATA_ID_LOW, "nibble": DATA_ID_NIBBLE}
#: Per profile: counter modulo, E2E header [bits] from bit 0, largest data ID, shortest frame [bytes].
COUNTER_MODULO = {1: 15, 2: 16, 4: 1 << 16, 5: 1 << 8}
HEADER_BITS = {1: 12, 2: 12, 4: 96, 5: 24}
DATA_ID_LIMIT = {1: 0xFFFF, 2: 0xFF, 4: 0xFFFFFFFF, 5: 0xFFFF}
MIN_LENGTH = {1: 2, 2: 2, 4: 12, 5: 3}
#: Width of each profile's CRC [bits]: a random payload passes it with chance 2**-bits.
CRC_BITS = {1: 8, 2: 8, 4: 32, 5: 16}


def header_bits(profile: int, data_id_mode: int = DATA_ID_BOTH) -> int:
    """Bits of the E2E header from bit 0 (profile 1 in nibble mode: byte 1's high nibble too)."""
    return 16 if profile == 1 and data_id_mode == DATA_ID_NIBBLE else HEADER_BITS[profile]


@jitable(inline=True)
def counter_modulo(profile: int) -> int:
    """The alive counter's modulo of ``profile``."""
    if profile == 1:
        return 15
    if profile == 2:
        return 16
    if profile == 4:
        return 65536
    return 256


@jitable(inline=True)
def _byte(payload: int, index: int) -> int:
    return (payload >> (8 * index)) & 0xFF


@jitable(inline=True)
def _be_field(payload: int, first: int, size: int) -> int:
    """The big-endian field of ``size`` bytes from byte ``first``."""
    value = 0
    for index in range(first, first + size):
        value = (value << 8) | _byte(payload, index)
    return value


@jitable(inline=True)
def _put_be_field(payload: int, first: int, size: int, value: int) -> int:
    for k in range(size):
        shift = 8 * (first + size - 1 - k)
        payload = (payload & ~(0xFF << shift)) | (((value >> (8 * k)) & 0xFF) << shift)
    return payload


@jitable(inline=True)
def e2e_counter(profile: int, payload: int) -> int:
    """The alive counter of a ``profile`` payload."""
    if profile == 5:
        return _byte(payload, 2)
    if profile == 4:
        return _be_field(payload, 2, 2)
    return _byte(payload, 1) & 0x0F


@jitable
def e2e_crc(profile: int, payload: int, length: int, data_id: int, data_id_mode: int, tables: Any) -> int:
    """The CRC of the ``length``-byte ``payload`` of ``profile`` with ``data_id`` (and, for
    profile 1, ``data_id_mode``): the value its CRC field must hold."""
    if profile == 2:
        table = tables[T_CRC8_AUTOSAR]
        return table[crc8_bytes(0xFF, payload, 1, length, table) ^ (data_id & 0xFF)] ^ 0xFF
    if profile == 5:
        table = tables[T_CRC16_CCITT]
        crc = crc16_bytes(0xFFFF, payload, 2, length, table)
        crc = crc16_byte(crc, data_id & 0xFF, table)
        return crc16_byte(crc, (data_id >> 8) & 0xFF, table)
    if profile == 4:
        table = tables[T_CRC32_P4]
        crc = crc32_reflected_bytes(0xFFFFFFFF, payload, 0, 8, table)
        return crc32_reflected_bytes(crc, payload, 12, length, table) ^ 0xFFFFFFFF
    table = tables[T_CRC8_SAE_J1850]  # profile 1: start value 0x00, no final XOR
    low, high = data_id & 0xFF, (data_id >> 8) & 0xFF
    if data_id_mode == DATA_ID_BOTH:
        crc = table[table[low] ^ high]
    elif data_id_mode == DATA_ID_ALT:
        crc = table[low] if (_byte(payload, 1) & 0x0F) % 2 == 0 else table[high]
    elif data_id_mode == DATA_ID_LOW:
        crc = table[low]
    else:  # DATA_ID_NIBBLE: the low byte, then a zero byte; the nibble travels in byte 1
        crc = table[table[low]]
    return crc8_bytes(crc, payload, 1, length, table)


@jitable
def e2e_seal(profile: int, payload: int, length: int, counter: int, data_id: int, data_id_mode: int,
             tables: Any) -> int:
    """``payload`` with the E2E header of ``profile`` written: ``counter``, the CRC and, for
    profile 4, length and data ID (profile 1 in nibble mode: the data ID's nibble)."""
    if profile == 5:
        payload = (payload & ~0xFFFFFF) | ((counter & 0xFF) << 16)
        return payload | e2e_crc(profile, payload, length, data_id, data_id_mode, tables)
    if profile == 4:
        payload = _put_be_field(payload, 0, 2, length)
        payload = _put_be_field(payload, 2, 2, counter & 0xFFFF)
        payload = _put_be_field(payload, 4, 4, data_id)
        return _put_be_field(payload, 8, 4, e2e_crc(profile, payload, length, data_id, data_id_mode, tables))
    payload = (payload & ~0xFFF) | ((counter & 0x0F) << 8)
    if profile == 1 and data_id_mode == DATA_ID_NIBBLE:
        payload = (payload & ~0xF000) | (((data_id >> 8) & 0x0F) << 12)
    return payload | e2e_crc(profile, payload, length, data_id, data_id_mode, tables)


@jitable
def e2e_intact(profile: int, payload: int, length: int, data_id: int, data_id_mode: int, tables: Any) -> bool:
    """Whether a received ``payload`` of ``length`` bytes carries the right CRC (and, for
    profile 4, length and data ID; for profile 1, a counter below 15 and the data ID's
    nibble in nibble mode): AUTOSAR's WRONGCRC / ERROR when not."""
    crc = e2e_crc(profile, payload, length, data_id, data_id_mode, tables)
    if profile == 5:
        return (payload & 0xFFFF) == crc
    if profile == 4:
        return _be_field(payload, 8, 4) == crc and _be_field(payload, 0, 2) == length \
            and _be_field(payload, 4, 4) == data_id
    if profile == 1:
        if _byte(payload, 1) & 0x0F == 15:
            return False
        if data_id_mode == DATA_ID_NIBBLE and (_byte(payload, 1) >> 4) != ((data_id >> 8) & 0x0F):
            return False
    return (payload & 0xFF) == crc
