"""The faults of one node, switched on and off at its ticks: a node stage.

A fault's window opens at the node's first tick at or after its start and closes at
the first tick at or after its end (it is open for at least one tick). Attached to a
node before it starts (``node.stages``), the injector wraps the node's ``send`` so
frame faults see every transmitted frame, filters the sensor readings of a plant node
and opens and closes plant faults.
"""
from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from typing import Protocol

import can

from hydrahil.bus.node import Send, not_started
from hydrahil.faults.base import Effect, FaultedNode

#: Times this little before a window edge count as the edge [s].
EDGE_TOLERANCE_S = 1e-9


class WindowWatcher(Protocol):
    """Told when each window opens and closes (:class:`~hydrahil.faults.reactions.ReactionMonitor`)."""

    def on_open(self, effect: Effect, node: FaultedNode, now: float) -> None: ...

    def on_close(self, effect: Effect, node: FaultedNode, now: float) -> None: ...


class FaultInjector:
    """Opens and closes the windows of ``effects`` on ``node``.

    Parameters
    ----------
    node : PlantNode, ControllerNode or FloodingNode
    effects : list of Effect
        Checked against ``node`` here (:class:`ConfigError` before any run).
    monitor : WindowWatcher, optional
        Told when each window opens and closes.

    Attributes
    ----------
    forwarded : int
        Frames handed on to the bus (after the frame faults).
    """

    def __init__(self, node: FaultedNode, effects: Iterable[Effect] = (), monitor: WindowWatcher | None = None) -> None:
        self.node = node
        self.monitor = monitor
        self.effects: list[Effect] = []
        self._pending: deque = deque()
        self._open: list = []
        self._sending: list = []     # frame faults open or still holding frames back
        self._sensing: list = []     # open sensor faults
        self._flooding: list = []    # open floods
        self._inner: Send = not_started   # the bus's send, from wrap_send
        self.forwarded = 0
        for effect in effects:
            effect.bind(node)
            self.effects.append(effect)
        self._pending = deque(sorted(self.effects, key=lambda e: e.spec.start_s))

    # -- node stage --------------------------------------------------------------

    def wrap_send(self, send: Send) -> Send:
        """The node's ``send`` with the frame faults in front of ``send``."""
        self._inner = send
        return self._send

    def before_tick(self, node: FaultedNode, now: float) -> None:
        """Close ended windows, open due ones, release held frames, flood."""
        t = now - node.t0
        for effect in [e for e in self._open if t >= e.spec.end_s - EDGE_TOLERANCE_S]:
            self._close(effect, node, now)
        while self._pending and self._pending[0].spec.start_s <= t + EDGE_TOLERANCE_S:
            effect = self._pending.popleft()
            effect.activate(node, t)
            self._open.append(effect)
            self._enlist(effect)
            if self.monitor is not None:
                self.monitor.on_open(effect, node, now)
        self._release(t)
        self._sending = [e for e in self._sending if e.active or e.busy]
        for effect in self._flooding:
            for msg in effect.frames(t):
                msg.timestamp = now
                self._forward(msg)

    def filter_sensors(self, signals: dict, now: float) -> dict:
        """Readings of a plant node after the open sensor faults."""
        if not self._sensing:
            return signals
        signals = dict(signals)
        t = now - self.node.t0
        for effect in self._sensing:
            signals = effect.filter(signals, t)
        return signals

    def add(self, effect: Effect) -> None:
        """Schedule ``effect`` while the node runs (bound to it here: :class:`ConfigError` if it
        does not fit); its window opens at the first tick at or after its start."""
        effect.bind(self.node)
        self.effects.append(effect)
        self._pending = deque(sorted([*self._pending, effect], key=lambda e: e.spec.start_s))

    def clear(self, node: FaultedNode, now: float) -> int:
        """Close every open window at ``now`` [s] and drop those not yet open; how many were open."""
        opened = list(self._open)
        for effect in opened:
            self._close(effect, node, now)
        self._pending.clear()
        return len(opened)

    # -- internals ---------------------------------------------------------------

    def _close(self, effect: Effect, node: FaultedNode, now: float) -> None:
        self._open.remove(effect)
        effect.deactivate(node, now - node.t0)
        self._unlist(effect)
        if self.monitor is not None:
            self.monitor.on_close(effect, node, now)

    def _send(self, msg: can.Message) -> None:
        if not self._sending:
            self._forward(msg)
            return
        t = msg.timestamp - self.node.t0
        self._release(t)  # frames held back and due go first (a sender between its ticks)
        frames = [msg]
        for effect in self._sending:
            frames = [out for frame in frames for out in effect.apply(frame, t)]
        for frame in frames:
            self._forward(frame)

    def _release(self, t: float) -> None:
        for effect in self._sending:
            if hasattr(effect, "release"):
                for msg in effect.release(t):
                    self._forward(msg)

    def _forward(self, msg: can.Message) -> None:
        self._inner(msg)
        self.forwarded += 1

    def _enlist(self, effect: Effect) -> None:
        lists = {"frame": self._sending, "sensor": self._sensing, "flood": self._flooding}
        group = lists.get(effect.stage)
        if group is not None and effect not in group:
            group.append(effect)

    def _unlist(self, effect: Effect) -> None:
        for group in (self._sensing, self._flooding):
            if effect in group:
                group.remove(effect)

    # -- accounting --------------------------------------------------------------

    def withheld(self) -> int:
        """Frames the node sent that its faults kept off the bus (dropped, refused, still held)."""
        return sum(e.frames_withheld for e in self.effects)

    def added(self) -> int:
        """Frames the faults put on the bus beyond the node's own (copies, flood)."""
        return sum(e.frames_added for e in self.effects)
