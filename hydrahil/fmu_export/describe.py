"""A drive of the registry described as FMU variables (:class:`~.interface.PlantInterface`).

Parameters are the fields of the drive's parameter set (unit and meaning from its
source, :mod:`.parameter_docs`), tunable: a value set between steps replaces the
plant's parameters as hydrahil's own parameter faults do; fixed are the initial
position ``x0`` and the parameters the plant reads only when it is built. Inputs are the
command signals of the drive's contract and, where the model has them, the load force
and the supply pressure. Outputs are every sensor signal and every named state
(``state.NAME``). Every value is SI; a signal whose CAN unit is another one (bar, %,
rpm) names it as its display unit.
"""
from __future__ import annotations

from dataclasses import fields

from hydrahil.drives import Drive
from hydrahil.errors import ConfigError
from hydrahil.fmu_export.interface import PlantInterface, Variable
from hydrahil.fmu_export.parameter_docs import parameter_docs
from hydrahil.matrix.units import factor_to, to_si
from hydrahil.nodes.factory import build_plant_node

#: Parameters that are the load force or the supply pressure: FMU inputs, not parameters.
INPUT_PARAMETERS = {"F0": "load_force", "FL": "load_force", "Ps": "supply_pressure"}
#: Parameters the plant reads only when it is built (its initial state): fixed.
START_ONLY_PARAMETERS = ("p0",)
#: Prefix of the FMU names of the plant's states.
STATE_PREFIX = "state."


def interface_of(drive: Drive, params: dict[str, float] | None = None, x0: float = 0.0) -> PlantInterface:
    """The FMU interface of ``drive``'s plant; ``params`` overrides start values [SI],
    ``x0`` is the start value of the initial position [m or rad].

    Raises
    ------
    ConfigError
        Unknown or invalid parameters, ``x0`` outside the stroke, or a name two variables share.
    """
    node = build_plant_node(drive, params=params or {}, x0=x0, record=False)
    plant = node.plant
    values = drive.make_params(params or {})
    docs = parameter_docs(type(values))
    contract = {c.name: c for c in drive.contract}
    variables: list[Variable] = []
    for signal in (c for c in drive.contract if c.sender == "controller"):
        si = to_si(signal.unit)[1]
        variables.append(Variable(signal.name, "input", "continuous", si, "command", signal.name,
                                  factor_to(si, signal.unit), _display(signal.unit, si), 0.0,
                                  f"command held over each step (CAN: {signal.unit})"))
    for f in fields(values):
        doc = docs[f.name]
        start = float(getattr(values, f.name))
        if f.name in INPUT_PARAMETERS:
            variables.append(Variable(f.name, "input", "continuous", doc.unit, "parameter", f.name,
                                      start=start, description=doc.description))
        else:
            variability = "fixed" if f.name in START_ONLY_PARAMETERS else "tunable"
            variables.append(Variable(f.name, "parameter", variability, doc.unit, "parameter", f.name,
                                      start=start, description=doc.description))
    variables.append(Variable("x0", "parameter", "fixed", plant.state_units[0], "x0", "x0", start=float(x0),
                              description="initial position, at rest"))
    for name in plant.sensors():
        unit = contract[name].unit
        si = to_si(unit)[1]
        variables.append(Variable(name, "output", "continuous", si, "sensor", name, factor_to(unit, si),
                                  _display(unit, si), description=f"sensor signal (CAN: {unit})"))
    for index, (name, unit) in enumerate(zip(plant.state_names, plant.state_units, strict=True)):
        variables.append(Variable(STATE_PREFIX + name, "output", "continuous", unit, "state", str(index),
                                  description=f"state {name} of the plant"))
    names = [v.name for v in variables]
    shared = sorted({n for n in names if names.count(n) > 1})
    if shared:
        raise ConfigError(f"model {drive.name}: FMU variable name(s) {', '.join(shared)} used twice")
    return PlantInterface(drive.name, drive.plant, drive.params, node.period_s, tuple(variables))


def _display(unit: str, si: str) -> str | None:
    return None if unit == si else unit
