"""What plant and controller nodes share: codec binding, E2E inbox, cyclic sending."""
from __future__ import annotations

import math
from array import array

import can

from hydrahil.bus.busload import frame_bits_worst_case
from hydrahil.bus.frame import Frame
from hydrahil.bus.node import Clock, Send, TickedNode, not_started
from hydrahil.errors import ConfigError
from hydrahil.matrix.codec import FrameInbox, MatrixCodec, MessageCodec
from hydrahil.matrix.e2e import REJECTED_COUNT_LIMIT, SHORT_COUNT_LIMIT, Verdict
from hydrahil.metrics.streaming import DurationHistogram

_CRC, _LENGTH, _REPEATED = Verdict.CRC, Verdict.LENGTH, Verdict.REPEATED
_WRONG_SEQUENCE, _SYNC = Verdict.WRONG_SEQUENCE, Verdict.SYNC


def base_period(codecs: list[MessageCodec]) -> float:
    """Greatest common divisor of the cycle times of ``codecs`` [s] (whole microseconds)."""
    cycles_us = [round(c.cycle_s * 1e6) for c in codecs if c.cycle_s > 0]
    if not cycles_us:
        raise ConfigError("no cyclic message to schedule (GenMsgCycleTime missing)")
    return math.gcd(*cycles_us) / 1e6


class Node(TickedNode):
    """A CAN node clocked by ticks (:class:`~hydrahil.bus.node.TickedNode`) that speaks a DBC matrix.

    Parameters
    ----------
    codec : MatrixCodec
    tx : list of str
        Messages this node sends cyclically at their DBC cycle times.
    rx : list of str
        Messages this node listens to (E2E checked, counted when rejected).
    period_s : float, optional
        Tick period [s]; by default the GCD of the sent messages' cycle times.
    """

    #: Keep every duration (tick lateness, round trips); else count them in bins.
    record: bool = True

    def __init__(self, codec: MatrixCodec, tx: list[str], rx: list[str], period_s: float | None = None):
        self.codec = codec
        self.tx = [codec.by_name[name] for name in tx]
        self.rx = [codec.by_name[name] for name in rx]
        self.inbox = FrameInbox(self.rx)
        self.period_s = period_s or base_period(self.tx)
        self.every = {c.name: max(1, round(c.cycle_s / self.period_s)) for c in self.tx}
        self.send_errors = 0
        self.frames_sent = 0
        self.bits_sent = 0
        self._bits = {c.frame_id: frame_bits_worst_case(c.length, c.is_extended_id, c.is_fd)
                      for c in self.tx}
        self.ticks = 0
        self._send: Send = not_started
        #: The present time [s] on the run's time base, once started.
        self.clock: Clock = not_started
        self.t0 = 0.0
        self.overruns = 0
        #: Stages in this node's path, attached before ``start`` (see :mod:`hydrahil.faults`):
        #: ``wrap_send(send)``, ``before_tick(node, now)``, ``filter_sensors(signals, now)``.
        self.stages: list = []

    def duration_store(self) -> array | DurationHistogram:
        """A store of durations [s] (tick lateness, round trips): every one kept while the
        node records its trace, else counted in bins (constant memory)."""
        return array("d") if self.record else DurationHistogram()

    def start(self, now: float, send: Send, clock: Clock | None = None) -> None:
        """Begin at time ``now`` [s], sending through ``send(can.Message)``.

        ``clock()`` returns the present time [s] on the same time base (default: ``now``).
        """
        self.t0 = now
        for stage in self.stages:
            send = stage.wrap_send(send)
        self._send = send
        self.clock = clock or (lambda: now)

    def run_stages(self, now: float) -> None:
        """Let the attached stages act at the start of the tick at ``now`` [s]."""
        for stage in self.stages:
            stage.before_tick(self, now)

    def stop(self, now: float) -> None:
        """End of the run at ``now`` [s]."""

    def due(self, name: str) -> bool:
        """Whether message ``name`` is due at the current tick."""
        return self.ticks % self.every[name] == 0

    def emit(self, codec: MessageCodec, values: dict[str, float], now: float) -> None:
        """Encode, protect and send one message stamped ``now``."""
        self.transmit(self.frame(codec, values, now))

    def frame(self, codec: MessageCodec, values: dict[str, float], now: float) -> can.Message:
        """One message encoded and protected, stamped ``now`` and counted as sent; :meth:`transmit` sends it."""
        data = codec.encode(values)
        # positional: timestamp, ID, extended, remote, error, channel, dlc, data, FD, rx, BRS, ESI
        # (can.Message's defaults for the last three)
        msg = Frame(now, codec.frame_id, codec.is_extended_id, False, False, None, len(data), data, codec.is_fd,
                    True, False, False)
        self.frames_sent += 1
        self.bits_sent += self._bits[codec.frame_id]
        return msg

    def transmit(self, msg: can.Message) -> None:
        """Send a message made by :meth:`frame`."""
        try:
            self._send(msg)
        except can.CanError as exc:
            self.on_send_error(exc)

    def on_send_error(self, exc: Exception) -> None:
        """A frame could not be sent (bus-off, full buffers): counted, not fatal."""
        self.send_errors += 1

    def rejection_signals(self) -> dict[str, int]:
        """Counts of rejected frames as status-frame signals (saturating).

        ``RejectedCounter`` counts every frame the alive-counter check rejected
        (repeated, wrong sequence, resynchronising).
        """
        r = self.inbox.rejected
        counter = r[_REPEATED] + r[_WRONG_SEQUENCE] + r[_SYNC]
        return {"RejectedCrc": min(r[_CRC], REJECTED_COUNT_LIMIT), "RejectedCounter": min(counter, REJECTED_COUNT_LIMIT),
                "RejectedLength": min(r[_LENGTH], SHORT_COUNT_LIMIT)}
