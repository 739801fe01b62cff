"""A plant's FMU interface: its variables, units and where each value comes from.

Written by :func:`hydrahil.fmu_export.describe.interface_of` at export time and read
back inside the FMU from ``resources/plant_interface.json``; it imports nothing of
hydrahil, so the FMU needs no CAN matrix to run.
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

#: File of the interface in the FMU's ``resources`` folder.
INTERFACE_FILE = "plant_interface.json"


@dataclass(frozen=True)
class Variable:
    """One FMU variable.

    Attributes
    ----------
    name : str
        FMU variable name.
    causality : {"parameter", "input", "output", "independent"}
    variability : {"fixed", "tunable", "continuous"}
    unit : str
        SI unit (``"1"``: dimensionless).
    kind : {"parameter", "x0", "command", "sensor", "state", "time"}
        Where the value lives: a field of the parameter set, the initial position, a
        command signal of the plant, a sensor signal, an entry of the plant's state.
    key : str
        The field, signal or state name.
    scale : float
        Command: SI value times ``scale`` is the plant's signal [DBC unit]; sensor: the
        plant's signal times ``scale`` is the SI value; 1 otherwise.
    display_unit : str or None
        The unit hydrahil's CAN matrix gives the signal, when it is not the SI one.
    start : float or None
        Start value (parameters and inputs).
    description : str
    """

    name: str
    causality: str
    variability: str
    unit: str
    kind: str
    key: str
    scale: float = 1.0
    display_unit: str | None = None
    start: float | None = None
    description: str = ""

    @property
    def display_factor(self) -> float:
        """Display value per SI value (FMI's ``DisplayUnit`` ``factor``)."""
        return 1.0 / self.scale if self.kind == "sensor" else self.scale


@dataclass(frozen=True)
class PlantInterface:
    """A drive's plant seen as an FMU.

    Attributes
    ----------
    model : str
        ``--model`` name.
    plant, params : str
        ``module:Class`` of the plant and of its parameter set.
    tick_s : float
        The plant node's tick [s]: the FMU's default communication step.
    variables : tuple of Variable
    """

    model: str
    plant: str
    params: str
    tick_s: float
    variables: tuple[Variable, ...] = field(default_factory=tuple)

    def of_kind(self, *kinds: str) -> tuple[Variable, ...]:
        """The variables of the given kinds, in interface order."""
        return tuple(v for v in self.variables if v.kind in kinds)

    def to_json(self) -> str:
        """The interface as JSON text."""
        return json.dumps(asdict(self), indent=1)

    @classmethod
    def from_json(cls, text: str) -> PlantInterface:
        """An interface from :meth:`to_json` text."""
        data = json.loads(text)
        data["variables"] = tuple(Variable(**v) for v in data["variables"])
        return cls(**data)

    @classmethod
    def read(cls, resources: str | Path) -> PlantInterface:
        """The interface in an FMU's ``resources`` folder."""
        return cls.from_json((Path(resources) / INTERFACE_FILE).read_text(encoding="utf-8"))
