"""Exported FMUs built once per session, and the native runs they are compared with."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from hydrahil.drives import DRIVES, Drive
from hydrahil.fmu_export.builder import export_fmu
from hydrahil.matrix.units import factor_to, to_si

#: Every model of the registry with each FMI version.
CASES = [(model, fmi) for model in DRIVES for fmi in ("3.0", "2.0")]
#: Simulated time of each comparison [s].
DURATION_S = 0.1


class FmuStore:
    """Exported FMUs by model and FMI version, each written on first use."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.built: dict[tuple, Path] = {}

    def get(self, model: str, fmi: str) -> Path:
        key = (model, fmi)
        if key not in self.built:
            path = self.folder / f"{model}-fmi{fmi[0]}.fmu"
            export_fmu(model, path, fmi)
            self.built[key] = path
        return self.built[key]


def held_commands(drive: Drive, ticks: int) -> dict[str, np.ndarray]:
    """A command per tick for every command signal [CAN units]: four levels, one beyond the range (clipped)."""
    levels = (0.3, -0.2, 1.2, -0.05)
    out = {}
    for j, signal in enumerate(c for c in drive.contract if c.sender == "controller"):
        per_level = np.array(levels) * (signal.maximum or 1.0) * (1.0 if j == 0 else -0.7)
        out[signal.name] = per_level[np.arange(ticks) * len(levels) // ticks]
    return out


def held_loads(drive: Drive, ticks: int) -> dict[str, np.ndarray]:
    """Load force and supply pressure per tick [SI] where the model has them: a step each."""
    nominal = drive.make_params()
    out = {}
    for name, changed in (("F0", 150.0), ("FL", 150.0), ("Ps", 0.8 * getattr(nominal, "Ps", 0.0))):
        if hasattr(nominal, name):
            values = np.full(ticks, float(getattr(nominal, name)))
            values[ticks // 2 if name != "Ps" else 3 * ticks // 4:] = changed
            out[name] = values
    return out


def native_run(drive: Drive, tick_s: float, commands: dict[str, np.ndarray], loads: dict[str, np.ndarray],
               params: dict | None = None, x0: float = 0.0) -> dict[str, np.ndarray]:
    """Sensors [SI] and states of the native plant at every tick, the inputs held over each."""
    plant = drive.make_plant(params=params or {}, x0=x0)
    units = {c.name: c.unit for c in drive.contract}
    rows: list[dict[str, float]] = []

    def sample():
        row = {name: value * factor_to(units[name], to_si(units[name])[1]) for name, value in plant.sensors().items()}
        row.update({f"state.{n}": s for n, s in zip(plant.state_names, plant.state, strict=True)})
        rows.append(row)

    sample()
    ticks = len(next(iter(commands.values())))
    for k in range(ticks):
        overrides = {name: float(values[k]) for name, values in loads.items()
                     if getattr(plant.params, name) != values[k]}
        if overrides:
            plant.params = plant.params.with_overrides(**overrides)
        plant.apply_command({name: float(values[k]) for name, values in commands.items()})
        plant.advance(tick_s)
        sample()
    return {name: np.array([row[name] for row in rows]) for name in rows[0]}


def fmu_input(drive: Drive, tick_s: float, commands: dict[str, np.ndarray],
              loads: dict[str, np.ndarray]) -> np.ndarray:
    """The same held inputs as FMPy's input table [SI]: one row per tick."""
    units = {c.name: c.unit for c in drive.contract}
    columns = {name: values * factor_to(units[name], to_si(units[name])[1]) for name, values in commands.items()}
    columns.update(loads)
    ticks = len(next(iter(columns.values())))
    table = np.zeros(ticks, dtype=[("time", float)] + [(name, float) for name in columns])
    table["time"] = np.arange(ticks) * tick_s
    for name, values in columns.items():
        table[name] = values
    return table
