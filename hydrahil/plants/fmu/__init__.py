"""An FMU (FMI 2.0 or 3.0) as the emulated drive, through FMPy.

:mod:`~hydrahil.plants.fmu.archive` opens and checks the file, :mod:`~hydrahil.plants.fmu.units`
converts its units, :mod:`~hydrahil.plants.fmu.variables` checks the binding's ``[fmu]`` table
against its variables, :mod:`~hydrahil.plants.fmu.instance` instantiates and initialises it,
:mod:`~hydrahil.plants.fmu.solvers` steps a model-exchange FMU, and
:class:`~hydrahil.plants.fmu.plant.FmuPlant` is the :class:`~hydrahil.plants.base.Plant` the
plant engine runs. FMPy is the optional extra ``fmu``: imported when an FMU is opened.
"""
from hydrahil.plants.fmu.plant import SOLVERS, FmuPlant, FmuPlantMaker, fmu_plant_maker

__all__ = ["SOLVERS", "FmuPlant", "FmuPlantMaker", "fmu_plant_maker"]
