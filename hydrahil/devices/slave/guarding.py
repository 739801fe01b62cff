"""Node guarding and life guarding of a CANopen slave (CiA 301), for devices without heartbeat.

The master sends a remote frame on 0x700 + node ID; the slave answers with one byte:
its NMT state in bits 0-6 and a toggle bit 7 that alternates from 0, starting again
after a reset. Life guarding: once guarded, with guard time 0x100C [ms] and life time
factor 0x100D both non-zero, no guard request for their product (the life time) is a
life guarding event, reported once until the next request.
"""
from __future__ import annotations

from hydrahil.devices.slave.local_node import LocalStore

GUARD_TIME, LIFE_TIME_FACTOR = 0x100C, 0x100D
TOGGLE_BIT = 0x80


class Guarding:
    """The guard answers and the life time watch of ``store``'s 0x100C / 0x100D."""

    def __init__(self, store: LocalStore):
        self.store = store
        self.toggle = 0
        self.last_request: float | None = None
        self.lost = False

    def life_time_s(self) -> float:
        """Guard time times life time factor [s]; 0: life guarding off."""
        if GUARD_TIME not in self.store or LIFE_TIME_FACTOR not in self.store:
            return 0.0
        return self.store.unsigned(GUARD_TIME, 0) * self.store.unsigned(LIFE_TIME_FACTOR, 0) * 1e-3

    def answer(self, state_byte: int, now: float) -> bytes:
        """The answer to a guard request at ``now`` [s] from a node in NMT state ``state_byte``."""
        self.last_request, self.lost = now, False
        data = bytes([state_byte | self.toggle])
        self.toggle ^= TOGGLE_BIT
        return data

    def newly_lost(self, now: float) -> bool:
        """Whether the life time ran out at ``now`` [s] since the last request (once per loss)."""
        life = self.life_time_s()
        if self.lost or self.last_request is None or life <= 0 or now - self.last_request <= life:
            return False
        self.lost = True
        return True

    def reset(self) -> None:
        """Reset communication: toggle bit from 0, not guarded until the next request."""
        self.toggle, self.last_request, self.lost = 0, None, False
