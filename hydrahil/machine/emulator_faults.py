"""The emulated machine's faults: what each kind does, on which device, and how to name one.

A fault is written ``KIND:FUNCTION`` (the function's name or its section number) or, for
the pump, ``KIND``:

- ``stuck-spool:boom``: the section's spool stays where it is (the valve's DTC, flow FMI 7);
- ``lost-command:arm``: the section's AVnnC no longer reaches it; the section detects it
  as a command timeout while active (DTC command FMI 9) and takes its fail-safe;
- ``leaking-compensator:bucket``: the compensator no longer holds its drop: the section
  passes :data:`LEAK_FLOW_GAIN` times its flow and leaks across the actuator
  (:data:`LEAK_CONDUCTANCE`), so a blocked load drifts (the valve's DTC, flow FMI 16);
- ``pump-at-limit``: the pump's maximum flow is cut (the pump controller's DTC).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from hydrahil.errors import ConfigError
from hydrahil.plants.machine.parameters import FunctionParams, MachineParams

SECTION_FAULTS = ("stuck-spool", "lost-command", "leaking-compensator")
PUMP_FAULTS = ("pump-at-limit",)
KINDS = SECTION_FAULTS + PUMP_FAULTS
#: A leaking compensator: flow gain over the section's rated flows, and leakage A <-> B [m^3/(s Pa)].
LEAK_FLOW_GAIN = 1.3
LEAK_CONDUCTANCE = 1e-11


@dataclass(frozen=True)
class MachineFault:
    """Fault ``kind`` on the section of function ``function`` (None for the pump's)."""

    kind: str
    function: str | None = None

    def __str__(self) -> str:
        return self.kind if self.function is None else f"{self.kind}:{self.function}"


def parse_fault(text: str | MachineFault, params: MachineParams) -> MachineFault:
    """The fault ``text`` (``KIND:FUNCTION`` or ``KIND``) on the machine ``params``.

    Raises
    ------
    ConfigError
        An unknown kind, a function the machine does not have, or a missing or extra function.
    """
    if isinstance(text, MachineFault):
        kind, where = text.kind, text.function
    else:
        kind, _, where_text = text.partition(":")
        where = where_text or None
    if kind not in KINDS:
        raise ConfigError(f"no machine fault {kind!r}; kinds are {', '.join(KINDS)}")
    if kind in PUMP_FAULTS:
        if where is not None:
            raise ConfigError(f"fault {kind} is the pump's: write it without a function")
        return MachineFault(kind)
    if where is None:
        raise ConfigError(f"fault {kind} needs its section: {kind}:FUNCTION, FUNCTION one of {', '.join(params.names)}")
    if where.isdigit():
        index = int(where)
        if index >= len(params.names):
            raise ConfigError(f"no section {index}; the machine has sections 0..{len(params.names) - 1}")
        where = params.names[index]
    return MachineFault(kind, params.function(where).name)


def with_function(params: MachineParams, function: FunctionParams) -> MachineParams:
    """``params`` with ``function`` in the place of the function of its name."""
    return dataclasses.replace(params, functions=tuple(function if f.name == function.name else f
                                                       for f in params.functions))


def with_leaking_compensator(params: MachineParams, name: str) -> MachineParams:
    """``params`` with the section of function ``name`` passing more flow and leaking across its actuator."""
    f = params.function(name)
    return with_function(params, dataclasses.replace(f, flow_a=f.flow_a * LEAK_FLOW_GAIN,
                                                     flow_b=f.flow_b * LEAK_FLOW_GAIN,
                                                     leakage=f.leakage + LEAK_CONDUCTANCE))
