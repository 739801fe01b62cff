"""J1939-21 transport protocol: parameter groups of 9..1785 bytes over 8-byte frames.

Connection management TP.CM (PGN 0xEC00) and data transfer TP.DT (PGN 0xEB00), both
PDU1 with the destination (or the global address) in PS, priority 7:

- **BAM** (broadcast announce): TP.CM control byte 32 to the global address, then the
  TP.DT packets (sequence number 1.. in byte 0, 7 data bytes, the last padded with
  0xFF) 50..200 ms apart; no handshake.
- **RTS/CTS** (destination specific): the sender's request to send (16) gives size,
  packets and the most packets it will send per CTS; the receiver's clear to send (17)
  opens a window of packets from a sequence number on (0 packets: hold); after the last
  packet the receiver sends the end-of-message acknowledgement (19). Either side ends a
  session with an abort (255) giving one of :class:`AbortReason`.

Timeouts (J1939-21 5.10.2.4): T1 750 ms between packets at the receiver, T2 1250 ms
from a CTS to its first packet, T3 1250 ms from the sender's last packet to the next
CTS or the acknowledgement, T4 1050 ms after a CTS that holds the connection; Tr 200 ms
is the longest response time, Th 500 ms the hold's repetition. This engine answers a
frame while it handles it (within Tr) and never holds a connection itself.

:class:`TransportProtocol` is clocked by its owner: ``on_frame(msg, now)`` for every
frame heard, ``poll(now)`` at every tick (BAM packets fall due, timeouts expire), so a
node runs it in lockstep and in real time alike. The ``can-j1939`` package is the
independent peer in the tests.
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import can

from hydrahil.bus.frame import Frame
from hydrahil.bus.j1939 import GLOBAL_ADDRESS, PDU2_FIRST_FORMAT, J1939Id, make_id
from hydrahil.bus.node import Send

PGN_TP_CM = 0xEC00
PGN_TP_DT = 0xEB00
TP_PRIORITY = 7
RTS, CTS, END_OF_MESSAGE_ACK, BAM, ABORT = 16, 17, 19, 32, 255
PACKET_BYTES = 7
MAX_MESSAGE_BYTES = 1785   # 255 packets of 7 bytes
#: Timeouts and response times of J1939-21 [s].
T1, T2, T3, T4, TR, TH = 0.75, 1.25, 1.25, 1.05, 0.2, 0.5
#: Spacing of BAM packets: J1939-21 allows 50..200 ms [s].
BAM_SPACING_S = (0.05, 0.2)
#: The spacing used: 5 ms above the least, so that queueing on the bus never brings two
#: packets closer than 50 ms at the receivers [s].
BAM_SPACING_DEFAULT_S = 0.055


class AbortReason:
    """Connection abort reasons (TP.CM abort, byte 1)."""

    BUSY = 1             # already in a session with this node
    RESOURCES = 2        # resources needed elsewhere (or a message too long)
    TIMEOUT = 3
    CTS_WHILE_DT = 4     # CTS received while packets of a window were due
    RETRANSMITS = 5      # maximum retransmit requests reached
    UNEXPECTED_DT = 6    # a data packet outside any window
    BAD_SEQUENCE = 7
    DUPLICATE_SEQUENCE = 8
    OTHER = 250


@dataclass(frozen=True)
class Received:
    """A parameter group reassembled (or received in one frame).

    Attributes: ``pgn``; ``source`` and ``destination`` addresses (the global address for
    a broadcast); ``data``; ``time`` it completed [s].
    """

    pgn: int
    source: int
    destination: int
    data: bytes
    time: float


@dataclass
class _Outgoing:
    pgn: int
    data: bytes
    destination: int
    packets: int
    next_packet: int = 1          # sequence number of the next packet to send
    deadline: float = 0.0         # BAM: the next packet's due time; RTS/CTS: the peer's answer's [s]


@dataclass
class _Incoming:
    pgn: int
    size: int
    packets: int
    source: int
    destination: int
    chunks: list[bytes] = field(default_factory=list)
    window_end: int = 0           # last sequence number of the window granted (RTS/CTS)
    per_cts: int = 0
    deadline: float = 0.0


def _pgn_bytes(pgn: int) -> bytes:
    return pgn.to_bytes(3, "little")


def _packet(data: bytes, sequence: int) -> bytes:
    chunk = data[(sequence - 1) * PACKET_BYTES:sequence * PACKET_BYTES]
    return bytes([sequence]) + chunk + b"\xff" * (PACKET_BYTES - len(chunk))


class TransportProtocol:
    """Sender and receiver of J1939-21 multi-packet messages for one node.

    Parameters
    ----------
    address : int
        The node's source address (settable: a commanded address moves it).
    send : callable
        ``send(msg)``: hands a frame to the bus.
    deliver : callable
        ``deliver(received)``: a :class:`Received` message, complete.
    cts_window : int
        Most packets this receiver grants per CTS (1..255).
    bam_spacing_s : float
        Time from the BAM to the first packet and between packets [s], 0.05..0.2.
    """

    def __init__(self, address: int, send: Send, deliver: Callable[[Received], None], cts_window: int = 16,
                 bam_spacing_s: float = BAM_SPACING_DEFAULT_S):
        if not 1 <= cts_window <= 255:
            raise ValueError(f"a CTS window is 1..255 packets, got {cts_window}")
        if not BAM_SPACING_S[0] <= bam_spacing_s <= BAM_SPACING_S[1]:
            raise ValueError(f"BAM packets are 50..200 ms apart, got {bam_spacing_s * 1e3:g} ms")
        self.address = address
        self.send_frame = send
        self.deliver = deliver
        self.cts_window = cts_window
        self.bam_spacing_s = bam_spacing_s
        self._outgoing: dict[int, _Outgoing] = {}                 # by destination (global: BAM)
        self._incoming: dict[tuple[int, int], _Incoming] = {}     # by (source, destination)
        #: Messages sent and received whole, by way ("bam", "rts") and direction.
        self.completed: Counter[str] = Counter()
        #: Aborts and dropped sessions, by (direction, reason).
        self.aborted: Counter[tuple[str, int]] = Counter()

    def move_to(self, address: int) -> None:
        """Take ``address``: the sessions of the old one end unfinished (counted as resources aborts)."""
        for _ in self._outgoing:
            self.aborted["sent", AbortReason.RESOURCES] += 1
        for _ in self._incoming:
            self.aborted["received", AbortReason.RESOURCES] += 1
        self._outgoing.clear()
        self._incoming.clear()
        self.address = address

    # -- sending -----------------------------------------------------------------------------------
    def busy(self, destination: int = GLOBAL_ADDRESS) -> bool:
        """Whether a transfer to ``destination`` is under way (one at a time per destination)."""
        return destination in self._outgoing

    def send(self, pgn: int, data: bytes | bytearray, now: float, destination: int = GLOBAL_ADDRESS,
             priority: int = 6) -> bool:
        """Send ``data`` of ``pgn``: one frame up to 8 bytes, else by BAM (global) or RTS/CTS.

        A PDU2 ``pgn`` over 8 bytes may still go to one ``destination`` by RTS/CTS. Returns
        False when a transfer to that destination is still under way (nothing sent).
        """
        data = bytes(data)
        if len(data) > MAX_MESSAGE_BYTES:
            raise ValueError(f"a J1939 message holds at most {MAX_MESSAGE_BYTES} bytes, got {len(data)}")
        if len(data) <= 8:
            pdu2 = (pgn >> 8) & 0xFF >= PDU2_FIRST_FORMAT
            self._emit(make_id(priority, pgn, self.address, GLOBAL_ADDRESS if pdu2 else destination), data, now)
            return True
        if destination in self._outgoing:
            return False
        packets = -(-len(data) // PACKET_BYTES)
        session = _Outgoing(pgn, data, destination, packets)
        self._outgoing[destination] = session
        size = len(data).to_bytes(2, "little")
        if destination == GLOBAL_ADDRESS:
            session.deadline = now + self.bam_spacing_s
            self._cm(bytes([BAM]) + size + bytes([packets, 0xFF]) + _pgn_bytes(pgn), GLOBAL_ADDRESS, now)
        else:
            session.deadline = now + T3
            self._cm(bytes([RTS]) + size + bytes([packets, 0xFF]) + _pgn_bytes(pgn), destination, now)
        return True

    def poll(self, now: float) -> None:
        """Send the BAM packets due at ``now`` [s] and end the sessions whose timeout expired."""
        if not self._outgoing and not self._incoming:
            return
        for destination, out in list(self._outgoing.items()):
            if now < out.deadline:
                continue
            if destination == GLOBAL_ADDRESS:
                self._dt(_packet(out.data, out.next_packet), GLOBAL_ADDRESS, now)
                out.next_packet += 1
                out.deadline = now + self.bam_spacing_s
                if out.next_packet > out.packets:
                    del self._outgoing[destination]
                    self.completed["bam sent"] += 1
            else:
                self._abort(out.pgn, destination, AbortReason.TIMEOUT, now, "sent")
                del self._outgoing[destination]
        for key, inc in list(self._incoming.items()):
            if now >= inc.deadline:
                del self._incoming[key]
                if inc.destination == GLOBAL_ADDRESS:
                    self.aborted["received", AbortReason.TIMEOUT] += 1
                else:
                    self._abort(inc.pgn, inc.source, AbortReason.TIMEOUT, now, "received")

    @property
    def next_due(self) -> float | None:
        """The earliest BAM packet or timeout [s]; None when no session is open."""
        deadlines = [s.deadline for s in self._outgoing.values()] + [s.deadline for s in self._incoming.values()]
        return min(deadlines) if deadlines else None

    # -- receiving ---------------------------------------------------------------------------------
    def on_frame(self, msg: can.Message, now: float) -> bool:
        """Handle a TP.CM or TP.DT frame for this node or the global address; whether it was one."""
        if not msg.is_extended_id:
            return False
        can_id = J1939Id.parse(msg.arbitration_id)
        if can_id.pgn not in (PGN_TP_CM, PGN_TP_DT):
            return False
        if can_id.destination not in (GLOBAL_ADDRESS, self.address) or can_id.source == self.address:
            return True
        data = bytes(msg.data)
        if len(data) < 8:
            return True
        if can_id.pgn == PGN_TP_DT:
            self._on_dt(data, can_id.source, can_id.destination, now)
        else:
            self._on_cm(data, can_id.source, can_id.destination, now)
        return True

    def _on_cm(self, data: bytes, source: int, destination: int, now: float) -> None:
        control, pgn = data[0], int.from_bytes(data[5:8], "little")
        size, packets = int.from_bytes(data[1:3], "little"), data[3]
        if control == BAM and destination == GLOBAL_ADDRESS:
            if -(-size // PACKET_BYTES) == packets and 8 < size <= MAX_MESSAGE_BYTES:
                self._incoming[source, GLOBAL_ADDRESS] = _Incoming(pgn, size, packets, source, GLOBAL_ADDRESS,
                                                                   deadline=now + T1)
        elif control == RTS and destination == self.address:
            if (source, destination) in self._incoming:
                self._abort(pgn, source, AbortReason.BUSY, now, "received")
                return
            if -(-size // PACKET_BYTES) != packets or not 8 < size <= MAX_MESSAGE_BYTES:
                self._abort(pgn, source, AbortReason.RESOURCES, now, "received")
                return
            per_cts = min(self.cts_window, data[4] or 255, packets)
            inc = _Incoming(pgn, size, packets, source, destination, per_cts=per_cts)
            self._incoming[source, destination] = inc
            self._grant(inc, 1, now)
        elif control == CTS and destination == self.address:
            out = self._outgoing.get(source)
            if out is None:
                self._abort(pgn, source, AbortReason.RESOURCES, now, "sent")
                return
            count, first = data[1], data[2]
            if count == 0:
                out.deadline = now + T4
                return
            if not 1 <= first <= out.packets:
                self._abort(pgn, source, AbortReason.BAD_SEQUENCE, now, "sent")
                del self._outgoing[source]
                return
            for sequence in range(first, min(first + count, out.packets + 1)):
                self._dt(_packet(out.data, sequence), source, now)
            out.next_packet = min(first + count, out.packets + 1)
            out.deadline = now + T3
        elif control == END_OF_MESSAGE_ACK and destination == self.address:
            if self._outgoing.pop(source, None) is not None:
                self.completed["rts sent"] += 1
        elif control == ABORT and destination == self.address:
            reason = data[1]
            if self._outgoing.get(source) is not None and self._outgoing[source].pgn == pgn:
                del self._outgoing[source]
                self.aborted["sent", reason] += 1
            if self._incoming.pop((source, destination), None) is not None:
                self.aborted["received", reason] += 1

    def _on_dt(self, data: bytes, source: int, destination: int, now: float) -> None:
        inc = self._incoming.get((source, destination))
        if inc is None:
            return   # no session: a packet for another node's transfer, or one already ended
        sequence, expected = data[0], len(inc.chunks) + 1
        broadcast = destination == GLOBAL_ADDRESS
        if sequence != expected or (not broadcast and sequence > inc.window_end):
            del self._incoming[source, destination]
            reason = AbortReason.DUPLICATE_SEQUENCE if sequence < expected else AbortReason.BAD_SEQUENCE
            if broadcast:
                self.aborted["received", reason] += 1
            else:
                self._abort(inc.pgn, source, reason, now, "received")
            return
        inc.chunks.append(data[1:8])
        inc.deadline = now + T1
        if sequence == inc.packets:
            del self._incoming[source, destination]
            if not broadcast:
                self._cm(bytes([END_OF_MESSAGE_ACK]) + inc.size.to_bytes(2, "little") + bytes([inc.packets, 0xFF])
                         + _pgn_bytes(inc.pgn), source, now)
            self.completed["bam received" if broadcast else "rts received"] += 1
            self.deliver(Received(inc.pgn, source, destination, b"".join(inc.chunks)[:inc.size], now))
        elif not broadcast and sequence == inc.window_end:
            self._grant(inc, sequence + 1, now)

    def _grant(self, inc: _Incoming, first: int, now: float) -> None:
        count = min(inc.per_cts, inc.packets - first + 1)
        inc.window_end = first + count - 1
        inc.deadline = now + T2
        self._cm(bytes([CTS, count, first, 0xFF, 0xFF]) + _pgn_bytes(inc.pgn), inc.source, now)

    # -- frames ------------------------------------------------------------------------------------
    def _abort(self, pgn: int, peer: int, reason: int, now: float, direction: str) -> None:
        self.aborted[direction, reason] += 1
        self._cm(bytes([ABORT, reason, 0xFF, 0xFF, 0xFF]) + _pgn_bytes(pgn), peer, now)

    def _cm(self, data: bytes, destination: int, now: float) -> None:
        self._emit(make_id(TP_PRIORITY, PGN_TP_CM, self.address, destination), data, now)

    def _dt(self, data: bytes, destination: int, now: float) -> None:
        self._emit(make_id(TP_PRIORITY, PGN_TP_DT, self.address, destination), data, now)

    def _emit(self, can_id: int, data: bytes, now: float) -> None:
        self.send_frame(Frame(now, can_id, True, False, False, None, len(data), data, False, False, False, False))
