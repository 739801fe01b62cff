"""The heartbeat producer (0x1017) and consumer (0x1016) of a CANopen slave (CiA 301).

Times are quantised to the slave's ticks: a heartbeat goes out at the first tick within
half a tick of its due time; a monitored producer is lost at the first tick more than
its heartbeat time [s] after its last heartbeat.
"""
from __future__ import annotations

from collections.abc import Iterator

from hydrahil.devices.slave.local_node import LocalStore

HEARTBEAT_BASE = 0x700
PRODUCER_TIME, CONSUMER_TIMES = 0x1017, 0x1016


class Heartbeat:
    """When the slave's own heartbeat is due, and which monitored heartbeats it lost.

    Parameters
    ----------
    store : LocalStore
    period_s : float
        The slave's tick period [s].
    """

    def __init__(self, store: LocalStore, period_s: float):
        self.store = store
        self.period_s = period_s
        self._next: float | None = None
        self._consumers: dict[int, float] | None = None   # read once per change of 0x1016
        self._consumed: dict[int, float] = {}   # producer node ID -> last heartbeat [s]
        self._lost: set[int] = set()

    # --- producer ---------------------------------------------------------------------------
    def producer_ms(self) -> int:
        """The producer heartbeat time 0x1017 [ms]; 0: none."""
        return self.store.unsigned(PRODUCER_TIME, 0) if PRODUCER_TIME in self.store else 0

    def restart(self, now: float, period_ms: int | None = None) -> None:
        """The next heartbeat one period [ms, default 0x1017] after ``now`` [s]."""
        period_ms = self.producer_ms() if period_ms is None else period_ms
        self._next = now + period_ms * 1e-3 if period_ms > 0 else None

    def due(self, now: float) -> bool:
        """A heartbeat is due at the tick at ``now`` [s]; call :meth:`sent` once it went."""
        return self._next is not None and now >= self._next - self.period_s / 2

    def sent(self, now: float) -> None:
        """The heartbeat due went out at ``now`` [s]: the next one a period after it was due."""
        assert self._next is not None
        period_s = self.producer_ms() * 1e-3
        self._next = max(self._next + period_s, now + period_s / 2)

    # --- consumer ---------------------------------------------------------------------------
    def consumer_times(self) -> dict[int, float]:
        """Monitored producers (0x1016): node ID -> heartbeat time [s]."""
        if self._consumers is None:
            times = {}
            for subindex in self.store.subindices(CONSUMER_TIMES)[1:]:
                entry = self.store.unsigned(CONSUMER_TIMES, subindex)
                producer, time_ms = (entry >> 16) & 0x7F, entry & 0xFFFF
                if producer and time_ms:
                    times[producer] = time_ms * 1e-3
            self._consumers = times
        return self._consumers

    def heard(self, producer: int, data: bytes, now: float) -> None:
        """A heartbeat frame of node ``producer`` at ``now`` [s]."""
        if producer in self.consumer_times() and len(data) == 1:
            self._consumed[producer] = now
            self._lost.discard(producer)

    def newly_lost(self, now: float) -> Iterator[int]:
        """The monitored producers whose heartbeat stopped by ``now`` [s], each once."""
        if not self._consumed:
            return
        for producer, time_s in self.consumer_times().items():
            seen = self._consumed.get(producer)
            if seen is not None and producer not in self._lost and now - seen > time_s:
                self._lost.add(producer)
                yield producer

    def forget_consumers(self) -> None:
        """0x1016 may have changed: read it again when next needed."""
        self._consumers = None

    def reset_monitoring(self) -> None:
        """No heartbeat heard yet, none lost (0x1016 written, a reset)."""
        self._consumed.clear()
        self._lost.clear()
