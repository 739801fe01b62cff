"""An FMU as the :class:`~hydrahil.plants.base.Plant` the plant engine steps.

One :meth:`~FmuPlant.advance` is one co-simulation ``doStep`` over the tick (or the
model-exchange integrator's substeps) with the command held since the last tick; the
outputs are read after it and the node samples, quantises and sends them as it does a
native plant's. Each step's wall time is kept (:attr:`FmuPlant.step_durations`) and a step
longer than the interval it integrated counts as an overrun. A failing FMI call or an
output that is not finite raises :class:`~hydrahil.errors.PlantDiverged`: the engine
freezes the plant in its fail-safe (command inputs at zero) and the summary says why.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, Protocol

from hydrahil.errors import ConfigError, PlantDiverged
from hydrahil.matrix.binding import FmuTable
from hydrahil.matrix.contract import SignalContract
from hydrahil.plants.base import Plant
from hydrahil.plants.fmu.archive import FmuArchive, open_fmu
from hydrahil.plants.fmu.exchange import TickExchange
from hydrahil.plants.fmu.instance import FmuInstance
from hydrahil.plants.fmu.solvers import DEFAULT_MAX_STEP, CvodeStepper, Rk4Stepper
from hydrahil.plants.fmu.start import SavedStart
from hydrahil.plants.fmu.variables import FmuVariables, bind_variables

#: ``--fmu-solver`` choices: a model-exchange FMU's integrator (a co-simulation FMU steps itself).
SOLVERS = ("rk4", "cvode")


class DurationSink(Protocol):
    """Where step wall times go [s]: a list, or a histogram of constant memory."""

    def append(self, duration_s: float) -> None: ...


class FmuPlant(Plant):
    """An FMU stepped once per plant tick.

    Parameters
    ----------
    archive : FmuArchive
        The opened FMU (:func:`~hydrahil.plants.fmu.archive.open_fmu`).
    variables : FmuVariables
        The binding's inputs and outputs, checked (:func:`~hydrahil.plants.fmu.variables.bind_variables`).
    solver : {"rk4", "cvode"}
        Integrator of a model-exchange FMU.
    max_step : float
        Largest substep of a model-exchange FMU [s].
    step_durations : list-like, optional
        Receives each step's wall time [s] (default: a list).
    start : SavedStart, optional
        Start from its saved initialised state (a sweep's) instead of initialising the FMU.

    Attributes
    ----------
    state : list of float
        The FMU's outputs after the last step [FMU units], named :attr:`state_names`.
    overruns : int
        Steps whose wall time exceeded the interval they integrated.
    start_s : float
        Wall time to instantiate and initialise the FMU, or to restore its saved start [s].
    """

    def __init__(self, archive: FmuArchive, variables: FmuVariables, solver: str = "rk4",
                 max_step: float = DEFAULT_MAX_STEP, step_durations: DurationSink | None = None,
                 start: SavedStart | None = None):
        super().__init__()
        if solver not in SOLVERS:
            raise ConfigError(f"FMU solver must be one of {', '.join(SOLVERS)}, got {solver!r}")
        self.name = f"FMU {archive.name}"
        self.archive = archive
        self.variables = variables
        settings = [(v.value_reference, value) for v, value in variables.settings]
        if start is None:
            started = time.perf_counter()
            instance = self.instance = FmuInstance(archive, settings)
            self.start_s = time.perf_counter() - started
            self._release: Callable[[bool], None] = lambda _reusable: instance.free()
        else:
            self.instance, self._release, self.start_s = start.acquire(archive, settings)
        self.interface = archive.interface
        self.stepper: Rk4Stepper | CvodeStepper | None = None
        if not self.instance.co_simulation:
            self.stepper = (Rk4Stepper if solver == "rk4" else CvodeStepper)(self.instance, max_step)
        self.solver = solver if self.stepper is not None else "doStep"
        from fmpy.fmi1 import FMICallException  # what FMPy's methods raise (the model-exchange steppers call them)
        self._call_errors = (FMICallException, PlantDiverged)
        # Trace columns: the FMU's variable names, as "fmu.NAME" where one is also a sensor's
        # name (an exported plant's outputs are named as the DBC signals they feed).
        sensors = {v.role for v in variables.outputs}
        self.state_names = tuple(_column(v.name, sensors) for v in variables.outputs)
        self.state_units = tuple(v.unit for v in variables.outputs)
        self.held_command_names = tuple(_column(v.name, sensors | set(self.state_names)) for v in variables.commands)
        self.held_command_units = tuple(v.unit for v in variables.commands)
        self._command_refs = [v.value_reference for v in variables.commands]
        self.exchange = TickExchange(self.instance, self._command_refs, [v.value_reference for v in variables.outputs])
        self._step = self.exchange.do_step if self.stepper is None else self.stepper.advance
        self._sensor_scales = [(v.role, v.factor) for v in variables.outputs]
        self.held_commands = [0.0] * len(variables.commands)
        self._input_step = False
        self.step_durations: DurationSink = [] if step_durations is None else step_durations
        self.overruns = 0
        self.failed = False
        self.state = self.exchange.outputs()

    def apply_command(self, signals: dict[str, float]) -> None:
        """Hold the command signals [model units] as the FMU's inputs; a non-finite one as zero."""
        values = []
        for variable in self.variables.commands:
            value = signals[variable.role] * variable.factor
            values.append(value if math.isfinite(value) else 0.0)
        self._hold(values)

    def _hold(self, values: list[float]) -> None:
        stepped = values != self.held_commands
        self.held_commands = values
        if not self.failed:
            self.exchange.set_commands(values)
            self._input_step = self._input_step or (stepped and self.stepper is not None and self.instance.nz > 0)

    def fail_safe(self) -> None:
        """Every command input at zero (valve closed, motor stopped); nothing more once the FMU failed."""
        try:
            self._hold([0.0] * len(self._command_refs))
        except PlantDiverged:
            self.failed = True

    def sensors(self) -> dict[str, float]:
        """The bound outputs after the last step [model units]."""
        return {role: value * factor for (role, factor), value in zip(self._sensor_scales, self.state, strict=True)}

    def _advance(self, dt: float) -> None:
        if self.failed:
            return
        clock = time.perf_counter
        started = clock()
        try:
            if self._input_step:   # the held inputs stepped: an FMU with event indicators meets it as an event
                assert self.stepper is not None
                self._input_step = False
                self.stepper.input_step()
            self._step(self.t, dt)
            self.state = self.exchange.outputs()
        except self._call_errors as exc:
            self.failed = True
            raise PlantDiverged(str(exc)) from None
        finally:
            spent = clock() - started
            self.step_durations.append(spent)
            if spent > dt > 0.0:
                self.overruns += 1
        if not all(map(math.isfinite, self.state)):
            self.failed = True

    def save_state(self) -> Any:
        """The FMU's state now, for :meth:`restore_state`; a :class:`ConfigError` when it cannot save one."""
        if not self.instance.can_save_state:
            raise ConfigError(f"{self.name}: the FMU cannot get and set its state (canGetAndSetFMUstate)")
        return (self.t, list(self.state), list(self.held_commands), self.instance.save_state())

    def restore_state(self, saved: Any) -> None:
        """Back to a state of :meth:`save_state` (time, outputs, held command, the FMU's state)."""
        self.t, state, held, fmu_state = saved
        self.instance.restore_state(fmu_state)
        self.state, self.failed = list(state), False
        self._hold(list(held))

    def close(self) -> None:
        """Terminate and free the FMU instance (back to its saved start's for the next run, unless it failed)."""
        self._release(not self.failed)


class FmuPlantMaker:
    """Makes fresh :class:`FmuPlant` instances of one FMU and binding, checked once.

    Pickles as its inputs only: a worker process (a sweep's) opens, checks and
    instantiates its own copy of the FMU from the file.
    """

    def __init__(self, path: str | Path, table: FmuTable, contract: Iterable[SignalContract], bound: Iterable[str],
                 overrides: dict[str, float], solver: str = "rk4", interface: str | None = None,
                 start: SavedStart | None = None):
        if solver not in SOLVERS:
            raise ConfigError(f"FMU solver must be one of {', '.join(SOLVERS)}, got {solver!r}")
        self.inputs = (Path(path), table, tuple(contract), tuple(bound), dict(overrides), solver, interface, start)
        self._open()

    def _open(self) -> None:
        path, table, contract, bound, overrides, _, interface, _ = self.inputs
        self.archive: FmuArchive = open_fmu(path, interface or table.interface)
        self.variables: FmuVariables = bind_variables(table, self.archive.description, contract, bound, overrides,
                                                      f"FMU {self.archive.name} through [fmu]")
        self.max_step = table.max_step or DEFAULT_MAX_STEP

    @property
    def warnings(self) -> tuple[str, ...]:
        """FMPy's validation problems and the bound variables without a unit, one line each."""
        return (*self.archive.warnings, *self.variables.warnings)

    def __call__(self, step_durations: DurationSink | None = None) -> FmuPlant:
        """A fresh plant, instantiated and initialised; ``step_durations`` as :class:`FmuPlant` takes it."""
        return FmuPlant(self.archive, self.variables, self.inputs[5], self.max_step, step_durations, self.inputs[7])

    def __getstate__(self) -> dict:
        return {"inputs": self.inputs}

    def __setstate__(self, state: dict) -> None:
        self.inputs = state["inputs"]
        self._open()


def fmu_plant_maker(path: str | Path, table: FmuTable, contract: Iterable[SignalContract], bound: Iterable[str],
                    overrides: dict[str, float], solver: str = "rk4",
                    warn: Callable[[str], None] | None = None, interface: str | None = None,
                    start: SavedStart | None = None) -> FmuPlantMaker:
    """Check the FMU at ``path`` against ``table`` now, instantiating and initialising it once
    (or restoring ``start``'s saved state); the :class:`FmuPlantMaker` of fresh plants.

    ``contract`` are the model's signals, ``bound`` those the binding puts on the bus,
    ``overrides`` the ``--param`` values, ``warn(line)`` receives its warnings once,
    ``interface`` overrides the table's, ``start`` is where the plants start (None: each
    initialises its FMU).
    """
    maker = FmuPlantMaker(path, table, contract, bound, overrides, solver, interface, start)
    if warn is not None:
        for line in maker.warnings:
            warn(line)
    maker().close()
    return maker


def _column(name: str, taken: set[str]) -> str:
    """The trace column of FMU variable ``name``: itself, or ``fmu.NAME`` where ``taken`` has it."""
    return f"fmu.{name}" if name in taken else name
