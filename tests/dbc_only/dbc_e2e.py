"""What the DBC-only nodes share: E2E profiles 2 and 5 as the DBC lays them down, and the
receive-then-spin loop on absolute deadlines.

Nothing from hydrahil: cantools' CRCs and the matrix's ``E2E_Profile`` (5, or 2 where the
DBC gives none) and ``E2E_DataID`` attributes. Profile 2: CRC-8 in byte 0, alive counter
(mod 16) in the low nibble of byte 1; profile 5: CRC-16 little-endian in bytes 0-1, alive
counter (mod 256) in byte 2.
"""
from __future__ import annotations

import time

from cantools.autosar import apply_profile5_crc, check_profile5_crc, compute_profile2_crc

#: Per profile: (start, length) of the CRC and the counter signal, and the counter modulo.
E2E_FIELDS = {2: ((0, 8), (8, 4)), 5: ((0, 16), (16, 8))}
MODULO = {2: 16, 5: 256}


def _attribute(message, name, default=None):
    attributes = message.dbc.attributes
    return attributes[name].value if name in attributes else default


def data_id(message) -> int:
    """The message's ``E2E_DataID`` attribute."""
    return int(_attribute(message, "E2E_DataID"))


def profile(message) -> int:
    """The message's ``E2E_Profile`` attribute: 5, or 2 where it has none."""
    return int(_attribute(message, "E2E_Profile", 2))


def e2e_signals(message) -> set[str]:
    """The names of the message's CRC and counter signals."""
    return {s.name for s in message.signals if (s.start, s.length) in E2E_FIELDS[profile(message)]}


def next_counter(message, counter: int) -> int:
    """The alive counter after ``counter``."""
    return (counter + 1) % MODULO[profile(message)]


def counter_of(message, data: bytes) -> int:
    """The alive counter a payload carries."""
    return data[2] if profile(message) == 5 else data[1] & 0x0F


def protect(payload: bytearray, counter: int, message) -> bytes:
    """Alive counter and CRC of the message's profile, written into ``payload``."""
    did = data_id(message)
    if profile(message) == 5:
        payload[2] = counter & 0xFF
        return bytes(apply_profile5_crc(bytes(payload), did))
    payload[1] = (payload[1] & 0xF0) | (counter & 0x0F)
    payload[0] = compute_profile2_crc(bytes(payload), did)
    return bytes(payload)


def crc_ok(message, data: bytes) -> bool:
    """Whether a payload carries the CRC of its message's profile and data ID."""
    if profile(message) == 5:
        return bool(check_profile5_crc(bytes(data), data_id(message)))
    return compute_profile2_crc(bytes(data), data_id(message)) == data[0]


class Checker:
    """E2E receive check of one message: length, CRC, repeated counter."""

    def __init__(self, message):
        self.message = message
        self.last = None
        self.accepted = 0

    def check(self, data: bytes) -> str:
        if len(data) != self.message.length:
            return "length"
        if not crc_ok(self.message, data):
            return "crc"
        counter = counter_of(self.message, data)
        if counter == self.last:
            return "counter"
        self.last = counter
        self.accepted += 1
        return "ok"


def frames_until(bus, deadline: float, margin_s: float = 100e-6, max_backlog: int = 64):
    """Data frames received until ``margin_s`` before ``deadline`` (perf_counter seconds).

    When already late, still yields up to ``max_backlog`` frames that are queued, so a
    late tick does not leave the receive buffer to overflow.
    """
    backlog = 0
    while True:
        remaining = deadline - time.perf_counter() - margin_s
        if remaining <= 0:
            backlog += 1
            if backlog > max_backlog:
                return
        msg = bus.recv(timeout=max(remaining, 0.0))
        if msg is None:
            if remaining <= 0:
                return
            continue
        if not (msg.is_error_frame or msg.is_remote_frame):
            yield msg


def spin_until(deadline: float, period: float) -> tuple[float, int]:
    """Busy-wait to ``deadline``; returns (lateness [s], whole periods missed)."""
    while time.perf_counter() < deadline:
        pass
    late = time.perf_counter() - deadline
    return late, int(late // period) if late > period else 0
