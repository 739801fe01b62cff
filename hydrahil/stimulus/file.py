"""Stimulus files: plant inputs, parameters, the reference and faults over a run (TOML).

::

    [[input]]                    # load_force [N], supply_pressure [Pa]
    name = "load_force"
    ramp = { start_s = 0.5, end_s = 1.5, from = 0.0, to = 2000.0 }

    [[param]]                    # any parameter of the plant [SI]
    name = "Ps"
    step = { at_s = 1.0, value = 12e6 }

    [[param]]
    name = "F0"
    table = [[0.0, 0.0], [1.0, 500.0], [2.0, 0.0]]
    interpolate = "hold"         # or "linear" (default)

    [[input]]
    name = "supply_pressure"
    csv = { file = "duty.csv", time = "t_s", column = "ps_pa" }
    # or: recording = { file = "machine.asc", dbc = "machine.dbc", signal = "Msg.Signal" }
    offset_s = 0.5               # recorded signals: shift on the run's axis [s]
    scale = 1e5                  # and scale to SI (here bar to Pa)

    [reference]                  # the controller's reference [m], same shapes
    table = [[0.0, 0.0], [0.5, 0.05]]

    [[fault]]                    # as in a scenario file
    kind = "drop"
    start_s = 1.0
    duration_s = 0.05

Every entry takes exactly one of ``step``, ``ramp``, ``table``, ``csv``, ``recording``.
Times are seconds from the start of the run (the reference's: from the controller's
first valid sensor set); file paths are relative to the stimulus file.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from hydrahil.controllers.reference_base import Reference
from hydrahil.errors import ConfigError
from hydrahil.faults.scenario import faults_from_document
from hydrahil.faults.spec import FaultSpec
from hydrahil.stimulus import recorded
from hydrahil.stimulus.shapes import Shape, ramp, step, table
from hydrahil.stimulus.stage import StimulusStage, Target

if TYPE_CHECKING:
    from hydrahil.nodes.plant_node import PlantNode

#: Largest stimulus file read [bytes].
STIMULUS_SIZE_LIMIT = 1024 * 1024
SHAPES = ("step", "ramp", "table", "csv", "recording")
_TOP = ("input", "param", "reference", "fault")
_SHAPE_KEYS = {"step": ("at_s", "value"), "ramp": ("start_s", "end_s", "from", "to"),
               "csv": ("file", "time", "column"), "recording": ("file", "dbc", "signal")}


class StimulusReference(Reference):
    """The controller's reference [m] from a shape: 0 before the shape begins."""

    def __init__(self, shape: Shape):
        super().__init__(f"stimulus {shape.text}")
        self.shape = shape

    def __call__(self, t):
        if isinstance(t, (int, float)):
            value = self.shape(float(t))
            return 0.0 if value is None else value
        import numpy as np
        return np.array([self(float(x)) for x in np.asarray(t, dtype=float).ravel()]).reshape(np.shape(t))

    def breaks(self, t_end: float) -> list[float]:
        times = self.shape.times if not self.shape.linear else self.shape.times[:1]
        return [t for t in times if 0.0 < t < t_end]


@dataclass(frozen=True)
class Stimulus:
    """A checked stimulus file: targets on the plant, the reference, faults."""

    path: Path
    targets: tuple[Target, ...] = ()
    reference: StimulusReference | None = None
    faults: tuple[FaultSpec, ...] = field(default=())

    def stage(self, node: PlantNode) -> StimulusStage:
        """A :class:`~hydrahil.stimulus.stage.StimulusStage` of the targets on plant ``node``, attached."""
        stage = StimulusStage(node, self.targets)
        node.stages.append(stage)
        return stage


def load_stimulus(path: str | Path) -> Stimulus:
    """The checked stimulus file at ``path``; any fault in it is one :class:`ConfigError` naming the key."""
    path = Path(path)
    where = path.name
    if not path.is_file():
        raise ConfigError(f"stimulus file not found: {path}")
    if path.stat().st_size > STIMULUS_SIZE_LIMIT:
        raise ConfigError(f"{where}: larger than {STIMULUS_SIZE_LIMIT // 1024} KiB")
    try:
        document = tomllib.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError(f"{where}: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: {str(exc).splitlines()[0]}") from None
    unknown = sorted(set(document) - set(_TOP))
    if unknown:
        raise ConfigError(f"{where}: unknown top-level key(s) {', '.join(map(repr, unknown))}; expected: {', '.join(_TOP)}")
    targets = []
    for family in ("input", "param"):
        entries = document.get(family, [])
        if not isinstance(entries, list):
            raise ConfigError(f"{where}: {family!r} must be a list of tables ([[{family}]])")
        for number, entry in enumerate(entries, start=1):
            here = f"{where}: {family} {number}"
            if not isinstance(entry, dict):
                raise ConfigError(f"{here}: expected a table, got {type(entry).__name__}")
            name = entry.get("name")
            if not isinstance(name, str) or not name:
                raise ConfigError(f"{here}: name required (a string)")
            here = f"{here} ({name})"
            targets.append(Target(f"{family}.{name}", shape_of(entry, here, path.parent, ("name",)), here))
    reference = None
    if "reference" in document:
        entry = document["reference"]
        if not isinstance(entry, dict):
            raise ConfigError(f"{where}: 'reference' must be a table ([reference])")
        reference = StimulusReference(shape_of(entry, f"{where}: reference", path.parent))
    faults = faults_from_document({"fault": document.get("fault", [])}, where)
    return Stimulus(path, tuple(targets), reference, tuple(faults))


def shape_of(entry: dict, where: str, folder: Path, other_keys: tuple[str, ...] = ()) -> Shape:
    """The one shape of a stimulus entry (its other keys: ``other_keys``, ``interpolate``, ``offset_s``, ``scale``)."""
    given = [key for key in SHAPES if key in entry]
    if len(given) != 1:
        raise ConfigError(f"{where}: give exactly one of {', '.join(SHAPES)}"
                          + (f", got {', '.join(given)}" if given else ""))
    kind = given[0]
    allowed = {kind, *other_keys, "interpolate", "offset_s", "scale"}
    unknown = sorted(set(entry) - allowed)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(map(repr, unknown))}; "
                          f"allowed: {', '.join(sorted(allowed))}")
    interpolate = entry.get("interpolate", "linear")
    if interpolate not in ("linear", "hold"):
        raise ConfigError(f"{where}: interpolate must be 'linear' or 'hold', got {interpolate!r}")
    offset = _number(entry.get("offset_s", 0.0), f"{where}: offset_s")
    scale = _number(entry.get("scale", 1.0), f"{where}: scale")
    body = entry[kind]
    here = f"{where}: {kind}"
    if kind == "table":
        if not isinstance(body, list) or not all(isinstance(p, list) and len(p) == 2 for p in body):
            raise ConfigError(f"{here}: expected a list of [time_s, value] pairs")
        times = [_number(p[0], f"{here} point {k + 1} time") for k, p in enumerate(body)]
        values = [_number(p[1], f"{here} point {k + 1} value") for k, p in enumerate(body)]
        return _points(times, values, interpolate == "linear", offset, scale, here, f"table of {len(body)} points")
    if not isinstance(body, dict):
        raise ConfigError(f"{here}: expected a table with {', '.join(_SHAPE_KEYS[kind])}")
    keys = _SHAPE_KEYS[kind]
    missing = [key for key in keys if key not in body]
    extra = sorted(set(body) - set(keys))
    if missing or extra:
        raise ConfigError(f"{here}: " + "; ".join(
            ([f"{', '.join(missing)} required"] if missing else [])
            + ([f"unknown key(s) {', '.join(map(repr, extra))}"] if extra else [])))
    if kind == "step":
        at = _number(body["at_s"], f"{here}.at_s")
        if at < 0:
            raise ConfigError(f"{here}.at_s must be >= 0 s, got {at:g}")
        return step(at, _number(body["value"], f"{here}.value"))
    if kind == "ramp":
        start, end = _number(body["start_s"], f"{here}.start_s"), _number(body["end_s"], f"{here}.end_s")
        if not 0 <= start < end:
            raise ConfigError(f"{here}: needs 0 <= start_s < end_s, got {start:g} and {end:g}")
        return ramp(start, end, _number(body["from"], f"{here}.from"), _number(body["to"], f"{here}.to"))
    for key in keys:
        if not isinstance(body[key], str) or not body[key]:
            raise ConfigError(f"{here}.{key} must be a string")
    file = folder / body["file"]
    if kind == "csv":
        times, values = recorded.csv_signal(file, body["time"], body["column"], here)
        text = f"{body['column']} of {file.name}"
    else:
        times, values = recorded.recording_signal(file, folder / body["dbc"], body["signal"], here)
        text = f"{body['signal']} of {file.name}"
    return _points(times, values, interpolate == "linear", offset, scale, here, text)


def _points(times: list[float], values: list[float], linear: bool, offset: float, scale: float, where: str,
            text: str) -> Shape:
    return table([t + offset for t in times], [v * scale for v in values], linear, text, where)


def _number(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{where} must be a finite number, got {value!r}")
    return float(value)
