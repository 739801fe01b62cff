"""COB-ID objects of CiA 301 (PDO, SYNC, EMCY): the identifier and its flag bits."""
from __future__ import annotations

#: COB-ID bits of PDO, SYNC and EMCY objects: bit 31 "not valid", bit 29 29-bit frame.
COB_ID_INVALID, COB_ID_EXTENDED = 1 << 31, 1 << 29


def split_cob_id(cob: int) -> tuple[int, bool]:
    """The CAN identifier and whether it is a 29-bit one, of COB-ID object value ``cob``."""
    extended = bool(cob & COB_ID_EXTENDED)
    return cob & (0x1FFFFFFF if extended else 0x7FF), extended
