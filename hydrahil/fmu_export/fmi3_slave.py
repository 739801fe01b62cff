"""The FMI 3.0 co-simulation slave (pythonfmu3) of an exported plant.

The FMU's script subclasses :class:`PlantSlave3`; its variables are those of the
interface in the FMU's resources, plus the independent variable ``time`` [s].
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

from hydrahil.errors import HydrahilError
from hydrahil.fmu_export.exported_plant import ExportedPlant
from hydrahil.fmu_export.interface import PlantInterface

_INITIAL = {"parameter": Fmi3Initial.exact, "output": Fmi3Initial.calculated}


class PlantSlave3(Fmi3Slave):
    """A hydrahil plant behind pythonfmu3's FMI 3.0 co-simulation interface."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        interface = PlantInterface.read(self.resources)
        self.exported = ExportedPlant(interface)
        self.description = f"hydrahil's {interface.model} plant"
        self.default_experiment = DefaultExperiment(start_time=0.0, step_size=interface.tick_s)
        self.time = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous, getter=lambda: self.time))
        for variable in interface.variables:
            self.register_variable(Float64(
                variable.name, causality=Fmi3Causality[variable.causality],
                variability=Fmi3Variability[variable.variability], initial=_INITIAL.get(variable.causality),
                description=variable.description or None, getter=self.exported.getter(variable),
                setter=None if variable.causality == "output" else self.exported.setter(variable)))

    def exit_initialization_mode(self):
        self.exported.build()

    def do_step(self, current_time: float, step_size: float) -> Fmi3StepResult:
        try:
            self.exported.step(step_size)
        except HydrahilError as exc:
            self.log(str(exc), Fmi3Status.error)
            return Fmi3StepResult(status=Fmi3Status.error)
        self.time = current_time + step_size
        return Fmi3StepResult()
