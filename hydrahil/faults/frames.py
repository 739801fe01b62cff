"""Frame faults: what a node transmits is lost, delayed, doubled, mangled or refused.

They sit in the node's send path (a wrapper around the ``send`` the runtime gives the
node), so they act the same in lockstep and in real time. A frame a fault withholds
never reaches the bus; a frame it mangles goes out mangled for the receivers' E2E
checks to catch.
"""
from __future__ import annotations

import copy
import errno
import random
from collections import deque
from typing import Protocol, cast

import can

from hydrahil.faults.base import Effect, FaultedNode
from hydrahil.faults.sensor import require_sensor_signal
from hydrahil.matrix.codec import MessageCodec
from hydrahil.matrix.e2e_profiles import COUNTER_MODULO
from hydrahil.nodes.controller_node import ControllerNode
from hydrahil.nodes.plant_node import PlantNode


class FrameSender(Protocol):
    """A node whose frames a frame fault hits: the codecs of what it sends (a contract node, a rest-bus node)."""

    tx: list


#: Frames count as due this little before their release time [s].
RELEASE_TOLERANCE_S = 1e-9


def with_data(msg: can.Message, data: bytes) -> can.Message:
    """A copy of ``msg`` carrying ``data`` (DLC from its length)."""
    return can.Message(arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id,
                       is_fd=msg.is_fd, data=data, timestamp=msg.timestamp)


class FrameFault(Effect):
    """Acts on the frames of the sender's messages (all, or the one named by ``message``).

    ``hit(msg, t)`` returns the frames that go out instead of ``msg`` (none, one or more).
    """

    stage = "frame"
    #: The messages it hits by frame ID, set by :meth:`bind`.
    codecs: dict[int, MessageCodec]

    def bind(self, node: FaultedNode) -> None:
        contract = isinstance(node, (PlantNode, ControllerNode))
        if not contract and not getattr(node, "faultable_frames", False):
            raise self.refuse(f"acts on the frames of a plant or controller node, not of a {type(node).__name__}")
        sent = {codec.name: codec for codec in cast("FrameSender", node).tx}
        name = self.spec.options.get("message")
        if name is not None and name not in sent:
            sender = (f"{node.drive.name} {self.spec.options.get('sender', 'plant')}"
                      if isinstance(node, (PlantNode, ControllerNode)) else getattr(node, "label", "the node"))
            raise self.refuse(f"{sender} sends no message {name!r}; it sends: {', '.join(sent)}")
        self.codecs = {c.frame_id: c for c in sent.values() if name is None or c.name == name}

    def apply(self, msg: can.Message, t: float) -> list[can.Message]:
        """The frames sent for ``msg`` at node time ``t`` [s]."""
        if msg.arbitration_id not in self.codecs:
            return [msg]
        self.mark(t)
        return self.hit(msg, t)

    def hit(self, msg: can.Message, t: float) -> list[can.Message]:
        raise NotImplementedError


class Drop(FrameFault):
    """Each frame is lost with probability ``rate`` (seeded); ``withheld`` counts them."""

    def __init__(self, spec):
        super().__init__(spec)
        self.rate = spec.options.get("rate", 1.0)
        self.draws = random.Random(spec.options.get("seed", 0))
        self.withheld = 0

    def hit(self, msg, t):
        if self.rate >= 1.0 or self.draws.random() < self.rate:
            self.withheld += 1
            return []
        return [msg]

    @property
    def frames_withheld(self):
        return self.withheld


class Dropout(Drop):
    """Sensor dropout: the message carrying ``signal`` is not sent while active."""

    def bind(self, node):
        carrier = require_sensor_signal(self, node, self.spec["signal"])
        self.codecs = {carrier.frame_id: carrier}


class Delay(FrameFault):
    """Frames leave ``ms`` late and in order: later frames of the same messages queue behind.

    Held frames are released at the sender's first tick at or after their due time
    (or at its first send after it, for a sender that sends between its ticks).
    """

    def __init__(self, spec):
        super().__init__(spec)
        self.queue: deque = deque()

    def apply(self, msg, t):
        if msg.arbitration_id not in self.codecs:
            return [msg]
        if self.active:
            self.mark(t)
            due = t + self.spec["ms"] * 1e-3
        elif self.queue:
            due = t  # the window has closed: behind the frames still held back
        else:
            return [msg]
        self.queue.append((max(due, self.queue[-1][0]) if self.queue else due, msg))
        return []

    def release(self, t: float) -> list[can.Message]:
        """Frames due by node time ``t`` [s], oldest first."""
        out = []
        while self.queue and self.queue[0][0] <= t + RELEASE_TOLERANCE_S:
            out.append(self.queue.popleft()[1])
        return out

    @property
    def busy(self):
        return bool(self.queue)

    @property
    def frames_withheld(self):
        return len(self.queue)


class Duplicate(FrameFault):
    """Every frame goes out twice; ``extra`` counts the copies."""

    def __init__(self, spec):
        super().__init__(spec)
        self.extra = 0

    def hit(self, msg, t):
        self.extra += 1
        return [msg, copy.copy(msg)]

    @property
    def frames_added(self):
        return self.extra


class FreezeCounter(FrameFault):
    """The alive counter stays at the value of the last frame before the fault (CRC recomputed)."""

    def activate(self, node, t):
        super().activate(node, t)
        self.frozen: dict[int, int] = {}

    def hit(self, msg, t):
        codec = self.codecs[msg.arbitration_id]
        counter = self.frozen.setdefault(msg.arbitration_id,
                                         (codec.counter_of(msg.data) - 1) % COUNTER_MODULO[codec.profile])
        payload = bytearray(msg.data)
        codec.protect(payload, counter)
        return [with_data(msg, bytes(payload))]


class BadCrc(FrameFault):
    """The CRC byte is inverted."""

    def hit(self, msg, t):
        payload = bytearray(msg.data)
        payload[0] ^= 0xFF
        return [with_data(msg, bytes(payload))]


class WrongDlc(FrameFault):
    """Frames carry ``dlc`` data bytes (cut or zero-padded; default one fewer than the DBC length)."""

    def bind(self, node):
        super().bind(node)
        dlc = self.spec["dlc"]
        if dlc is not None and all(c.length == dlc for c in self.codecs.values()):
            raise self.refuse(f"dlc {dlc} is the DBC length of every frame it hits: nothing would change")

    def hit(self, msg, t):
        dlc = self.spec["dlc"]
        if dlc is None:
            dlc = len(msg.data) - 1
        data = bytes(msg.data[:dlc]).ljust(dlc, b"\0")
        return [with_data(msg, data)]


class BusOff(FrameFault):
    """The interface refuses every frame with python-can's ``CanOperationError``."""

    def bind(self, node):
        self.codecs = {c.frame_id: c for c in node.tx}
        self.withheld = 0

    def hit(self, msg, t):
        self.withheld += 1
        if self.spec["error"] == "enobufs":
            raise can.CanOperationError("Transmit buffer full (ENOBUFS)", error_code=errno.ENOBUFS)
        raise can.CanOperationError("Bus-off: the controller left the bus")

    @property
    def frames_withheld(self):
        return self.withheld
