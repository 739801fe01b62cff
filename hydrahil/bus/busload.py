"""Frame length on the wire and bus load of a CAN matrix (classic CAN)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hydrahil.matrix.codec import MatrixCodec

INTERFRAME_SPACE_BITS = 3


def frame_bits_worst_case(dlc_bytes: int, extended_id: bool = False, fd: bool = False) -> int:
    """Bits of one data frame with worst-case bit stuffing, plus the 3-bit IFS.

    Classic, standard ID: 44 + 8n fixed bits, of which the 34 + 8n before the CRC
    delimiter are stuffable (at most one stuff bit per 4 bits after the first);
    extended ID: 64 + 8n and 54 + 8n. CAN FD (no bit-rate switch): 22 (41 extended)
    header bits and the data are stuffable, then the stuff count and CRC-17 (CRC-21
    above 16 bytes) with their fixed stuff bits, and a 10-bit trailer.
    """
    if fd:
        if not 0 <= dlc_bytes <= 64:
            raise ValueError(f"CAN FD carries 0..64 data bytes, got {dlc_bytes}")
        stuffable = (41 if extended_id else 22) + 8 * dlc_bytes
        crc_field = 4 + (17 if dlc_bytes <= 16 else 21)
        return stuffable + (stuffable - 1) // 4 + crc_field + -(-crc_field // 4) + 10 + INTERFRAME_SPACE_BITS
    if not 0 <= dlc_bytes <= 8:
        raise ValueError(f"classic CAN carries 0..8 data bytes, got {dlc_bytes}")
    fixed, stuffable = (64, 54) if extended_id else (44, 34)
    data = 8 * dlc_bytes
    return fixed + data + (stuffable + data - 1) // 4 + INTERFRAME_SPACE_BITS


def frame_bits_mean(dlc_bytes: int, extended_id: bool = False, fd: bool = False) -> float:
    """Bits of one data frame with the stuffing random data needs on average, plus the IFS.

    In a random bit stream a stuff bit follows, on average, every 30 stuffable bits
    (a run of five equal bits grows from one in 2 + 4 + 8 + 16 expected bits). CAN FD
    frames are counted at their worst case (:func:`frame_bits_worst_case`).
    """
    if fd:
        return float(frame_bits_worst_case(dlc_bytes, extended_id, fd))
    worst = frame_bits_worst_case(dlc_bytes, extended_id)
    stuffable = (54 if extended_id else 34) + 8 * dlc_bytes
    return worst - (stuffable - 1) // 4 + stuffable / 30


@dataclass(frozen=True)
class LoadLine:
    """Bus-load share of one cyclic message."""

    name: str
    frame_id: int
    cycle_s: float
    bits: int

    def bits_per_second(self) -> float:
        """Wire bits per second [bit/s]."""
        return self.bits / self.cycle_s


def bus_load(codec: MatrixCodec, bitrate: float) -> tuple[list[LoadLine], float]:
    """Worst-case load of every cyclic message of a :class:`MatrixCodec` at ``bitrate``.

    Returns the per-message lines and the total load as a fraction of the bit rate.
    """
    lines = [LoadLine(c.name, c.frame_id, c.cycle_s, frame_bits_worst_case(c.length, c.is_extended_id, c.is_fd))
             for c in codec.by_name.values() if c.cycle_s > 0]
    total = sum(line.bits_per_second() for line in lines) / bitrate
    return lines, total
