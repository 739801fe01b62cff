"""The stimulus on a plant node: its targets set at the node's tick boundaries.

Attached to ``node.stages`` before the run, :class:`StimulusStage` evaluates every
target's shape at the start of each tick (time from the node's start [s]) and sets the
plant parameter when its value changed. Lockstep runs are deterministic: the same ticks
see the same values.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

from hydrahil.bus.node import Send
from hydrahil.errors import ConfigError
from hydrahil.stimulus.shapes import Shape

if TYPE_CHECKING:
    from hydrahil.nodes.plant_node import PlantNode

#: Plant parameter an input names, per model (the first one the plant's parameters have).
INPUT_PARAMETERS = {"load_force": ("F0", "FL"), "supply_pressure": ("Ps",)}
#: Changes of one target listed in the summary (the count says how many there were).
LISTED_CHANGES = 20


@dataclass(frozen=True)
class Target:
    """One scheduled target: ``param.NAME`` or ``input.NAME``, its shape, and where the file set it."""

    name: str
    shape: Shape
    where: str


def parameter_of(params: object, target: str, where: str) -> str:
    """The plant parameter that ``target`` (``param.NAME`` or ``input.NAME``) sets on ``params``."""
    family, _, name = target.partition(".")
    have = [f.name for f in fields(params)]  # type: ignore[arg-type]
    if family == "param":
        if name not in have:
            raise ConfigError(f"{where}: the plant has no parameter {name!r}; it has {', '.join(have)}")
        return name
    for candidate in INPUT_PARAMETERS.get(name, ()):
        if candidate in have:
            return candidate
    raise ConfigError(f"{where}: this plant takes no input {name!r}; inputs: "
                      + ", ".join(i for i, c in INPUT_PARAMETERS.items() if set(c) & set(have)))


class StimulusStage:
    """Sets the plant parameters of ``targets`` on ``node`` at its ticks.

    Parameters
    ----------
    node : PlantNode
    targets : list of Target
        Checked against the node's plant here (names, and the values' extremes).

    Attributes
    ----------
    applied : dict
        Per target: its ``parameter``, ``shape``, ``changes`` (count), ``first`` and ``last``
        change as [time s, value SI] and, for shapes that hold their values, ``at``: the
        first :data:`LISTED_CHANGES` changes.
    """

    def __init__(self, node: PlantNode, targets: Iterable[Target]) -> None:
        self.node = node
        plant: Any = node.plant   # every drive's plant has its parameters in ``params``
        params = plant.params
        self.targets = []
        self.applied: dict[str, dict] = {}
        for target in targets:
            name = parameter_of(params, target.name, target.where)
            for value in target.shape.extremes:
                try:
                    params.with_overrides(**{name: value})
                except ConfigError as exc:
                    raise ConfigError(f"{target.where}: {exc}") from None
            self.targets.append((target, name))
            self.applied[target.name] = {"parameter": name, "shape": target.shape.text, "changes": 0,
                                         "first": None, "last": None, **({} if target.shape.linear else {"at": []})}
        self._last: dict[str, float] = {}

    def wrap_send(self, send: Send) -> Send:
        return send

    def filter_sensors(self, signals, now):
        return signals

    def before_tick(self, node: PlantNode, now: float) -> None:
        """Set every target whose value at this tick differs from the last one set."""
        t = now - node.t0
        changes = {}
        for target, name in self.targets:
            value = target.shape(t)
            if value is None or self._last.get(target.name) == value:
                continue
            self._last[target.name] = value
            changes[name] = value
            self._note(target.name, t, value)
        if changes:
            plant: Any = node.plant
            plant.params = plant.params.with_overrides(**changes)

    def _note(self, target: str, t: float, value: float) -> None:
        entry = self.applied[target]
        entry["changes"] += 1
        entry["last"] = [round(t, 9), value]
        entry["first"] = entry["first"] or entry["last"]
        if "at" in entry and len(entry["at"]) < LISTED_CHANGES:
            entry["at"].append(entry["last"])


def stimulus_summary(node: object) -> dict:
    """``{"stimulus": ...}``: what the stimulus stage of ``node`` applied when (empty without one)."""
    for stage in getattr(node, "stages", ()):
        if isinstance(stage, StimulusStage):
            return {"stimulus": stage.applied}
    return {}
