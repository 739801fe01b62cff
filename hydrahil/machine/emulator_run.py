"""The emulated machine alone on a python-can bus, on the wall clock, for an external ECU."""
from __future__ import annotations

import threading
from collections.abc import Iterable

import can
import numpy as np

from hydrahil.machine.emulator import build_machine_emulator
from hydrahil.runtime.realtime import run_realtime


def run_machine_emulator(preset: str, bus: can.BusABC, duration_s: float | None, *, faults: Iterable[str] = (),
                         seed: int = 0, stop: threading.Event | None = None,
                         logger: can.Listener | None = None) -> dict:
    """Run the emulated ``preset`` with ``faults`` (``KIND:FUNCTION``) on ``bus`` for ``duration_s``
    seconds (None: until ``stop`` is set); its summary, with the ticks' lateness [us]."""
    emulator = build_machine_emulator(preset, faults=faults, seed=seed)
    group = emulator.group()
    stats = run_realtime(group, bus, duration_s, stop=stop, logger=logger)
    lateness = np.asarray(stats.lateness, dtype=float) * 1e6
    timing = {"ticks": stats.ticks, "overruns": stats.overruns, "skipped": stats.skipped,
              "member_ticks_skipped": group.skipped_ticks, "send_errors": group.send_errors,
              "lateness_us": {"p50": float(np.percentile(lateness, 50)), "p99": float(np.percentile(lateness, 99)),
                              "max": float(lateness.max())} if lateness.size else None}
    return {**emulator.summary(), "timing": timing}
