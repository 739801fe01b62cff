"""The plant inside an exported FMU: hydrahil's own plant class, stepped by ``doStep``.

One step holds the command inputs (converted to the plant's CAN units and admitted by
its :meth:`~hydrahil.plants.base.Plant.apply_command`, clipping as on the bus) and calls
the plant's :meth:`~hydrahil.plants.base.Plant.advance` over the step, exactly as the
plant node does on a tick. A parameter or a load or supply input whose value changed
since the last step replaces the plant's parameter set (``with_overrides``) before it.
"""
from __future__ import annotations

import copy
import importlib
from collections.abc import Callable
from typing import Any

from hydrahil.fmu_export.interface import PlantInterface, Variable

#: The package this module runs in: ``hydrahil``, or an FMU's copy of it.
PACKAGE = __name__.partition(".")[0]


def load_class(path: str) -> Any:
    """The class at ``path`` (``"hydrahil.module:Name"``), from :data:`PACKAGE`."""
    module, _, name = path.partition(":")
    root, dot, rest = module.partition(".")
    return getattr(importlib.import_module((PACKAGE if root == "hydrahil" else root) + dot + rest), name)


class ExportedPlant:
    """The values of an FMU's variables and the plant they drive.

    Parameters
    ----------
    interface : PlantInterface
    """

    def __init__(self, interface: PlantInterface):
        self.interface = interface
        #: Parameter and input values [SI] by FMU name, start values first.
        self.values: dict[str, float] = {v.name: float(v.start) for v in interface.variables
                                         if v.start is not None}
        self._parameters = interface.of_kind("parameter")
        self._commands = interface.of_kind("command")
        self.plant: Any = None
        #: Names of the parameters and inputs set since the last step or build.
        self._set: set[str] = set()
        self._sensors: dict[str, float] = {}
        self.build()

    def build(self) -> None:
        """A new plant from the present parameter values and ``x0``, at rest."""
        params = load_class(self.interface.params)().with_overrides(
            **{v.key: self.values[v.name] for v in self._parameters})
        self.plant = load_class(self.interface.plant)(params, x0=self.values["x0"])
        self._set.clear()
        self._sensors = self.plant.sensors()

    def step(self, dt: float) -> None:
        """Hold the inputs and advance the plant ``dt`` [s] (raises the plant's errors)."""
        plant = self.plant
        if self._set:
            changed = {v.key: self.values[v.name] for v in self._parameters
                       if v.name in self._set and getattr(plant.params, v.key) != self.values[v.name]}
            self._set.clear()
            if changed:
                plant.params = plant.params.with_overrides(**changed)
        plant.apply_command({v.key: self.values[v.name] * v.scale for v in self._commands})
        plant.advance(dt)
        self._sensors = plant.sensors()

    def snapshot(self) -> object:
        """The plant and the variable values now (a deep copy), for :meth:`restore`."""
        return copy.deepcopy((self.plant, self.values, self._sensors))

    def restore(self, snapshot: object) -> None:
        """Back to a :meth:`snapshot` (which stays as it is, to restore again)."""
        self.plant, self.values, self._sensors = copy.deepcopy(snapshot)  # type: ignore[misc]
        self._set.clear()

    def getter(self, variable: Variable) -> Callable[[], float]:
        """A function returning the value of ``variable`` [SI]."""
        if variable.kind == "sensor":
            return lambda: self._sensors[variable.key] * variable.scale
        if variable.kind == "state":
            index = int(variable.key)
            return lambda: float(self.plant.state[index])
        return lambda: self.values[variable.name]

    def setter(self, variable: Variable) -> Callable[[float], None]:
        """A function setting parameter or input ``variable`` [SI]; it acts from the next step."""
        def set_value(value: float) -> None:
            self.values[variable.name] = float(value)
            self._set.add(variable.name)
        return set_value
