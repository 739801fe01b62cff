"""A babbling node: back-to-back frames at a high-priority ID for the length of its window.

In lockstep it is a node of its own on the modelled link, where ID 0 wins every
arbitration and starves the loop once it asks for the whole bus. Embedded in a plant
node (real time) it sends through the plant's interface: receivers must ignore it, but
a python-can ``virtual`` bus has no arbitration to lose.
"""
from __future__ import annotations

import math
from collections.abc import Iterable

import can

from hydrahil.bus.link import frame_time
from hydrahil.bus.node import Clock, Send, TickedNode
from hydrahil.faults.base import Effect, EffectSpec
from hydrahil.faults.injector import FaultInjector, WindowWatcher

#: Bit rate the flood is sized for when the bus has none [bit/s].
NOMINAL_BITRATE = 1_000_000
FLOOD_PAYLOAD = bytes(8)


class Flood(Effect):
    """Frames of 8 zero bytes at ``id``, at least ``load`` of the bus per tick.

    Parameters
    ----------
    spec : FaultSpec
    bitrate : float or None
        Bit rate of the bus [bit/s] (None: :data:`NOMINAL_BITRATE`).
    period_s : float
        Tick of the node that sends the flood [s].
    """

    stage = "flood"

    def __init__(self, spec: EffectSpec, bitrate: float | None = None, period_s: float = 1e-3) -> None:
        super().__init__(spec)
        self.frame = can.Message(arbitration_id=spec["id"], is_extended_id=False, data=FLOOD_PAYLOAD)
        per_frame = frame_time(self.frame, bitrate or NOMINAL_BITRATE)
        self.per_tick = max(1, math.ceil(spec["load"] * period_s / per_frame))
        if spec["load"] >= 1.0 and self.per_tick * per_frame <= period_s:
            self.per_tick += 1  # more than the tick holds: the flood never runs dry
        self.sent = 0

    @classmethod
    def build(cls, spec, bitrate=None, period_s=1e-3):
        return cls(spec, bitrate, period_s)

    @property
    def frames_added(self):
        return self.sent

    def frames(self, t: float) -> list[can.Message]:
        """The frames of the tick at node time ``t`` [s]."""
        self.mark(t)
        self.sent += self.per_tick
        return [can.Message(arbitration_id=self.frame.arbitration_id, is_extended_id=False,
                            data=FLOOD_PAYLOAD) for _ in range(self.per_tick)]


class FloodingNode(TickedNode):
    """A node that only floods, for :func:`~hydrahil.runtime.lockstep.drive_nodes`.

    Parameters
    ----------
    specs : list of FaultSpec
        ``flood`` faults; the node sends each one's frames while its window is open.
    bitrate : float or None
        Bit rate of the link [bit/s].
    period_s : float
        Its tick [s].
    monitor : WindowWatcher, optional
        Told when each window opens and closes.
    """

    def __init__(self, specs: Iterable[EffectSpec], bitrate: float | None, period_s: float = 1e-3,
                 monitor: WindowWatcher | None = None) -> None:
        self.period_s = period_s
        self.injector = FaultInjector(self, [Flood(spec, bitrate, period_s) for spec in specs], monitor)
        self.t0 = 0.0
        self.ticks = 0
        self.overruns = 0

    @property
    def frames_sent(self) -> int:
        return self.injector.added()

    def start(self, now: float, send: Send, clock: Clock | None = None) -> None:
        self.t0 = now
        self.injector.wrap_send(send)

    def on_frame(self, msg: can.Message, now: float) -> None:
        """Heard frames are ignored."""

    def on_tick(self, now: float) -> None:
        self.injector.before_tick(self, now)  # floods while a window is open
        self.ticks += 1

    def stop(self, now: float) -> None:
        """End of the run."""
