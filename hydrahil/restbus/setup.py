"""The rest bus of a run: its DBC and ``[rest_bus]`` table, and what the run's own nodes send.

The messages the emulated drive and the ECU under test send (the drive's sensor,
command and status messages) are never the rest bus's, by name nor by frame ID; the
senders (``BU_``) of the command and controller status messages are the ECU's nodes.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from hydrahil.drives import Drive
from hydrahil.errors import ConfigError
from hydrahil.matrix.codec import MatrixCodec
from hydrahil.restbus.build import RestBus, build_rest_bus
from hydrahil.restbus.config import RestBusConfig, node_fault, parse_rest_bus
from hydrahil.restbus.node import RestBusGroup


def rest_bus_config(codec: MatrixCodec, rest_bus: str | None, node_faults: tuple = ()) -> RestBusConfig | None:
    """The run's :class:`RestBusConfig`: the ``[rest_bus]`` table of ``codec``'s binding (a
    :class:`~hydrahil.matrix.binding.BoundMatrix`) with the DBC ``rest_bus`` (``""``: the table's,
    else ``codec``'s) and the (node, fault text) pairs ``node_faults``; None when the run has no rest bus."""
    table = getattr(codec, "rest_bus", None)
    if rest_bus is None and (table is None or table.get("enabled") is False):
        if node_faults:
            raise ConfigError("--rest-bus-fault acts on a rest-bus node: give --rest-bus or a binding with [rest_bus]")
        return None
    binding_path = getattr(codec, "binding_path", None)
    base = binding_path.parent if isinstance(binding_path, Path) else None
    where = f"binding {binding_path}" if binding_path is not None else "rest bus"
    config = parse_rest_bus(dict(table or {}), where, base)
    faults = dict(config.faults)
    for node, text in node_faults:
        faults[node] = (*faults.get(node, ()), node_fault(text, f"--rest-bus-fault {node}"))
    dbc = Path(rest_bus) if rest_bus else (config.dbc or Path(codec.path))
    return replace(config, dbc=dbc, faults=faults)


def rest_bus_of(drive: Drive, codec: MatrixCodec, rest_bus: str | None, node_faults: tuple = ()) -> RestBus | None:
    """The :class:`RestBus` beside ``drive`` on ``codec`` (see :func:`rest_bus_config`), fresh; None without one."""
    config = rest_bus_config(codec, rest_bus, node_faults)
    if config is None:
        return None
    assert config.dbc is not None, "rest_bus_config names the DBC"
    taken = own_messages(drive)
    ids = own_frame_ids(drive, codec)
    commands = (*drive.command_messages, *([drive.controller_status] if drive.controller_status else []))
    bus = build_rest_bus(config.dbc, config, taken, ids, commands)
    if not bus.nodes:
        raise ConfigError(f"{bus.describe()}: nothing to send (every message is the drive's or the ECU's, "
                          "left out, or without a cycle time; rest_bus.default_cycle_ms gives one)")
    return bus


def own_messages(drive: Drive) -> tuple[str, ...]:
    """The messages the drive's nodes and the ECU under test send: sensors, commands, statuses."""
    statuses = [m for m in (drive.plant_status, drive.controller_status) if m]
    return (*drive.sensor_messages, *drive.command_messages, *statuses)


def own_frame_ids(drive: Drive, codec: MatrixCodec) -> tuple[tuple[int, bool], ...]:
    """(frame ID, extended) of :func:`own_messages` on ``codec``."""
    return tuple((codec.by_name[name].frame_id, codec.by_name[name].is_extended_id) for name in own_messages(drive)
                 if name in codec.by_name)


#: Prefix of a rest-bus node's name among the run's nodes (a DBC node may be called ``plant``).
NODE_PREFIX = "rest:"


#: The name of a rest bus run as one node (:class:`~hydrahil.restbus.node.RestBusGroup`).
GROUP_NAME = "rest-bus"


def run_nodes_of(bus: RestBus, one_thread: bool = False) -> dict:
    """The rest bus's nodes by their name among the run's nodes (:data:`NODE_PREFIX` and the DBC's);
    ``one_thread``: all of them as one :class:`~hydrahil.restbus.node.RestBusGroup` (on the wall
    clock: one thread and one bus instead of one per node)."""
    if one_thread:
        return {GROUP_NAME: RestBusGroup(bus.nodes)}
    return {NODE_PREFIX + name: node for name, node in bus.nodes.items()}


def parse_node_fault(text: str) -> tuple[str, str]:
    """``NODE:KIND:START:DURATION[:options]`` (``--rest-bus-fault``) as (node, fault text)."""
    node, _, fault = text.partition(":")
    if not node or not fault:
        raise ConfigError(f"--rest-bus-fault {text!r}: expected NODE:KIND:START:DURATION[:name=value,...]")
    node_fault(fault, f"--rest-bus-fault {node}")
    return node, fault
