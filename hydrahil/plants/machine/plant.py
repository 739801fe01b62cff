"""The machine as the emulator runs it: a :class:`~hydrahil.plants.base.Plant` with one
command per valve section and the sections' flows and pressures out."""
from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import numpy as np

from hydrahil.errors import ConfigError, PlantDiverged
from hydrahil.plants.base import Plant
from hydrahil.plants.command_guard import CommandGuard
from hydrahil.plants.machine import layout as L
from hydrahil.plants.machine.model import (
    ADVANCE_HELD,
    ADVANCE_INTERVALS,
    EVALUATE,
    OBSERVE,
    advance_compiled,
    advance_intervals_compiled,
    flow_size,
    observe_compiled,
)
from hydrahil.plants.machine.parameters import MachineParams
from hydrahil.plants.machine.readings import (
    FUNCTION_SENSORS,
    PUMP_SENSORS,
    fed_flow,
    sensor_size,
)
from hydrahil.plants.machine.rest import rest_state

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


class SectionStatus(NamedTuple):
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
        self._index = {name: i for i, name in enumerate(params.names)}
        self._ideal = any(f.spool_lag == 0 for f in params.functions)   # flows that follow the commands
        self._sensor_names = PUMP_SENSORS + tuple(signal.removesuffix("Command") + reading
                                                  for signal in self.signals for reading in FUNCTION_SENSORS)
        # flows, sensors and statuses at (state, commands) as the last advance or _observed() left them
        self._observed_key = b""
        self._observed_state: list[float] = []
        self._statuses: dict[str, SectionStatus] | None = None
        self._statuses_key = b""
        self._state_out, self._sensors_out = np.empty(len(self.state)), np.empty(sensor_size(params.values))
        # their Python path costs about 2.4 ms a simulated millisecond (numba's about 0.01 ms): compiled
        # (or loaded from the cache) now rather than after the kernels' usual Python calls
        ADVANCE_HELD.resolve()
        ADVANCE_INTERVALS.resolve()
        EVALUATE.resolve()
        OBSERVE.resolve()
        self._observed()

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
        LS pressure [Pa], saturation flag, then per function.

        The one :meth:`advance` left, while the state (and the commands of ideal spools) are as it
        left them; else evaluated anew (and kept for the next call). Not to be written into.
        """
        return self._observed()[0]

    def section_status(self, name: str, flows: np.ndarray | None = None) -> SectionStatus:
        """The section of function ``name`` now (``flows``: :meth:`flows`, when already at hand)."""
        i = self._index.get(name)
        if i is None:
            i = self.params.names.index(self.params.function(name).name)   # refuses an unknown name
        if flows is None or flows is self._flows:
            values = self._observed()[1]
            if self._statuses is not None and self._statuses_key == self.commands.tobytes():
                return self._statuses[name]
            return self._status(i, values, self.commands.tolist())   # this one only, not every section's
        return self._status(i, flows.tolist(), self.commands.tolist())

    def section_statuses(self) -> dict[str, SectionStatus]:
        """Every section's :meth:`section_status` now, from one flow array (kept while state and commands
        stay as they are). Not to be written into."""
        values = self._observed()[1]
        key = self.commands.tobytes()
        if self._statuses is None or self._statuses_key != key:
            commands = self.commands.tolist()
            self._statuses = {name: self._status(i, values, commands) for name, i in self._index.items()}
            self._statuses_key = key
        return self._statuses

    def sensors(self) -> dict[str, float]:
        """Per function ``<Name>Position`` [m or rad], ``Velocity`` [m/s or rad/s], ``PressureA``,
        ``PressureB`` [bar], ``Spool`` [%], ``Flow`` [l/min into the fed port]; ``PumpPressure``,
        ``LSPressure`` [bar], ``PumpFlow`` [l/min], ``PumpDisplacement`` [%]."""
        return dict(zip(self._sensor_names, self._observed()[2], strict=True))

    def _observed(self) -> tuple[np.ndarray, list[float], list[float]]:
        """The flow array at the present state and commands, its values and the sensors' as lists."""
        if self._observed_state != self.state or (self._ideal and self._observed_key != self.commands.tobytes()):
            values = self.params.values
            flows, sensors = np.empty(flow_size(values)), np.empty(sensor_size(values))
            observe_compiled(np.array(self.state, dtype=float), self.commands, values, flows, sensors)
            self._keep(flows, sensors)
        return self._flows, self._flow_values, self._sensor_values

    def _keep(self, flows: np.ndarray, sensors: np.ndarray) -> None:
        """Keep ``flows`` and ``sensors`` as those of the present state and commands."""
        self._flows, self._flow_values, self._sensor_values = flows, flows.tolist(), sensors.tolist()
        self._observed_key, self._observed_state, self._statuses = self.commands.tobytes(), list(self.state), None

    def _status(self, i: int, flows: list[float], commands: list[float]) -> SectionStatus:
        at = L.PUMP_STATES + i * L.FUNCTION_STATES
        spool, fed = fed_flow(self.state, commands, self.params.values, flows, i)
        return SectionStatus(100.0 * commands[i], 100.0 * spool, fed, self.state[at + L.PRESSURE_A],
                             self.state[at + L.PRESSURE_B])

    def advance_each(self, dts: list[float]) -> None:
        """:meth:`advance` by each interval of ``dts`` [s] in turn, in one compiled call: the same
        states, flows, sensors and time, bit for bit, the commands held throughout."""
        if not dts:
            return
        self._check_finite()
        try:
            flows = np.empty(flow_size(self.params.values))
            self.substeps_used, self.end_stop, done = advance_intervals_compiled(
                np.array(self.state, dtype=float), self.commands, self.params.values, np.array(dts, dtype=float),
                self._state_out, flows, self._sensors_out)
        except (ArithmeticError, ValueError) as exc:
            raise PlantDiverged(f"{self.name} integration failed at t={self.t:.6f} s: {exc}") from None
        for dt in dts[:done]:
            self.t += dt
        self.state = self._state_out.tolist()
        self._keep(flows, self._sensors_out)
        self._check_finite()

    def adopt_advance(self, dts: list[float], state: np.ndarray, flows: np.ndarray, sensors: np.ndarray,
                      substeps: int, touched: bool) -> None:
        """The plant as :meth:`advance_each` (``dts`` [s]) leaves it, from that call's results computed
        ahead (:func:`~.model.advance_trajectory`): its time, ``state``, ``flows``, ``sensors``, the
        last interval's ``substeps`` and end-stop flag ``touched``. ``flows`` is handed out, not copied."""
        for dt in dts:
            self.t += dt
        self.substeps_used, self.end_stop = substeps, touched
        self.state = state.tolist()
        self._keep(flows, sensors)

    def _advance(self, dt: float) -> None:
        # state and sensors leave the buffers as lists; the flow array is handed out by flows(), so a new one
        flows = np.empty(flow_size(self.params.values))
        self.substeps_used, self.end_stop = advance_compiled(np.array(self.state, dtype=float), self.commands,
                                                             self.params.values, dt, self._state_out, flows,
                                                             self._sensors_out)
        self.state = self._state_out.tolist()
        self._keep(flows, self._sensors_out)
