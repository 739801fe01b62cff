"""Devices as their own nodes: the drive of a :class:`~hydrahil.matrix.topology.Topology`.

The valve device is a :class:`~hydrahil.nodes.plant_node.PlantNode` that sends only its
own messages: it takes the command (fail-safe on its timeout) and integrates the one
shared plant. Each sensor device is a :class:`SensorDeviceNode` that, on its own drifted
and phase-shifted clock, has the plant integrated up to its tick and sends what it
samples; it keeps sending whatever the command does.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from hydrahil.drives import Drive
from hydrahil.matrix.codec import MatrixCodec, NonFiniteSignal
from hydrahil.matrix.topology import DeviceSpec, Topology
from hydrahil.nodes.base import Node, base_period
from hydrahil.nodes.plant_node import PlantNode
from hydrahil.plants.base import Plant


def device_period(spec: DeviceSpec, codec: MatrixCodec, fallback_s: float) -> float:
    """The device's tick period on the bus's time axis [s]: its cycle, drifted by ``drift_ppm``."""
    cycles = [codec.by_name[name] for name in spec.messages]
    cycle = spec.cycle_s or (base_period(cycles) if cycles else fallback_s)
    return cycle * (1.0 + spec.drift_ppm * 1e-6)


class SensorDeviceNode(Node):
    """A sensor device: samples the shared plant at its own ticks and sends its messages.

    Parameters
    ----------
    codec : MatrixCodec
    valve : PlantNode
        The device that integrates the plant (:meth:`PlantNode.sample`).
    spec : DeviceSpec
    period_s : float
        Tick period [s] (drift included).
    """

    def __init__(self, codec: MatrixCodec, valve: PlantNode, spec: DeviceSpec, period_s: float):
        super().__init__(codec, list(spec.messages), [], period_s)
        self.name = spec.name
        self.valve = valve
        self.phase_s = spec.phase_s
        self.sensor_codecs = list(self.tx)

    def on_frame(self, msg, now):
        """A sensor device listens to nothing."""

    def on_tick(self, now):
        self.run_stages(now)
        signals = self.valve.sample(now)
        if signals is not None:
            try:
                for codec in self.sensor_codecs:
                    if self.due(codec.name):
                        self.emit(codec, signals, now)
            except NonFiniteSignal:
                pass  # the valve device faults on the same state
        self.ticks += 1


def build_device_nodes(drive: Drive, codec: MatrixCodec, topology: Topology, plant: Plant, timeout_cycles: int = 3,
                       record: bool = True) -> dict[str, Node]:
    """Every device node of ``topology`` by name, the valve first, sharing ``plant``."""
    command_cycle = max(codec.by_name[n].cycle_s for n in drive.command_messages)
    valve_spec = topology.valve
    valve_drive = replace(drive, sensor_messages=valve_spec.messages)
    valve = PlantNode(valve_drive, codec, plant, timeout_cycles=timeout_cycles, record=record,
                      period_s=device_period(valve_spec, codec, command_cycle))
    valve.phase_s = valve_spec.phase_s
    valve.share_plant()
    nodes: dict[str, Node] = {valve_spec.name: valve}
    for spec in topology.devices:
        if spec.role == "sensor":
            nodes[spec.name] = SensorDeviceNode(codec, valve, spec, device_period(spec, codec, command_cycle))
    return nodes


class LoseFrames:
    """A stage that loses each frame of a node with probability ``p`` (seeded): a lossy device."""

    def __init__(self, p: float, seed: int = 0):
        self.p = p
        self.draws = np.random.default_rng(seed)
        self.lost = 0

    def wrap_send(self, send):
        def lossy(msg):
            if self.draws.random() < self.p:
                self.lost += 1
                return
            send(msg)
        return lossy

    def before_tick(self, node, now):
        """Nothing to do before a tick."""

    def filter_sensors(self, signals, now):
        return signals
