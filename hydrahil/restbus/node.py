"""A rest-bus node: sends the messages of one sending node of a DBC at their send types' times.

The node ticks at the greatest common divisor of its messages' times (whole ms) from
the start (its first tick at the start, ``phase_s`` 0); a message is due at the ticks
its :class:`~hydrahil.restbus.timing.Timing` names, counted in ticks, so in lockstep
every frame leaves exactly on its cycle (the tick index comes from the time, so ticks
a loaded host skips delay one frame, never the cycle). An on-change message goes once at
the start, then whenever its values change, at most every ``GenMsgDelayTime``; a
cyclic-if-active one only while a signal differs from its inactive value. A message's values are its start values,
overridden by constants, then by its hook, called at each tick the message may be sent
at; the frame is encoded only when its values changed or its protection counts
(counter, checksum, E2E), else the last payload goes again. The node's fault stages
(:mod:`hydrahil.faults`: drop, delay, ...) sit in its send path as on the contract's nodes.
"""
from __future__ import annotations

import math
from array import array
from collections.abc import Callable
from dataclasses import dataclass, field

import can

from hydrahil.bus.busload import frame_bits_worst_case
from hydrahil.bus.frame import Frame
from hydrahil.bus.node import Clock, Send, TickedNode, not_started
from hydrahil.errors import HookFailed
from hydrahil.restbus.protection import E2EEncoder, PlainEncoder
from hydrahil.restbus.timing import Timing

#: A message hook: ``hook(time [s], signals [DBC units]) -> signals``.
Hook = Callable[[float, dict], dict]


@dataclass
class RestMessage:
    """One message of a rest-bus node, with its timing, values, protection and hook.

    Attributes
    ----------
    values : dict
        Signal name -> value sent [DBC units]: start values and constants.
    inactive : dict
        Signal name -> inactive value [DBC units] (a cyclic-if-active message is sent
        while one differs).
    frames_sent : int
        Frames of this message handed to the bus.
    hook_error : str or None
        Why the hook failed (the message then keeps its last values).
    """

    name: str
    frame_id: int
    is_extended_id: bool
    is_fd: bool
    length: int
    timing: Timing
    encoder: PlainEncoder | E2EEncoder
    values: dict[str, float]
    inactive: dict[str, float] = field(default_factory=dict)
    hook: Hook | None = None
    frames_sent: int = 0
    hook_error: str | None = None

    @property
    def protected(self) -> bool:
        """Whether frames carry E2E protection."""
        return self.encoder.protected

    def counter_of(self, payload: bytes | bytearray) -> int:
        """The E2E alive counter of a payload (E2E messages only)."""
        assert isinstance(self.encoder, E2EEncoder), "only an E2E message carries an alive counter"
        return self.encoder.counter_of(payload)

    def protect(self, payload: bytearray, counter: int) -> None:
        """``counter`` and the CRC into ``payload`` (E2E messages only)."""
        assert isinstance(self.encoder, E2EEncoder), "only an E2E message carries a CRC"
        self.encoder.protect(payload, counter)


class RestBusNode(TickedNode):
    """The messages of one sending node of a DBC, sent as the DBC's attributes say.

    Parameters
    ----------
    name : str
        The DBC's node (``BU_``) name (``Vector__XXX`` for messages without a sender).
    messages : list of RestMessage
    """

    #: Frame faults (:mod:`hydrahil.faults.frames`) may act on its frames (:attr:`tx`).
    faultable_frames = True

    def __init__(self, name: str, messages: list[RestMessage]):
        self.name = self.label = name
        self.messages = messages
        self.tx = messages
        spans = [ms for m in messages for ms in m.timing.spans_ms()]
        self.period_s = (math.gcd(*spans) if spans else 100) * 1e-3
        self.phase_s = 0.0
        self.overruns = 0
        self.frames_sent = 0
        self.bits_sent = 0
        self.send_errors = 0
        self.ticks = 0
        self.t0 = 0.0
        #: Fault stages attached before ``start`` (``wrap_send``, ``before_tick``), as a contract node's.
        self.stages: list = []
        self._send: Send = not_started
        self.clock: Clock = not_started
        ticks = self.period_s
        self._plan = [(m, round(m.timing.start_delay_s / ticks), max(1, round(m.timing.cycle_s / ticks)),
                       round(m.timing.delay_s / ticks)) for m in messages]
        self._next = [start for _, start, _, _ in self._plan]
        self._last_sent: list[dict | None] = [None] * len(messages)
        self._last_tick = [-(1 << 62)] * len(messages)
        self._payloads: list[bytes | None] = [None] * len(messages)
        self._bits = [frame_bits_worst_case(m.length, m.is_extended_id, m.is_fd) for m in messages]
        self._recodes = [bool(m.encoder.written) or m.encoder.protected for m in messages]

    def start(self, now: float, send: Send, clock: Clock | None = None) -> None:
        """Begin at ``now`` [s], sending through ``send`` behind the fault stages."""
        self.t0 = now
        for stage in self.stages:
            send = stage.wrap_send(send)
        self._send = send
        self.clock = clock or (lambda: now)

    def on_frame(self, msg: can.Message, now: float) -> None:
        """A rest bus does not listen."""

    def on_tick(self, now: float) -> None:
        """Send the messages due at this tick."""
        for stage in self.stages:
            stage.before_tick(self, now)
        k = round((now - self.t0) / self.period_s)   # from the time: ticks the driver skipped count
        for i, (message, start, every, gap) in enumerate(self._plan):
            if k < start:
                continue
            timing = message.timing
            cyclic_due = (timing.cyclic or timing.if_active) and k >= self._next[i]
            if not (cyclic_due or timing.on_change):
                continue
            values = self._values(message, now)
            send = False
            if cyclic_due:
                self._next[i] += every * max(1, (k - self._next[i]) // every + 1)
                send = timing.cyclic or any(values[n] != v for n, v in message.inactive.items() if n in values)
            if not send and timing.on_change and values != self._last_sent[i] and k - self._last_tick[i] >= gap:
                send = True
            if send:
                self._emit(i, message, values, now, k)
        self.ticks += 1

    def _values(self, message: RestMessage, now: float) -> dict[str, float]:
        if message.hook is None or message.hook_error is not None:
            return message.values
        try:
            changed = message.hook(now - self.t0, dict(message.values))
            values = {**message.values, **{name: float(v) for name, v in changed.items()}}
        except Exception as exc:  # a user's hook: its failure is reported, the run goes on
            message.hook_error = f"{type(exc).__name__}: {exc}"
            return message.values
        unknown = set(values) - set(message.values)
        if unknown:
            message.hook_error = f"returned signals {', '.join(sorted(unknown))} that {message.name} does not have"
            return message.values
        return values

    def _emit(self, i: int, message: RestMessage, values: dict[str, float], now: float, k: int) -> None:
        payload = self._payloads[i]
        if payload is None or self._recodes[i] or values is not self._last_sent[i]:
            try:
                payload = self._payloads[i] = message.encoder.encode(values)
            except HookFailed as exc:
                message.hook_error = str(exc)
                return
        self._last_sent[i] = values
        self._last_tick[i] = k
        msg = Frame(now, message.frame_id, message.is_extended_id, False, False, None, len(payload), payload,
                    message.is_fd, True, False, False)
        message.frames_sent += 1
        self.frames_sent += 1
        self.bits_sent += self._bits[i]
        try:
            self._send(msg)
        except can.CanError:
            self.send_errors += 1

    def stop(self, now: float) -> None:
        """End of the run."""

    def duration_store(self) -> array:
        """Every tick's lateness [s]."""
        return array("d")

    def hook_errors(self) -> dict[str, str]:
        """Message name -> why its hook failed, for each that did."""
        return {m.name: m.hook_error for m in self.messages if m.hook_error is not None}


class RestBusGroup(TickedNode):
    """Every node of a rest bus as one node of the drivers: one thread and one bus on the wall clock.

    It ticks at the greatest common divisor of its members' periods and ticks each member
    at its own; the members keep their own frames, counts and fault stages.

    Parameters
    ----------
    members : dict
        Name -> :class:`RestBusNode`.
    """

    def __init__(self, members: dict[str, RestBusNode]):
        self.members = members
        periods_us = [round(node.period_s * 1e6) for node in members.values()]
        self.period_s = math.gcd(*periods_us) * 1e-6
        self.phase_s = 0.0
        self.overruns = 0
        self.ticks = 0
        self._every = [(node, max(1, round(node.period_s / self.period_s))) for node in members.values()]
        self._next = [0] * len(self._every)
        self.t0 = 0.0

    @property
    def frames_sent(self) -> int:
        """Frames the members handed to the bus."""
        return sum(node.frames_sent for node in self.members.values())

    @property
    def bits_sent(self) -> int:
        """Bits of those frames (worst-case stuffing)."""
        return sum(node.bits_sent for node in self.members.values())

    def on_frame(self, msg: can.Message, now: float) -> None:
        """A rest bus does not listen."""

    def start(self, now: float, send: Send, clock: Clock | None = None) -> None:
        """Start every member at ``now`` [s] on the one ``send``."""
        self.t0 = now
        for node in self.members.values():
            node.start(now, send, clock)

    def on_tick(self, now: float) -> None:
        """Tick the members due at this tick, or since the last one (ticks the driver skipped)."""
        k = round((now - self.t0) / self.period_s)
        for i, (node, every) in enumerate(self._every):
            if k >= self._next[i]:
                node.on_tick(now)
                self._next[i] = (k // every + 1) * every
        self.ticks += 1

    def stop(self, now: float) -> None:
        """End of the run for every member."""
        for node in self.members.values():
            node.stop(now)
