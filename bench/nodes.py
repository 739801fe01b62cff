"""Fresh plant and controller nodes for every run, with the law designed only once."""
from __future__ import annotations

import copy

from hydrahil.nodes.plant_node import PlantNode
from hydrahil.run_spec import RunSpec

MODEL = "valve-cylinder"
REFERENCE = "step:0.1"


class NodeTemplates:
    """Nodes as ``hydrahil plant`` and ``hydrahil controller`` build them, copied per run.

    The controller's law is designed when its template is built (seconds of CPU);
    copies of an unstarted template are equivalent to freshly built nodes.
    """

    def __init__(self, model: str = MODEL, reference: str = REFERENCE):
        self.model = model
        self.reference = reference
        self.spec = RunSpec(model=model, reference=reference, duration_s=None)
        self._plant = None
        self._controller = None

    def plant(self) -> PlantNode:
        """A fresh plant node (CLI defaults: 1 ms cycle, trace recorded)."""
        if self._plant is None:
            self._plant = self.spec.plant_node()
        return copy.deepcopy(self._plant)

    def controller(self):
        """A fresh controller node (the model's default law, event trigger)."""
        if self._controller is None:
            self._controller = self.spec.controller_node()
        return copy.deepcopy(self._controller)

    def pair(self):
        """``(plant, controller)``, both fresh."""
        return self.plant(), self.controller()


def plant_at(period_s: float, model: str = MODEL, record: bool = True, timeout_cycles: int = 3,
             x0: float = 0.0) -> PlantNode:
    """A plant node ticking every ``period_s`` [s] (sensor messages still at their DBC cycle), piston at ``x0`` [m]."""
    spec = RunSpec(model=model, timeout_cycles=timeout_cycles, x0=x0, record=record, duration_s=None)
    return PlantNode(spec.drive, spec.codec, spec.drive.make_plant(params={}, x0=x0),
                     timeout_cycles=timeout_cycles, record=record, period_s=period_s)
