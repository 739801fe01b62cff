"""Runs of one FMU that start from one saved, initialised state instead of initialising each.

A sweep runs the same FMU many times from t = 0. Where the FMU can get and set its state
(``canGetAndSetFMUstate``), :class:`SavedStart` initialises it once per setting set
(parameters and start values), saves that state and gives every later run an instance
restored to it: :data:`SERIALIZED` where the FMU also serialises its state (the bytes go to
the worker processes with the runs, a worker instantiates and restores them without
initialising), else :data:`PER_WORKER` (each worker process initialises once and restores
its own saved state). An instance a run ends with is restored for the next one, so a
worker instantiates each FMU once. :func:`start_mode` says which one an FMU allows.
"""
from __future__ import annotations

import os
import time
import uuid
from collections.abc import Callable, Sequence
from typing import Any

from hydrahil.plants.fmu.archive import FmuArchive
from hydrahil.plants.fmu.instance import FmuInstance, state_capabilities

#: The main process initialises once, saves and serialises the state; workers restore the bytes.
SERIALIZED = "serialized"
#: Each worker process initialises once and restores its own saved state for each run.
PER_WORKER = "per-worker"
#: What the sweep's summary says of each mode.
MODE_TEXT = {SERIALIZED: "one state initialised in the main process, serialised to the workers, restored per run",
             PER_WORKER: "each worker initialises once and restores its own saved state per run"}

#: Instances ready for a run, at their saved start: token -> setting key -> [(instance, state)].
_ready: dict[str, dict[tuple, list[tuple[FmuInstance, Any]]]] = {}


def start_mode(archive: FmuArchive) -> str | None:
    """:data:`SERIALIZED`, :data:`PER_WORKER` or None (the FMU cannot get and set its state)."""
    can_save, can_serialize = state_capabilities(archive)
    return (SERIALIZED if can_serialize else PER_WORKER) if can_save else None


class SavedStart:
    """The saved initialised states the FMU plants of one sweep start from.

    Parameters
    ----------
    mode : {SERIALIZED, PER_WORKER}

    Attributes
    ----------
    serialized : dict
        Setting key -> the serialised state (:data:`SERIALIZED`), made in the process that made
        this object and pickled with it.
    fresh_start_s : list of float
        Wall time of each instantiation and initialisation this process made [s].

    Pickles as its token, mode and serialised states: the live instances stay in their process.
    """

    def __init__(self, mode: str):
        self.token = uuid.uuid4().hex
        self.mode = mode
        self.serialized: dict[tuple, bytes] = {}
        self.fresh_start_s: list[float] = []
        self._origin = os.getpid()

    def __repr__(self) -> str:
        return f"SavedStart({self.mode!r}, token={self.token!r})"

    def __getstate__(self) -> dict:
        return {"token": self.token, "mode": self.mode, "serialized": self.serialized}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state, fresh_start_s=[], _origin=None)

    def acquire(self, archive: FmuArchive, settings: Sequence[tuple[int, float]]
                ) -> tuple[FmuInstance, Callable[[bool], None], float]:
        """An instance of ``archive`` at the saved start of ``settings`` (value reference, value).

        Returns the instance, ``release(reusable)`` that keeps it for the next run (frees it when
        not ``reusable``: a failed run), and the wall time it took [s].
        """
        key = (str(archive.path), archive.interface, tuple(settings))
        ready = _pool(self.token).setdefault(key, [])
        started = time.perf_counter()
        if ready:
            instance, state = ready.pop()
            instance.restore_state(state)
        elif key in self.serialized:
            instance = FmuInstance(archive, settings, initialise=False)
            state = instance.deserialize_state(self.serialized[key])
            instance.restore_state(state)
        else:
            instance = FmuInstance(archive, settings)
            state = instance.save_state()
            self.fresh_start_s.append(time.perf_counter() - started)
            if self.mode == SERIALIZED and os.getpid() == self._origin:
                self.serialized[key] = instance.serialize_state(state)
        took = time.perf_counter() - started

        def release(reusable: bool) -> None:
            if reusable:
                ready.append((instance, state))
            else:
                instance.free()
        return instance, release, took


def _pool(token: str) -> dict[tuple, list[tuple[FmuInstance, Any]]]:
    """The ready instances of sweep ``token``; those of earlier sweeps in this process are freed."""
    for other in [t for t in _ready if t != token]:
        for pairs in _ready.pop(other).values():
            for instance, _ in pairs:
                instance.free()
    return _ready.setdefault(token, {})
