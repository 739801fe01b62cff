"""One FMU instance, FMI 2.0 or 3.0, co-simulation or model exchange, behind one set of calls.

:func:`instantiate` makes it from an :class:`~hydrahil.plants.fmu.archive.FmuArchive`, sets
the start values and parameters, and initialises it at t = 0 (a model-exchange FMU then
in continuous-time mode after its initial event iteration). A failing call is a
:class:`~hydrahil.errors.ConfigError` when made (instantiate, initialise) and an
:class:`~hydrahil.errors.PlantDiverged` while stepping (:mod:`~hydrahil.plants.fmu.exchange` makes the
per-tick calls).
"""
from __future__ import annotations

import os
import weakref
from collections.abc import Sequence
from typing import Any

from hydrahil.errors import ConfigError, PlantDiverged
from hydrahil.plants.fmu.archive import FmuArchive, import_fmpy


class FmuInstance:
    """An instantiated, initialised FMU.

    Attributes
    ----------
    fmu : fmpy FMU2Slave, FMU2Model, FMU3Slave or FMU3Model
    fmi3 : bool
    co_simulation : bool
    can_save_state : bool
        The FMU can get and set its state (``canGetAndSetFMUstate``).
    """

    def __init__(self, archive: FmuArchive, settings: Sequence[tuple[int, float]]):
        fmpy = import_fmpy()
        description = archive.description
        self.fmi3 = description.fmiVersion == "3.0"
        self.co_simulation = archive.interface == "CoSimulation"
        kind = description.coSimulation if self.co_simulation else description.modelExchange
        self.can_save_state = bool(getattr(kind, "canGetAndSetFMUstate", False))
        self.name = archive.name
        working_directory = os.getcwd()
        try:
            self.fmu = fmpy.instantiate_fmu(archive.unzipdir, description, archive.interface)
        except Exception as exc:
            raise ConfigError(f"FMU {archive.name}: fails to instantiate: {exc}") from None
        finally:  # FMPy changes into the binary's folder to load it and stays there when that fails
            os.chdir(working_directory)
        fmu = self.fmu
        try:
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
        except Exception as exc:
            self.free()
            raise ConfigError(f"FMU {archive.name}: fails to initialise: {exc}") from None
        self.nx = description.numberOfContinuousStates
        self.nz = description.numberOfEventIndicators
        # a plant nobody closes (a run's node dropped) frees its instance when collected; not at exit
        self._release = weakref.finalize(self, _release, fmu)
        self._release.atexit = False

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
        """Model exchange: update the discrete states until stable; whether the continuous states changed."""
        changed = False
        while True:
            update = self.fmu.updateDiscreteStates if self.fmi3 else self.fmu.newDiscreteStates
            needed, terminate, _, values_changed, _, _ = update()
            changed = changed or bool(values_changed)
            if terminate:
                raise PlantDiverged("asked to terminate in its event iteration")
            if not needed:
                return changed

    def save_state(self) -> Any:
        """The FMU's state (``canGetAndSetFMUstate``), for :meth:`restore_state`."""
        return self.fmu.getFMUState() if self.fmi3 else self.fmu.getFMUstate()

    def restore_state(self, state: Any) -> None:
        """Back to a state of :meth:`save_state`."""
        if self.fmi3:
            self.fmu.setFMUState(state)
        else:
            self.fmu.setFMUstate(state)

    def free(self) -> None:
        """Terminate and free the instance (once), ignoring an FMU that already failed."""
        release = getattr(self, "_release", None)
        if release is not None:
            release()
        else:  # failed before it was initialised
            _release(self.fmu)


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
