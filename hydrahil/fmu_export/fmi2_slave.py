"""The FMI 2.0 co-simulation slave (pythonfmu) of an exported plant.

The FMU's script subclasses :class:`PlantSlave2`; its variables are those of the
interface in the FMU's resources.
"""
from __future__ import annotations

from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

from hydrahil.errors import HydrahilError
from hydrahil.fmu_export.exported_plant import ExportedPlant
from hydrahil.fmu_export.interface import PlantInterface

_INITIAL = {"parameter": Fmi2Initial.exact, "output": Fmi2Initial.calculated}


class PlantSlave2(Fmi2Slave):
    """A hydrahil plant behind pythonfmu's FMI 2.0 co-simulation interface."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        interface = PlantInterface.read(self.resources)
        self.exported = ExportedPlant(interface)
        self.description = f"hydrahil's {interface.model} plant"
        self.default_experiment = DefaultExperiment(start_time=0.0, step_size=interface.tick_s)
        for variable in interface.variables:
            self.register_variable(Real(
                variable.name, causality=Fmi2Causality[variable.causality],
                variability=Fmi2Variability[variable.variability], initial=_INITIAL.get(variable.causality),
                description=variable.description or None, getter=self.exported.getter(variable),
                setter=None if variable.causality == "output" else self.exported.setter(variable)))

    def exit_initialization_mode(self):
        self.exported.build()

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            self.exported.step(step_size)
        except HydrahilError as exc:
            self.log(str(exc), Fmi2Status.error)
            return False
        return True
