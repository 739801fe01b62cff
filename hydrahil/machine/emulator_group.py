"""Several nodes as one node of the drivers: one thread and one bus on the wall clock.

:class:`NodeGroup` ticks at its fastest member's period and ticks every member on its
own clock (its period, drift and phase: the member's due times, not the group's ticks).
Members whose first ticks would fall in the same group tick are moved by whole group
ticks inside their cycle (:func:`staggered_phases`), as ECUs on one bus are never in
phase, so that no tick of the group carries every member's work.
A frame a member sends goes to the bus and to every other member that accepts it (its
``accepts_frame(can_id, extended, remote)``, where it has one), as a bus delivers it to
all but its sender; a frame from the bus goes to every member that accepts it, except the group's own
frames coming back (a python-can ``udp_multicast`` bus hears its own transmissions): a
frame equal in identifier and data to one of the last :data:`ECHO_WINDOW` sent is taken
for that echo once.
"""
from __future__ import annotations

import math
from collections import Counter, deque
from collections.abc import Callable, Sequence

import can

from hydrahil.bus.node import Clock, Send, TickedNode, not_started

#: Frames sent whose echo the group still expects, at most.
ECHO_WINDOW = 256
#: Most group ticks over which :func:`staggered_phases` balances the members' ticks.
MAX_STAGGER_TICKS = 1000

Accepts = Callable[[int, bool, bool], bool]


def staggered_phases(periods: Sequence[float], phases: Sequence[float], tick_s: float) -> list[float]:
    """Phases [s] (first ticks after start) of members ticked by a group every ``tick_s`` [s].

    A member of period ``periods[i]`` [s] first ticks at the group tick
    ``ceil(phases[i] / tick_s)``; one whose period spans several group ticks is moved by the
    fewest whole ticks (inside its cycle) that put it in the group ticks least taken by the
    members before it, counted over the cycles' common multiple. A member kept in place keeps
    its phase exactly; a moved one keeps its offset inside the tick. Members of one tick's
    period (they take every tick) keep theirs.
    """
    counts = [max(round(period / tick_s), 1) for period in periods]
    span = 1
    for count in counts:
        if count > 1 and math.lcm(span, count) <= MAX_STAGGER_TICKS:
            span = math.lcm(span, count)
    load = [0] * span
    staggered = list(phases)
    for i, (count, phase) in enumerate(zip(counts, phases, strict=True)):
        if count == 1 or span % count:
            continue
        first = math.ceil(phase / tick_s - 1e-9)
        taken = [sum(load[(first + shift + m * count) % span] for m in range(span // count))
                 for shift in range(count)]
        shift = taken.index(min(taken))
        for m in range(span // count):
            load[(first + shift + m * count) % span] += 1
        moved = phase + shift * tick_s
        staggered[i] = moved if moved <= periods[i] + 1e-12 else moved - count * tick_s
    return staggered


class NodeGroup(TickedNode):
    """The ``members`` (name -> node) as one node.

    Parameters
    ----------
    members : dict
        Name -> :class:`~hydrahil.bus.node.TickedNode`.
    stagger : bool
        Move members out of each other's group ticks (:func:`staggered_phases`).
    filter_frames : bool
        Hand a member only the frames its ``accepts_frame`` accepts.
    """

    def __init__(self, members: dict[str, TickedNode], stagger: bool = True, filter_frames: bool = True):
        self.members = members
        self.period_s = min(node.period_s for node in members.values())
        self.phase_s: float | None = 0.0
        self.frame_due: float | None = None
        self.overruns = 0
        self.send_errors = 0
        self.skipped_ticks = 0
        self._nodes = list(members.values())
        self._accepts: list[Accepts | None] = [getattr(node, "accepts_frame", None) if filter_frames else None
                                              for node in self._nodes]
        self.stagger = stagger
        self._due = [0.0] * len(self._nodes)
        self._pending: list[tuple[int, can.Message]] = []
        self._send: Send = not_started
        self._sent: deque[tuple[int, bytes]] = deque()
        self._unechoed: Counter[tuple[int, bytes]] = Counter()
        self.echoes_dropped = 0

    def start(self, now: float, send: Send, clock: Clock | None = None) -> None:
        """Start every member at ``now`` [s]; each first ticks after its own phase."""
        self._send = send
        phases = [node.period_s if node.phase_s is None else node.phase_s for node in self._nodes]
        if self.stagger:
            phases = staggered_phases([node.period_s for node in self._nodes], phases, self.period_s)
        for i, node in enumerate(self._nodes):
            self._due[i] = now + phases[i]
            node.start(now, self._sender(i), clock)
        self._flush(now)

    def _sender(self, index: int) -> Send:
        def send(msg: can.Message) -> None:
            self._send(msg)
            self._pending.append((index, msg))
            key = (msg.arbitration_id, bytes(msg.data))
            self._sent.append(key)
            self._unechoed[key] += 1
            if len(self._sent) > ECHO_WINDOW:
                self._forget(self._sent.popleft())
        return send

    def _forget(self, key: tuple[int, bytes]) -> None:
        self._unechoed[key] -= 1
        if self._unechoed[key] <= 0:
            del self._unechoed[key]

    def on_frame(self, msg: can.Message, now: float) -> None:
        """A frame from the bus, to every member that accepts it (the group's own coming back: dropped)."""
        key = (msg.arbitration_id, bytes(msg.data))
        if key in self._unechoed:
            self._forget(key)
            self._sent.remove(key)
            self.echoes_dropped += 1
            return
        self._deliver(msg, now, -1)
        self._flush(now)

    def _deliver(self, msg: can.Message, now: float, sender: int) -> None:
        """``msg`` to every member but ``sender`` (an index; -1: none) that accepts it."""
        can_id, extended, remote = msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame
        for i, (node, accepts) in enumerate(zip(self._nodes, self._accepts, strict=True)):
            if i != sender and (accepts is None or accepts(can_id, extended, remote)):
                node.on_frame(msg, now)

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
            self._deliver(msg, now, sender)

    def stop(self, now: float) -> None:
        """End of the run for every member."""
        for node in self._nodes:
            node.stop(now)

    def on_send_error(self, exc: Exception) -> None:
        """A frame the bus refused: counted."""
        self.send_errors += 1
