"""One FMU instance, FMI 2.0 or 3.0, co-simulation or model exchange, behind one set of calls.

:func:`instantiate` makes it from an :class:`~hydrahil.plants.fmu.archive.FmuArchive`, sets
the start values and parameters, and initialises it at t = 0 (a model-exchange FMU then
in continuous-time mode after its initial event iteration). A failing call is a
:class:`~hydrahil.errors.ConfigError` when made (instantiate, initialise) and an
:class:`~hydrahil.errors.PlantDiverged` while stepping (:mod:`~hydrahil.plants.fmu.exchange` makes the
per-tick calls).
"""
from __future__ import annotations

import math
import os
import struct
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from hydrahil.errors import ConfigError, PlantDiverged
from hydrahil.plants.fmu.archive import FmuArchive, import_fmpy


@dataclass(frozen=True)
class SavedState:
    """A state an FMU saved: its handle (``fmi2FMUstate`` / ``fmi3FMUState``) and the next time
    event its last event iteration announced [s] (inf: none)."""

    handle: Any
    next_event_time: float


class FmuInstance:
    """An instantiated, initialised FMU.

    Attributes
    ----------
    fmu : fmpy FMU2Slave, FMU2Model, FMU3Slave or FMU3Model
    fmi3 : bool
    co_simulation : bool
    next_event_time : float
        Model exchange: the time event the last event iteration announced [s] (inf: none).
    can_save_state : bool
        The FMU can get and set its state (``canGetAndSetFMUstate``).
    can_serialize_state : bool
        It can also turn a saved state into bytes and back (``canSerializeFMUstate``).

    ``initialise=False`` leaves it instantiated only, for :meth:`restore_state` of a state
    another instance saved (:meth:`deserialize_state`).
    """

    def __init__(self, archive: FmuArchive, settings: Sequence[tuple[int, float]], initialise: bool = True):
        fmpy = import_fmpy()
        description = archive.description
        self.fmi3 = description.fmiVersion == "3.0"
        self.co_simulation = archive.interface == "CoSimulation"
        self.can_save_state, self.can_serialize_state = state_capabilities(archive)
        self.name = archive.name
        self.next_event_time = math.inf
        working_directory = os.getcwd()
        try:
            self.fmu = fmpy.instantiate_fmu(archive.unzipdir, description, archive.interface)
        except Exception as exc:
            raise ConfigError(f"FMU {archive.name}: fails to instantiate: {exc}") from None
        finally:  # FMPy changes into the binary's folder to load it and stays there when that fails
            os.chdir(working_directory)
        try:
            if initialise:
                self._initialise(settings)
        except Exception as exc:
            self.free()
            raise ConfigError(f"FMU {archive.name}: fails to initialise: {exc}") from None
        self.nx = description.numberOfContinuousStates
        self.nz = description.numberOfEventIndicators
        # a plant nobody closes (a run's node dropped) frees its instance when collected; not at exit
        self._release = weakref.finalize(self, _release, self.fmu)
        self._release.atexit = False

    def _initialise(self, settings: Sequence[tuple[int, float]]) -> None:
        """Set ``settings`` (value reference, value) and initialise at t = 0 (model exchange: into
        continuous-time mode after the initial event iteration)."""
        fmu = self.fmu
        if not self.fmi3:
            fmu.setupExperiment(startTime=0.0)
        for reference, value in settings:
            self.set([reference], [value])
        if self.fmi3:
            fmu.enterInitializationMode(startTime=0.0)
        else:
            fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        if not self.co_simulation:
            self.event_iteration()
            fmu.enterContinuousTimeMode()

    def set(self, references: Sequence[int], values: Sequence[float]) -> None:
        """Set Real / Float64 variables by value reference."""
        if self.fmi3:
            self.fmu.setFloat64(references, values)
        else:
            self.fmu.setReal(references, values)

    def get(self, references: Sequence[int]) -> list[float]:
        """Real / Float64 variables by value reference."""
        return self.fmu.getFloat64(references) if self.fmi3 else self.fmu.getReal(references)

    def event_iteration(self) -> bool:
        """Model exchange: update the discrete states until stable; whether the continuous states
        changed. Keeps the FMU's next time event in :attr:`next_event_time`."""
        changed = False
        while True:
            update = self.fmu.updateDiscreteStates if self.fmi3 else self.fmu.newDiscreteStates
            needed, terminate, _, values_changed, time_defined, time = update()
            changed = changed or bool(values_changed)
            if terminate:
                raise PlantDiverged("asked to terminate in its event iteration")
            if not needed:
                self.next_event_time = float(time) if time_defined else math.inf
                return changed

    def save_state(self) -> SavedState:
        """The FMU's state (``canGetAndSetFMUstate``), for :meth:`restore_state`."""
        return SavedState(self.fmu.getFMUState(), self.next_event_time)

    def restore_state(self, state: SavedState) -> None:
        """Back to a state of :meth:`save_state` (or of :meth:`deserialize_state`)."""
        self.fmu.setFMUState(state.handle)   # FMPy names the FMI 2.0 call by its FMI 3.0 name too
        self.next_event_time = state.next_event_time

    def serialize_state(self, state: SavedState) -> bytes:
        """A state of :meth:`save_state` as bytes (``canSerializeFMUstate``), for another process."""
        return struct.pack("<d", state.next_event_time) + bytes(self.fmu.serializeFMUState(state.handle))

    def deserialize_state(self, data: bytes) -> SavedState:
        """The state ``data`` of :meth:`serialize_state` (of any instance of the same FMU), for :meth:`restore_state`."""
        (next_event_time,), fmu_state = struct.unpack("<d", data[:8]), data[8:]
        deserialize = self.fmu.deserializeFMUState if self.fmi3 else self.fmu.deSerializeFMUstate
        return SavedState(deserialize(fmu_state), next_event_time)

    def free(self) -> None:
        """Terminate and free the instance (once), ignoring an FMU that already failed."""
        release = getattr(self, "_release", None)
        if release is not None:
            release()
        else:  # failed before it was initialised
            _release(self.fmu)


def state_capabilities(archive: FmuArchive) -> tuple[bool, bool]:
    """Whether the FMU's interface in ``archive`` can get and set its state, and serialise it
    (FMI 2.0 ``canGetAndSetFMUstate``, ``canSerializeFMUstate``; FMI 3.0 ``...FMUState``)."""
    description = archive.description
    kind = description.coSimulation if archive.interface == "CoSimulation" else description.modelExchange
    can_save = bool(getattr(kind, "canGetAndSetFMUstate", False))
    return can_save, can_save and bool(getattr(kind, "canSerializeFMUstate", False))


def _release(fmu: Any) -> None:
    """Terminate and free an FMPy instance; a failed FMU may refuse to terminate and is freed all the same."""
    try:
        fmu.terminate()
    except Exception:
        pass
    try:
        fmu.freeInstance()
    except Exception:
        pass
