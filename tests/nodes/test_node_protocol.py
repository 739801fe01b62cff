"""Every node class of hydrahil declares the drivers' node interface (TickedNode)."""
from __future__ import annotations

import importlib
import inspect
import pkgutil

import hydrahil
from hydrahil.bus.node import TickedNode


def _node_classes():
    """Classes of hydrahil's modules that define a tick (``on_tick``) and can be started: the
    nodes drivers run."""
    found = {}
    for info in pkgutil.walk_packages(hydrahil.__path__, "hydrahil."):
        if info.name.endswith("__main__"):
            continue
        module = importlib.import_module(info.name)
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if cls.__module__ == module.__name__ and "on_tick" in vars(cls) and hasattr(cls, "start"):
                found[f"{cls.__module__}.{cls.__qualname__}"] = cls
    return found


def test_every_node_class_declares_the_node_interface():
    classes = _node_classes()
    assert {"hydrahil.nodes.plant_node.PlantNode", "hydrahil.nodes.controller_node.ControllerNode",
            "hydrahil.faults.flood.FloodingNode", "hydrahil.bus.j1939.ClaimingNode",
            "hydrahil.devices.config_exchange.DeviceTap", "hydrahil.devices.canopen_slave.CanopenSlave",
            "hydrahil.devices.canopen_master.CanopenMaster"} <= set(classes)
    undeclared = [name for name, cls in classes.items() if TickedNode not in cls.__mro__]
    assert not undeclared, f"node classes without TickedNode: {undeclared}"


def test_a_wrapped_node_shows_the_wrapped_nodes_timing():
    """A J1939 claim and a configuration tap pass the node's period, phase and overruns through."""
    from hydrahil.bus.j1939 import ClaimingNode
    from hydrahil.devices.config_exchange import DirectExchange
    from hydrahil.nodes.factory import build_plant_node

    plant = build_plant_node("valve-cylinder-j1939", record=False)
    plant.phase_s = 0.25e-3
    claiming = ClaimingNode(plant)
    assert (claiming.period_s, claiming.phase_s, claiming.frame_due) == (plant.period_s, 0.25e-3, None)
    claiming.overruns = 3
    assert plant.overruns == 3
    tap = DirectExchange().attach({"plant": plant})["plant"]
    assert (tap.period_s, tap.phase_s, tap.overruns) == (plant.period_s, 0.25e-3, 3)
    tap.overruns = 4
    assert plant.overruns == 4
