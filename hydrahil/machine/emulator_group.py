"""Several nodes as one node of the drivers: one thread and one bus on the wall clock.

:class:`NodeGroup` ticks at its fastest member's period and ticks every member on its
own clock (its period, drift and phase: the member's due times, not the group's ticks).
A frame a member sends goes to the bus and to every other member, as a bus delivers it
to all but its sender; a frame from the bus goes to every member.
"""
from __future__ import annotations

import can

from hydrahil.bus.node import Clock, Send, TickedNode, not_started


class NodeGroup(TickedNode):
    """The ``members`` (name -> node) as one node.

    Parameters
    ----------
    members : dict
        Name -> :class:`~hydrahil.bus.node.TickedNode`.
    """

    def __init__(self, members: dict[str, TickedNode]):
        self.members = members
        self.period_s = min(node.period_s for node in members.values())
        self.phase_s: float | None = 0.0
        self.frame_due: float | None = None
        self.overruns = 0
        self.send_errors = 0
        self.skipped_ticks = 0
        self._nodes = list(members.values())
        self._due = [0.0] * len(self._nodes)
        self._pending: list[tuple[int, can.Message]] = []
        self._send: Send = not_started

    def start(self, now: float, send: Send, clock: Clock | None = None) -> None:
        """Start every member at ``now`` [s]; each first ticks after its own phase."""
        self._send = send
        for i, node in enumerate(self._nodes):
            phase = node.phase_s
            self._due[i] = now + (node.period_s if phase is None else phase)
            node.start(now, self._sender(i), clock)
        self._flush(now)

    def _sender(self, index: int) -> Send:
        def send(msg: can.Message) -> None:
            self._send(msg)
            self._pending.append((index, msg))
        return send

    def on_frame(self, msg: can.Message, now: float) -> None:
        """A frame from the bus, to every member."""
        for node in self._nodes:
            node.on_frame(msg, now)
        self._flush(now)

    def on_tick(self, now: float) -> None:
        """Tick each member whose own tick is due (once, counting ticks the driver skipped)."""
        for i, node in enumerate(self._nodes):
            due = self._due[i]
            if due <= now + 1e-9:
                node.on_tick(due if now - due < node.period_s else now)
                due += node.period_s
                if due <= now:
                    skipped = int((now - due) // node.period_s) + 1
                    self.skipped_ticks += skipped
                    due += skipped * node.period_s
                self._due[i] = due
                self._flush(now)

    def _flush(self, now: float) -> None:
        while self._pending:
            sender, msg = self._pending.pop(0)
            for i, node in enumerate(self._nodes):
                if i != sender:
                    node.on_frame(msg, now)

    def stop(self, now: float) -> None:
        """End of the run for every member."""
        for node in self._nodes:
            node.stop(now)

    def on_send_error(self, exc: Exception) -> None:
        """A frame the bus refused: counted."""
        self.send_errors += 1
