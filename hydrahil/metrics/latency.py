"""Latency and jitter statistics, and the raw python-can echo that is their floor."""
from __future__ import annotations

import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import can
import numpy as np


def percentiles_us(samples_s: Sequence[float] | np.ndarray,
                   points: Sequence[float] = (50, 90, 99, 99.9)) -> dict[str, float]:
    """Percentiles of durations given in seconds, in microseconds (``p50``, ``p99``, ...)."""
    values = np.asarray(samples_s, dtype=float) * 1e6
    if values.size == 0:
        return {f"p{p:g}": float("nan") for p in points} | {"max": float("nan"), "n": 0}
    stats = {f"p{p:g}": float(np.percentile(values, p)) for p in points}
    stats["max"] = float(values.max())
    stats["n"] = int(values.size)
    return stats


@contextmanager
def echoing(bus: can.BusABC, frame_id: int = 0x7F0) -> Iterator[None]:
    """While in the block, a thread on ``bus`` answers each frame ``frame_id`` with ``frame_id + 1``.

    The echo side does nothing but ``recv`` and ``send``: the floor of any Python node's
    sensor-to-command latency on that bus.
    """
    stop = threading.Event()

    def echo():
        while not stop.is_set():
            msg = bus.recv(timeout=0.05)
            if msg is not None and msg.arbitration_id == frame_id:
                bus.send(can.Message(arbitration_id=frame_id + 1, data=msg.data, is_extended_id=False))

    thread = threading.Thread(target=echo, name="echo", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(timeout=1.0)


def echo_round_trips(bus_a: can.BusABC, bus_b: can.BusABC, count: int = 1000,
                     frame_id: int = 0x7F0, timeout: float = 1.0) -> list[float]:
    """Round-trip times [s] of ``count`` frames sent on ``bus_a`` and echoed at once by ``bus_b``
    (:func:`echoing`)."""
    with echoing(bus_b, frame_id):
        times, _ = round_trips(bus_a, count, frame_id, timeout)
    return times


def round_trips(bus: can.BusABC, count: int, frame_id: int = 0x7F0,
                timeout: float = 1.0) -> tuple[list[float], int]:
    """Send ``count`` frames ``frame_id`` and time the answer ``frame_id + 1`` to each [s].

    Returns the round-trip times and the number of frames not answered within
    ``timeout``. Stale answers (to an earlier frame) are skipped by their first data byte.
    """
    times, lost = [], 0
    payload = bytearray(8)
    for i in range(count):
        payload[0] = i & 0xFF
        start = time.perf_counter()
        bus.send(can.Message(arbitration_id=frame_id, data=payload, is_extended_id=False))
        deadline = start + timeout
        while True:
            reply = bus.recv(timeout=max(deadline - time.perf_counter(), 0.0))
            if reply is None:
                lost += 1
                break
            if reply.arbitration_id == frame_id + 1 and reply.data[0] == payload[0]:
                times.append(time.perf_counter() - start)
                break
    return times, lost
