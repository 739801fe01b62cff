"""The emulated machine on a J1939 bus: its hydraulics and every device around them.

:func:`build_machine_emulator` makes, for a machine preset
(:data:`~hydrahil.plants.machine.presets.PRESETS`):

- ``hydraulics``: a :class:`~.emulator_hydraulics.HydraulicsNode` that advances the
  :class:`~hydrahil.plants.machine.plant.MachinePlant` at 1 ms ticks;
- ``valve-0`` .. ``valve-3``: one ISO 11783-7 auxiliary valve section per function
  (function i on section i, :class:`~hydrahil.devices.aux_valve.AuxValveNode`), whose
  flow model holds the command on the plant's section and reports its flow, port
  pressures and whether the pump limits it;
- ``pump``: the pump controller (PUMPS out, PUMPC in);
- ``position-0`` .. ``position-3`` and ``pressures``: the sensors (POSnn, PRESS).

Every device claims its own address and runs on its own clock: a drift of up to
:data:`MAX_DRIFT_PPM` and a phase drawn from ``seed``. The nodes run in lockstep beside
any controller node (``drive_nodes({**emulator.nodes, "controller": node}, CanLink(250_000), ...)``)
and, as one :class:`~.emulator_group.NodeGroup` (:meth:`MachineEmulator.group`), in real
time with :func:`~hydrahil.runtime.realtime.run_realtime` on any python-can bus.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from hydrahil.bus.j1939_ecu import J1939Ecu
from hydrahil.bus.node import TickedNode
from hydrahil.devices.aux_valve import SECTIONS, AuxValveNode
from hydrahil.devices.machine_sensors import PositionSensorNode, PressureSensorNode
from hydrahil.devices.pump_controller import PumpControllerNode
from hydrahil.errors import ConfigError
from hydrahil.machine.emulator_faults import MachineFault, parse_fault, with_function, with_leaking_compensator
from hydrahil.machine.emulator_group import NodeGroup
from hydrahil.machine.emulator_hydraulics import HydraulicsNode, PositionView, PumpView, SectionFlow
from hydrahil.plants.machine.plant import MachinePlant
from hydrahil.plants.machine.presets import preset as machine_preset

MAX_DRIFT_PPM = 50.0


class MachineEmulator:
    """The machine's nodes, its plant, and what is injected into it (made by :func:`build_machine_emulator`).

    Attributes
    ----------
    nodes : dict
        Node name -> node: ``hydraulics``, ``valve-n``, ``pump``, ``position-n``, ``pressures``.
    valves, positions : list
        The valve sections and position sensors, function i at index i.
    pump : PumpControllerNode
    pressures : PressureSensorNode
    faults : list of MachineFault
        The faults active now.
    """

    def __init__(self, preset: str, plant: MachinePlant, seed: int):
        self.preset = preset
        names = plant.params.names
        if len(names) > SECTIONS:
            raise ConfigError(f"the bus matrix has {SECTIONS} valve sections; preset {preset} has {len(names)}")
        rng = np.random.default_rng(seed)

        def clock() -> dict:
            return {"drift_ppm": float(rng.uniform(-MAX_DRIFT_PPM, MAX_DRIFT_PPM)),
                    "phase_s": float(rng.uniform(0.5e-3, 10e-3))}

        self.hydraulics = HydraulicsNode(plant)
        self.flows = [SectionFlow(self.hydraulics, name) for name in names]
        self.valves = [AuxValveNode(i, flow=flow, **clock()) for i, flow in enumerate(self.flows)]
        self.pump_view = PumpView(self.hydraulics)
        self.pump = PumpControllerNode(self.pump_view, **clock())
        self.positions = [PositionSensorNode(i, PositionView(self.hydraulics, name),
                                             angle=plant.params.function(name).is_motor, **clock())
                          for i, name in enumerate(names)]
        self.pressures = PressureSensorNode(self.pump_view.pressures, seed=seed, **clock())
        self.nodes: dict[str, TickedNode] = {"hydraulics": self.hydraulics}
        for i, valve in enumerate(self.valves):
            self.nodes[f"valve-{i}"] = valve
        self.nodes["pump"] = self.pump
        for i, sensor in enumerate(self.positions):
            self.nodes[f"position-{i}"] = sensor
        self.nodes["pressures"] = self.pressures
        self.faults: list[MachineFault] = []

    @property
    def plant(self) -> MachinePlant:
        """The machine's plant, integrated through the hydraulics' last tick."""
        return self.hydraulics.plant

    @property
    def devices(self) -> dict[str, J1939Ecu]:
        """The J1939 devices among the nodes (all but the hydraulics)."""
        return {name: node for name, node in self.nodes.items() if isinstance(node, J1939Ecu)}

    def inject(self, fault: str | MachineFault, active: bool = True) -> MachineFault:
        """Start (or end) ``fault`` (``KIND:FUNCTION`` or ``KIND``, :mod:`.emulator_faults`) now; a fault
        already in that state stays as it is."""
        parsed = parse_fault(fault, self.plant.params)
        if (parsed in self.faults) == active:
            return parsed
        if parsed.function is None:
            self.pump.inject(parsed.kind, active)
        else:
            section = self.plant.params.names.index(parsed.function)
            self.valves[section].inject(parsed.kind, active)
            if parsed.kind == "leaking-compensator":
                self._leak(parsed.function, active)
        (self.faults.append if active else self.faults.remove)(parsed)
        return parsed

    def _leak(self, name: str, active: bool) -> None:
        own = self.pump_view.own
        original = machine_preset(self.preset).function(name)
        self.plant.params = with_leaking_compensator(own, name) if active else with_function(own, original)
        self.pump_view.set_own()
        self.pump_view.set_limits(self.pump.cutoff_pa, self.pump_view.flow_fraction)

    def group(self) -> NodeGroup:
        """Every node as one node of the drivers (one thread on a wall-clock bus)."""
        return NodeGroup(self.nodes)

    def summary(self) -> dict:
        """The plant's positions and pump figures, the faults, and every device's summary."""
        return {"preset": self.preset, "faults": [str(f) for f in self.faults],
                "hydraulics": self.hydraulics.summary(),
                "devices": {name: node.summary() for name, node in self.devices.items()}}


def build_machine_emulator(preset: str, *, faults: Iterable[str | MachineFault] = (), seed: int = 0,
                           positions: Mapping[str, float] | None = None) -> MachineEmulator:
    """The emulated machine of ``preset`` with ``faults`` active from the start.

    Parameters
    ----------
    preset : str
        A machine preset (``excavator``, ``tractor``).
    faults : iterable
        ``KIND:FUNCTION`` or ``KIND`` (:mod:`.emulator_faults`) or :class:`MachineFault`.
    seed : int
        Seeds the devices' clock drifts and phases and the transducers' errors.
    positions : mapping, optional
        Initial position per function name [m or rad], at rest (default: the plant's).

    Raises
    ------
    ConfigError
        An unknown preset or fault.
    """
    params = machine_preset(preset)
    emulator = MachineEmulator(preset, MachinePlant(params, positions), seed)
    for fault in faults:
        emulator.inject(fault)
    return emulator
