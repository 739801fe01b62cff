"""The FMI 3.0 co-simulation slave (pythonfmu3) of an exported plant.

The FMU's script defines the slave class (a direct subclass of ``Fmi3Slave``) and hands
its work to :func:`attach`, :func:`do_step`, :func:`get_state` and :func:`set_state`;
its variables are those of the interface in the FMU's resources, plus the independent
variable ``time`` [s].
"""
from __future__ import annotations

from pythonfmu3 import (
    DefaultExperiment,
    Float64,
    Fmi3Causality,
    Fmi3Initial,
    Fmi3Slave,
    Fmi3Status,
    Fmi3StepResult,
    Fmi3Variability,
)

from hydrahil import __version__
from hydrahil.errors import HydrahilError
from hydrahil.fmu_export.exported_plant import ExportedPlant
from hydrahil.fmu_export.interface import PlantInterface

_INITIAL = {"parameter": Fmi3Initial.exact, "output": Fmi3Initial.calculated}


def attach(slave: Fmi3Slave) -> ExportedPlant:
    """The plant of ``slave``'s resources, its variables registered with ``slave``."""
    interface = PlantInterface.read(slave.resources)
    exported = ExportedPlant(interface)
    slave.description = f"hydrahil's {interface.model} plant"
    slave.version = __version__
    slave.default_experiment = DefaultExperiment(start_time=0.0, step_size=interface.tick_s)
    slave.time = 0.0
    slave.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                    variability=Fmi3Variability.continuous, getter=lambda: slave.time))
    for variable in interface.variables:
        slave.register_variable(Float64(
            variable.name, causality=Fmi3Causality[variable.causality],
            variability=Fmi3Variability[variable.variability], initial=_INITIAL.get(variable.causality),
            description=variable.description or None, getter=exported.getter(variable),
            setter=None if variable.causality == "output" else exported.setter(variable)))
    return exported


def do_step(slave: Fmi3Slave, exported: ExportedPlant, current_time: float, step_size: float) -> Fmi3StepResult:
    """One step of ``exported``; a plant error is logged and returned as ``fmi3Error``."""
    try:
        exported.step(step_size)
    except HydrahilError as exc:
        slave.log(str(exc), Fmi3Status.error)
        return Fmi3StepResult(status=Fmi3Status.error)
    slave.time = current_time + step_size
    return Fmi3StepResult()


def get_state(slave: Fmi3Slave, exported: ExportedPlant) -> object:
    """``fmi3GetFMUState``: the plant, the values and the time now."""
    return exported.snapshot(), slave.time


def set_state(slave: Fmi3Slave, exported: ExportedPlant, state: tuple[object, float]) -> None:
    """``fmi3SetFMUState``: back to a :func:`get_state`."""
    exported.restore(state[0])
    slave.time = state[1]
