"""The machine as the emulator runs it: a :class:`~hydrahil.plants.base.Plant` with one
command per valve section and the sections' flows and pressures out."""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from hydrahil.errors import ConfigError
from hydrahil.plants.base import Plant
from hydrahil.plants.command_guard import CommandGuard
from hydrahil.plants.machine import layout as L
from hydrahil.plants.machine.model import ADVANCE_HELD, EVALUATE, advance_compiled, evaluated
from hydrahil.plants.machine.parameters import MachineParams
from hydrahil.plants.machine.rest import rest_state

BAR_PER_PA = 1e-5
LITRE_PER_MIN_PER_M3_S = 6e4

FUNCTION_STATE_NAMES = ("x", "v", "pa", "pb", "spool")
PUMP_STATE_NAMES = ("pump_p", "pump_eps", "pump_integral")


def command_signal(name: str) -> str:
    """The command signal of the section of function ``name``: ``boom`` -> ``BoomCommand``, ``top_link`` ->
    ``TopLinkCommand`` [% of rated flow, positive feeds port A]."""
    return "".join(part.capitalize() for part in name.split("_")) + "Command"


def state_names(params: MachineParams) -> tuple[str, ...]:
    """Names of the state array's entries: the pump's, then ``<function>_<state>`` per function."""
    return PUMP_STATE_NAMES + tuple(f"{f.name}_{s}" for f in params.functions for s in FUNCTION_STATE_NAMES)


def state_units(params: MachineParams) -> tuple[str, ...]:
    """SI unit of each state."""
    units: list[str] = ["Pa", "1", "1"]
    for f in params.functions:
        units += ["rad", "rad/s"] if f.is_motor else ["m", "m/s"]
        units += ["Pa", "Pa", "1"]
    return tuple(units)


@dataclass(frozen=True)
class SectionStatus:
    """What one valve section knows of itself: what a section device reports on the bus.

    Attributes
    ----------
    command : float
        Command held [% of rated flow, positive feeds port A].
    estimated_flow : float
        Flow the spool's opening stands for at its rated drop [% of rated flow].
    flow : float
        Flow into the actuator's fed port [m^3/s] (positive into A).
    pressure_a, pressure_b : float
        Port pressures [Pa].
    """

    command: float
    estimated_flow: float
    flow: float
    pressure_a: float
    pressure_b: float


class MachinePlant(Plant):
    """N hydraulic functions behind their valve sections on one pump.

    Parameters
    ----------
    params : MachineParams
        The machine (see :mod:`hydrahil.plants.machine.presets`).
    positions : mapping, optional
        Initial position per function name [m or rad], at rest (default 0: cylinders retracted).

    Attributes
    ----------
    commands : numpy.ndarray
        Command held per section, fraction of rated flow in [-1, 1].
    guard : CommandGuard
        Counts of saturated and rejected (non-finite) commands.
    """

    name = "machine"

    def __init__(self, params: MachineParams, positions: Mapping[str, float] | None = None):
        super().__init__()
        self.params = params
        unknown = set(positions or {}) - set(params.names)
        if unknown:
            raise ConfigError(f"no function {', '.join(sorted(unknown))}; the machine has {', '.join(params.names)}")
        self.state_names = state_names(params)
        self.state_units = state_units(params)
        self.held_command_names = tuple(f"{name}_cmd" for name in params.names)
        self.held_command_units = ("1",) * len(params.names)
        self.signals = tuple(command_signal(name) for name in params.names)
        self.state = list(rest_state(params, positions or {}))
        self.commands = np.zeros(len(params.names))
        self.guard = CommandGuard({signal: (-100.0, 100.0) for signal in self.signals})
        self.end_stop = False
        self.substeps_used = 0
        # their Python path costs about 30 ms a simulated millisecond (numba's about 0.15 ms): compiled
        # (or loaded from the cache) now rather than after the kernels' usual Python calls
        ADVANCE_HELD.resolve()
        EVALUATE.resolve()

    @property
    def held_commands(self) -> tuple[float, ...]:
        """Commands held now [fraction of rated flow]."""
        return tuple(float(c) for c in self.commands)

    def apply_command(self, signals: dict[str, float]) -> None:
        """Hold the section commands among ``signals`` [% of rated flow]; the others keep theirs.
        Out of range is clipped, non-finite closes the section."""
        for i, signal in enumerate(self.signals):
            if signal in signals:
                self.commands[i] = self.guard.admit(signal, signals[signal]) / 100.0

    def set_section(self, name: str, percent: float) -> None:
        """Hold ``percent`` [% of rated flow] on the section of function ``name``."""
        self.apply_command({command_signal(self.params.function(name).name): percent})

    def fail_safe(self) -> None:
        """Close every section (block): the loads hold, up to leakage."""
        self.commands[:] = 0.0

    def flows(self) -> np.ndarray:
        """The flow array at the present state (:mod:`.layout`): pump, relief, unloading flows [m^3/s],
        LS pressure [Pa], saturation flag, then per function."""
        return evaluated(self.state, self.commands, self.params.values)[1]

    def section_status(self, name: str, flows: np.ndarray | None = None) -> SectionStatus:
        """The section of function ``name`` now (``flows``: :meth:`flows`, when already at hand)."""
        i = self.params.names.index(self.params.function(name).name)
        at = L.PUMP_STATES + i * L.FUNCTION_STATES
        flows = self.flows() if flows is None else flows
        out = L.PUMP_FLOWS + i * L.FUNCTION_FLOWS
        spool = self.state[at + L.SPOOL] if self.params.functions[i].spool_lag > 0 else float(self.commands[i])
        fed = flows[out + L.PORT_A_FLOW] if spool >= 0.0 else -flows[out + L.PORT_B_FLOW]
        return SectionStatus(command=100.0 * float(self.commands[i]), estimated_flow=100.0 * spool, flow=float(fed),
                             pressure_a=self.state[at + L.PRESSURE_A], pressure_b=self.state[at + L.PRESSURE_B])

    def sensors(self) -> dict[str, float]:
        """Per function ``<Name>Position`` [m or rad], ``Velocity`` [m/s or rad/s], ``PressureA``,
        ``PressureB`` [bar], ``Spool`` [%], ``Flow`` [l/min into the fed port]; ``PumpPressure``,
        ``LSPressure`` [bar], ``PumpFlow`` [l/min], ``PumpDisplacement`` [%]."""
        flows = self.flows()
        out: dict[str, float] = {
            "PumpPressure": self.state[L.PUMP_PRESSURE] * BAR_PER_PA,
            "LSPressure": float(flows[L.LS_PRESSURE]) * BAR_PER_PA,
            "PumpFlow": float(flows[L.PUMP_FLOW]) * LITRE_PER_MIN_PER_M3_S,
            "PumpDisplacement": 100.0 * self.state[L.PUMP_EPS],
        }
        for name, signal in zip(self.params.names, self.signals, strict=True):
            prefix = signal.removesuffix("Command")
            status = self.section_status(name, flows)
            i = self.params.names.index(name)
            at = L.PUMP_STATES + i * L.FUNCTION_STATES
            out[f"{prefix}Position"] = self.state[at + L.POSITION]
            out[f"{prefix}Velocity"] = self.state[at + L.RATE]
            out[f"{prefix}PressureA"] = status.pressure_a * BAR_PER_PA
            out[f"{prefix}PressureB"] = status.pressure_b * BAR_PER_PA
            out[f"{prefix}Spool"] = status.estimated_flow
            out[f"{prefix}Flow"] = status.flow * LITRE_PER_MIN_PER_M3_S
        return out

    def _advance(self, dt: float) -> None:
        state, self.substeps_used, self.end_stop = advance_compiled(np.array(self.state, dtype=float), self.commands,
                                                                self.params.values, dt)
        self.state = [float(s) for s in state]
