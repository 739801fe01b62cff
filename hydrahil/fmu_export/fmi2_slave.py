"""The FMI 2.0 co-simulation slave (pythonfmu) of an exported plant.

The FMU's script defines the slave class (a direct subclass of ``Fmi2Slave``: pythonfmu
0.7 cannot instantiate a second time, in one process, a slave whose script imports
another subclass) and hands its work to :func:`attach`, :func:`do_step`,
:func:`get_state` and :func:`set_state`; its variables are those of the interface in the
FMU's resources.
"""
from __future__ import annotations

from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

from hydrahil import __version__
from hydrahil.errors import HydrahilError
from hydrahil.fmu_export.exported_plant import ExportedPlant
from hydrahil.fmu_export.interface import PlantInterface

_INITIAL = {"parameter": Fmi2Initial.exact, "output": Fmi2Initial.calculated}


def attach(slave: Fmi2Slave) -> ExportedPlant:
    """The plant of ``slave``'s resources, its variables registered with ``slave``."""
    interface = PlantInterface.read(slave.resources)
    exported = ExportedPlant(interface)
    slave.description = f"hydrahil's {interface.model} plant"
    slave.version = __version__
    slave.default_experiment = DefaultExperiment(start_time=0.0, step_size=interface.tick_s)
    for variable in interface.variables:
        slave.register_variable(Real(
            variable.name, causality=Fmi2Causality[variable.causality],
            variability=Fmi2Variability[variable.variability], initial=_INITIAL.get(variable.causality),
            description=variable.description or None, getter=exported.getter(variable),
            setter=None if variable.causality == "output" else exported.setter(variable)))
    return exported


def do_step(slave: Fmi2Slave, exported: ExportedPlant, current_time: float, step_size: float) -> bool:
    """One step of ``exported``; a plant error is logged and refused: ``fmi2Discard``, the
    strongest answer pythonfmu 0.7 gives short of ``fmi2Fatal`` (an exception)."""
    try:
        exported.step(step_size)
    except HydrahilError as exc:
        slave.log(str(exc), Fmi2Status.error)
        return False
    return True


def get_state(slave: Fmi2Slave, exported: ExportedPlant) -> object:
    """``fmi2GetFMUstate``: the plant and the values now."""
    return exported.snapshot()


def set_state(slave: Fmi2Slave, exported: ExportedPlant, state: object) -> None:
    """``fmi2SetFMUstate``: back to a :func:`get_state`."""
    exported.restore(state)
