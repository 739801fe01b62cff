"""Faults put into a loop: injectors on the nodes, flooding nodes, the reaction monitor.

:class:`FaultSession` attaches one :class:`FaultInjector` to the plant and one to the
controller (when there is one), adds a flooding node for the ``flood`` faults of
lockstep runs (in real time the plant floods from its own interface), and keeps the count of
frames from each node's send to the bus and to the recording.
"""
from __future__ import annotations

import math
from collections.abc import Iterable

import can

from hydrahil.bus.j1939 import ClaimingNode
from hydrahil.bus.link import CanLink
from hydrahil.bus.node import TickedNode
from hydrahil.errors import ConfigError
from hydrahil.faults.effects import make_effect
from hydrahil.faults.flood import FloodingNode
from hydrahil.faults.injector import FaultInjector
from hydrahil.faults.reactions import ReactionMonitor
from hydrahil.faults.spec import FaultSpec
from hydrahil.nodes.controller_node import ControllerNode
from hydrahil.nodes.plant_node import PlantNode
from hydrahil.runtime.lockstep import LOG_NODE


class CountingListener:
    """Forwards frames to a python-can listener (or none) and counts them."""

    def __init__(self, listener: can.Listener | None = None) -> None:
        self.listener = listener
        self.count = 0

    def on_message_received(self, msg: can.Message) -> None:
        self.count += 1
        if self.listener is not None:
            self.listener.on_message_received(msg)


class FaultSession:
    """``specs`` attached to ``plant`` and ``controller`` (None: the controller is elsewhere).

    Parameters
    ----------
    plant : PlantNode
    controller : ControllerNode or None
    specs : list of FaultSpec
    bitrate : float or None
        Bit rate of the bus [bit/s], for sizing floods; None for an ideal link.
    lockstep : bool
        Floods come from a node of their own (a modelled link); otherwise the plant floods.
    slack_cycles : float
        Cycles allowed beyond each reaction bound (see :class:`ReactionMonitor`).
    """

    def __init__(self, plant: PlantNode | ClaimingNode, controller: ControllerNode | ClaimingNode | None,
                 specs: Iterable[FaultSpec],
                 bitrate: float | None = 1_000_000, lockstep: bool = True, slack_cycles: float = 0.0) -> None:
        self.plant, self.controller = plant, controller
        self.specs = list(specs)
        self.monitor = ReactionMonitor(plant, controller, slack_cycles, arbitrated=lockstep and bitrate is not None)
        floods = [spec for spec in self.specs if spec.family == "flood" and lockstep]
        self.flooder = FloodingNode(floods, bitrate, plant.period_s, self.monitor) if floods else None
        plant_effects, controller_effects = [], []
        for spec in self.specs:
            if spec.family == "flood" and lockstep:
                continue  # sent by the flooding node
            if spec.family == "frame" and spec["sender"] == "controller":
                if controller is None:
                    raise ConfigError(f"fault {spec.text}: hits the controller, which this run does not include")
                controller_effects.append(make_effect(spec))
            else:
                plant_effects.append(make_effect(spec, bitrate, plant.period_s))
        self.injectors = {"plant": FaultInjector(plant, plant_effects, self.monitor)}
        plant.stages += [self.injectors["plant"], self.monitor]
        if controller is not None:
            self.injectors["controller"] = FaultInjector(controller, controller_effects, self.monitor)
            controller.stages.append(self.injectors["controller"])

    def nodes(self) -> dict[str, TickedNode]:
        """Every node of the run by name, for :func:`~hydrahil.runtime.lockstep.drive_nodes`."""
        nodes: dict[str, TickedNode] = {"plant": self.plant}
        if self.controller is not None:
            nodes["controller"] = self.controller
        if self.flooder is not None:
            nodes["flood"] = self.flooder
        return nodes

    def recording(self, logger: can.Listener | None = None) -> CountingListener:
        """The listener a lockstep run records through (forwarding to ``logger``): its count is the
        ``recorded`` of :meth:`frame_accounting`."""
        self.recorded = CountingListener(logger)
        return self.recorded

    def finish_lockstep(self, link: CanLink, duration: float) -> None:
        """After a lockstep run of :meth:`nodes` on ``link`` recorded through :meth:`recording`:
        record the frames still in flight and judge the reactions still pending at ``duration`` [s]."""
        for delivery in link.advance(math.inf):
            if delivery.receiver == LOG_NODE:
                self.recorded.on_message_received(delivery.msg)
        self.finish(duration)

    def finish(self, now: float) -> None:
        """Judge the reactions still pending at the end of the run (``now`` on the plant's clock [s])."""
        self.monitor.finish(now)

    def frame_accounting(self, link: CanLink | None = None) -> dict:
        """Frames from the nodes' sends to the bus (and, after a run recorded through :meth:`recording`,
        the recording).

        ``sent`` is what the nodes tried to send; ``withheld`` what faults kept back
        (dropped, refused by the interface, still delayed); ``added`` what faults put
        on the bus beyond that (copies, floods); ``to_bus`` what reached the link or
        bus. With a modelled link, ``to_bus`` equals the frames it carried plus those
        refused by full transmit queues, and ``recorded`` the frames it carried minus
        those it dropped.
        """
        nodes = [self.plant] + ([self.controller] if self.controller is not None else [])
        injectors = [*self.injectors.values(), *([self.flooder.injector] if self.flooder else [])]
        sent = sum(node.frames_sent for node in nodes)
        withheld = sum(i.withheld() for i in injectors)
        added = sum(i.added() for i in injectors)
        to_bus = sum(i.forwarded for i in injectors)
        counts = {"sent": sent, "withheld": withheld, "added": added, "to_bus": to_bus,
                  "balanced": sent - withheld + added == to_bus}
        if link is not None:
            # The run's own nodes against what their injectors forwarded; nodes beside them (a
            # rest bus, a replay) send past the faults, and only the recording counts them too.
            own = self.nodes()
            carried = sum(n for name, n in link.sent.items() if name in own)
            overflow = sum(n for name, n in link.overflowed.items() if name in own)
            on_wire = sum(n for name, n in link.sent.items() if name != LOG_NODE)
            counts.update(carried=carried, queue_overflow=overflow, link_dropped=link.dropped,
                          balanced=counts["balanced"] and to_bus == carried + overflow)
            if on_wire != carried:
                counts["carried_beside"] = on_wire - carried
            if hasattr(self, "recorded"):
                counts["recorded"] = self.recorded.count
                counts["balanced"] = counts["balanced"] and self.recorded.count == on_wire - link.dropped
        return counts

    def summary(self, link: CanLink | None = None) -> dict:
        """Faults, reactions and frame accounting for a run summary."""
        return {"faults": [spec.text for spec in self.specs], **self.monitor.summary(),
                "frames": self.frame_accounting(link)}
