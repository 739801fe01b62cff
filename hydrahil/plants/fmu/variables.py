"""The binding's ``[fmu]`` table checked against the FMU's variables and the model's signals.

Each input role is a command signal of the model (held from the newest valid command) or
a held input of :data:`HELD_ROLES` (its FMU start value, or ``--param ROLE=VALUE``); each
output is a sensor signal of the model. A bound variable the FMU lacks, one of the wrong
causality, variability or type, a unit that does not convert, a bound DBC signal the FMU
neither takes nor gives, and a parameter or start value of a variable that cannot take
one are each one :class:`~hydrahil.errors.ConfigError`.
"""
from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from hydrahil.errors import ConfigError, UnitError
from hydrahil.matrix.binding import FmuTable
from hydrahil.matrix.contract import SignalContract
from hydrahil.plants.fmu.units import factor_from_fmu, variable_unit

#: Inputs held for the whole run that no CAN signal carries: role -> SI unit of ``--param ROLE=VALUE``.
HELD_ROLES = {"load_force": "N", "supply_pressure": "Pa"}
#: The FMI types of the variables hydrahil binds.
REAL_TYPES = ("Real", "Float64")


@dataclass(frozen=True)
class BoundVariable:
    """One FMU variable bound to a model signal: ``model = fmu * factor``."""

    role: str
    name: str
    value_reference: int
    unit: str
    factor: float


@dataclass(frozen=True)
class FmuVariables:
    """What the plant exchanges with the FMU.

    Attributes
    ----------
    commands : tuple of BoundVariable
        Command signals -> FMU inputs (``factor``: FMU per model unit).
    outputs : tuple of BoundVariable
        FMU outputs -> sensor signals (``factor``: model unit per FMU unit).
    settings : tuple of (BoundVariable, float)
        Values set before initialisation [FMU units]: start values, parameters, ``--param`` and held inputs.
    warnings : tuple of str
        One per bound variable without a unit (taken in the model signal's unit).
    """

    commands: tuple[BoundVariable, ...]
    outputs: tuple[BoundVariable, ...]
    settings: tuple[tuple[BoundVariable, float], ...]
    warnings: tuple[str, ...] = ()


def bind_variables(table: FmuTable, description: Any, contract: Iterable[SignalContract], bound: Iterable[str],
                   overrides: dict[str, float], where: str) -> FmuVariables:
    """Check ``table`` against the FMU ``description`` and the model's ``contract``.

    ``bound`` are the model signals the binding puts on the bus, ``overrides`` the ``--param``
    values (an FMU parameter or input by name in its unit, or a held role in SI), ``where``
    prefixes every error.
    """
    by_name = {v.name: v for v in description.modelVariables}
    units = {c.name: c.unit for c in contract}
    senders = {c.name: c.sender for c in contract}
    bound = set(bound)

    def variable(role: str, name: str, causalities: tuple[str, ...], kind: str) -> Any:
        found = by_name.get(name)
        if found is None:
            raise ConfigError(f"{where}: {kind} {role} = {name!r}: the FMU has no variable {name!r}")
        if found.causality not in causalities:
            raise ConfigError(f"{where}: {kind} {role} = {name!r}: causality {found.causality}, "
                              f"expected {' or '.join(causalities)}")
        if found.type not in REAL_TYPES or found.shape:
            raise ConfigError(f"{where}: {kind} {role} = {name!r}: type {found.type}; hydrahil binds scalar "
                              f"{' and '.join(REAL_TYPES)} variables")
        if kind in ("input", "output") and found.variability not in ("continuous", "discrete"):
            raise ConfigError(f"{where}: {kind} {role} = {name!r}: variability {found.variability}, "
                              "expected continuous or discrete")
        return found

    warnings = []

    def factor(found: Any, model_unit: str, to_fmu: bool, what: str) -> float:
        if not variable_unit(found) and model_unit not in ("", "1", "%"):
            warnings.append(f"{where}: {what} has no unit: taken in {model_unit}")
            return 1.0
        try:
            if to_fmu:
                return 1.0 / factor_from_fmu(found, model_unit, description, what)
            return factor_from_fmu(found, model_unit, description, what)
        except UnitError as exc:
            raise ConfigError(f"{where}: {exc}") from None

    commands, settings = [], []
    for role, name in table.inputs.items():
        found = variable(role, name, ("input",), "input")
        if role in HELD_ROLES:
            scale = factor(found, HELD_ROLES[role], True, f"input {role} ({name})")
            held = BoundVariable(role, name, found.valueReference, variable_unit(found), scale)
            if role in overrides:
                settings.append((held, overrides[role] * scale))
            continue
        if senders.get(role) != "controller":
            commands_of_model = [c for c, s in senders.items() if s == "controller"]
            raise ConfigError(f"{where}: input role {role!r} is neither a command signal of the model "
                              f"({', '.join(commands_of_model)}) nor one of {', '.join(HELD_ROLES)}")
        commands.append(BoundVariable(role, name, found.valueReference, variable_unit(found),
                                      factor(found, units[role], True, f"input {role} ({name})")))
    outputs = []
    for role, name in table.outputs.items():
        if senders.get(role) != "plant":
            raise ConfigError(f"{where}: output role {role!r} is no sensor signal of the model "
                              f"({', '.join(c for c, s in senders.items() if s == 'plant')})")
        found = variable(role, name, ("output", "local"), "output")
        outputs.append(BoundVariable(role, name, found.valueReference, variable_unit(found),
                                     factor(found, units[role], False, f"output {role} ({name})")))
    taken = {v.role for v in commands}
    given = {v.role for v in outputs}
    for signal in sorted(bound):
        if senders.get(signal) == "controller" and signal not in taken:
            raise ConfigError(f"{where}: command signal {signal} is bound on the bus but no FMU input takes it "
                              f"([fmu] inputs {signal} = \"VARIABLE\")")
        if senders.get(signal) == "plant" and signal not in given:
            raise ConfigError(f"{where}: sensor signal {signal} is bound on the bus but no FMU output gives it "
                              f"([fmu] outputs {signal} = \"VARIABLE\")")
    for kind, values, causalities in (("start", table.start, ("parameter", "input", "local", "output")),
                                      ("parameter", table.parameters, ("parameter",))):
        for name, value in values.items():
            found = variable(name, name, causalities, kind)
            if found.initial == "calculated" or (found.causality != "input" and found.initial is None
                                                 and found.causality != "parameter"):
                raise ConfigError(f"{where}: {kind} {name}: the FMU calculates it (initial calculated)")
            settings.append((BoundVariable(name, name, found.valueReference, variable_unit(found), 1.0), value))
    for name, value in overrides.items():
        if name in HELD_ROLES:
            if name not in table.inputs:
                raise ConfigError(f"{where}: --param {name}: [fmu] inputs binds no {name}")
            continue
        found = by_name.get(name)
        if found is None or found.causality not in ("parameter", "input"):
            offer = sorted(v.name for v in description.modelVariables if v.causality == "parameter")
            raise ConfigError(f"{where}: --param {name}: no parameter of that name in the FMU "
                              f"(parameters: {', '.join(offer) or 'none'}; held inputs: {', '.join(HELD_ROLES)})")
        found = variable(name, name, ("parameter", "input"), "parameter")
        if not math.isfinite(value):
            raise ConfigError(f"{where}: --param {name}: not finite")
        settings.append((BoundVariable(name, name, found.valueReference, variable_unit(found), 1.0), value))
    return FmuVariables(tuple(commands), tuple(outputs), tuple(settings), tuple(warnings))

