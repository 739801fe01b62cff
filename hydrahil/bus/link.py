"""A modelled CAN bus for lockstep runs: exact frame lengths, arbitration, delay and loss.

Frame lengths are counted bit by bit, with the stuff bits the payload really causes.
:class:`CanLink` is a discrete-event model of one bus: nodes queue frames, the pending
head frames arbitrate by ID whenever the bus is idle, the winner occupies the bus for
its frame time and reaches every other node at the end of frame, plus latency and
jitter. Drops and corruptions are drawn from a seeded ``numpy.random.Generator``.
"""
from __future__ import annotations

import heapq
import math
from array import array
from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from functools import lru_cache
from typing import Any, NamedTuple, Protocol

import can
import numpy as np
from can.util import dlc2len, len2dlc

from hydrahil.bus.busload import INTERFRAME_SPACE_BITS
from hydrahil.bus.frame import Frame
from hydrahil.errors import ConfigError
from hydrahil.jit import Kernel, jitable

CRC15_POLYNOMIAL = 0x4599
#: Classic CAN bit rates the link accepts [bit/s].
BITRATE_RANGE = (125_000, 1_000_000)
#: Frames a node's transmit queue holds in every run: Linux's default txqueuelen for CAN devices.
TX_QUEUE_DEPTH = 10
#: Highest CAN FD data-phase bit rate the link accepts [bit/s].
FD_DATA_BITRATE_MAX = 8_000_000
#: Times this little before the link time are rounding and are taken as the link time [s].
TIME_TOLERANCE_S = 1e-9

# CRC delimiter, ACK slot, ACK delimiter, end of frame (7), interframe space.
_CLASSIC_TAIL_BITS = 1 + 1 + 1 + 7 + INTERFRAME_SPACE_BITS
# CAN FD after the CRC delimiter, back at the nominal rate: ACK slot, ACK delimiter, EOF.
_FD_NOMINAL_TAIL_BITS = 1 + 1 + 7 + INTERFRAME_SPACE_BITS
_FD_STUFF_COUNT_BITS = 4
_FD_CRC17_MAX_BYTES = 16


def _crc15_table() -> list[int]:
    table = []
    for byte in range(256):
        crc = byte << 7
        for _ in range(8):
            crc = ((crc << 1) ^ CRC15_POLYNOMIAL) if crc & 0x4000 else crc << 1
        table.append(crc & 0x7FFF)
    return table


_CRC15 = _crc15_table()


def crc15(value: int, nbits: int) -> int:
    """CAN CRC-15 of the ``nbits`` of ``value`` sent most significant bit first.

    The register starts at zero, so leading zero bits leave it unchanged: the sequence
    is padded to whole bytes in front and run through a byte table. (``crccheck``'s
    ``Crc15Can`` gives the same value on the padded bytes at several times the cost.)
    """
    crc = 0
    for byte in value.to_bytes((nbits + 7) >> 3, "big"):
        crc = ((crc << 8) & 0x7FFF) ^ _CRC15[((crc >> 7) ^ byte) & 0xFF]
    return crc


# Bit stuffing as a state machine over chunks of up to 8 bits. State = 2*run + last bit,
# run = 0 before the first bit. A run of 5 leaves its stuff bit pending: it is inserted
# (and counted) when the next bit is sent, so a region's final run of 5 is left for the
# caller to decide (classic CAN stuffs it, CAN FD replaces it by a fixed stuff bit).
_STUFF_RUN = 5


def _stuff_tables() -> list[list[int]]:
    tables: list[list[int]] = [[]]
    for width in range(1, 9):
        table = [0] * ((2 * _STUFF_RUN + 2) << width)
        for state in range(2 * _STUFF_RUN + 2):
            for chunk in range(1 << width):
                run, last = divmod(state, 2)
                stuffed = 0
                for k in range(width - 1, -1, -1):
                    bit = (chunk >> k) & 1
                    if run == _STUFF_RUN:
                        stuffed, last, run = stuffed + 1, last ^ 1, 1
                    if run and bit == last:
                        run += 1
                    else:
                        last, run = bit, 1
                table[(state << width) | chunk] = (stuffed << 4) | (2 * run + last)
        tables.append(table)
    return tables


_STUFF = _stuff_tables()
_STUFF8 = _STUFF[8]
_STUFF7 = _STUFF[7]


def _stuff_bits(value: int, nbits: int, state: int = 0) -> tuple[int, int]:
    """Stuff bits inserted while sending ``nbits`` of ``value`` from ``state``; new state."""
    raw = value.to_bytes((nbits + 7) >> 3, "big")
    head = nbits & 7
    stuffed = 0
    if head:
        entry = _STUFF[head][(state << head) | raw[0]]
        stuffed, state = entry >> 4, entry & 15
        raw = raw[1:]
    table = _STUFF8
    for byte in raw:
        entry = table[(state << 8) | byte]
        stuffed += entry >> 4
        state = entry & 15
    return stuffed, state


def _run_pending(state: int) -> bool:
    return state >> 1 == _STUFF_RUN


def check_frame(msg: can.Message) -> None:
    """Raise ValueError for a frame no CAN controller sends."""
    if msg.is_error_frame:
        raise ValueError("error frames have no data-frame length")
    if not 0 <= msg.arbitration_id < (1 << (29 if msg.is_extended_id else 11)):
        kind = "extended" if msg.is_extended_id else "standard"
        raise ValueError(f"{kind} CAN ID out of range: {msg.arbitration_id:#x}")
    if msg.is_fd:
        if msg.is_remote_frame:
            raise ValueError("CAN FD has no remote frames")
        if len(msg.data) > 64:
            raise ValueError(f"CAN FD carries 0..64 data bytes, got {len(msg.data)}")
    elif msg.is_remote_frame:
        if not 0 <= msg.dlc <= 15:
            raise ValueError(f"DLC out of range 0..15: {msg.dlc}")
    elif len(msg.data) > 8:
        raise ValueError(f"classic CAN carries 0..8 data bytes, got {len(msg.data)}")


@lru_cache(maxsize=4096)
def _classic_header(can_id: int, extended: bool, remote: bool, dlc: int) -> tuple[int, int, int, int]:
    """SOF..DLC of a classic frame: (bits, CRC-15 register, stuff bits, stuff state) after them."""
    if extended:
        # SOF, base ID(11), SRR=1, IDE=1, ID extension(18), RTR, r1, r0, DLC(4)
        header = ((can_id >> 18) << 27) | (0b11 << 25) | ((can_id & 0x3FFFF) << 7)
        header_bits = 39
    else:
        # SOF, ID(11), RTR, IDE=0, r0, DLC(4)
        header = can_id << 7
        header_bits = 19
    header |= (bool(remote) << 6) | dlc
    return (header_bits, crc15(header, header_bits), *_stuff_bits(header, header_bits))


@jitable(inline=True)
def data_frame_bits(payload: int, length: int, header_bits: int, header_crc: int, header_stuffed: int,
                    header_state: int, crc_table: Sequence[int] | np.ndarray, stuff8: Sequence[int] | np.ndarray,
                    stuff7: Sequence[int] | np.ndarray) -> int:
    """Bits on the wire of a classic frame with ``length`` data bytes, the little-endian ``payload``.

    ``header_*`` are :func:`_classic_header`'s (its bits, CRC-15 register, stuff bits and
    stuffing state after SOF..DLC); the data bytes continue both (the CRC sequence is
    padded to whole bytes in front, so data bytes align). ``crc_table``, ``stuff8`` and
    ``stuff7`` are ``_CRC15``, ``_STUFF8`` and ``_STUFF7`` (lists or arrays). Used by
    :func:`frame_bits` and by the compiled loop (:mod:`hydrahil.sim.compiled`).
    """
    crc, stuffed, state = header_crc, header_stuffed, header_state
    for index in range(length):
        byte = (payload >> (8 * index)) & 0xFF
        crc = ((crc << 8) & 0x7FFF) ^ crc_table[((crc >> 7) ^ byte) & 0xFF]
        entry = stuff8[(state << 8) | byte]
        stuffed += entry >> 4
        state = entry & 15
    entry = stuff7[(state << 7) | (crc >> 8)]  # the CRC sequence: its 7 high bits, then 8
    stuffed += entry >> 4
    entry = stuff8[((entry & 15) << 8) | (crc & 0xFF)]
    stuffed += entry >> 4
    if (entry & 15) >> 1 == _STUFF_RUN:  # the CRC sequence ends a run of 5: stuffed before its delimiter
        stuffed += 1
    return header_bits + 8 * length + 15 + stuffed + _CLASSIC_TAIL_BITS


#: The tables of :func:`data_frame_bits` as arrays: constants of the compiled :func:`classic_data_bits`.
_CRC15_TABLE, _STUFF8_TABLE, _STUFF7_TABLE = (np.array(table, dtype=np.int64) for table in (_CRC15, _STUFF8, _STUFF7))


def classic_data_bits(payload: int, length: int, header_bits: int, header_crc: int, header_stuffed: int,
                      header_state: int) -> int:
    """:func:`data_frame_bits` with the link's tables (one compiled call per frame, :data:`CLASSIC_DATA_BITS`)."""
    return data_frame_bits(payload, length, header_bits, header_crc, header_stuffed, header_state, _CRC15_TABLE,
                           _STUFF8_TABLE, _STUFF7_TABLE)


#: :func:`classic_data_bits`, compiled where numba is available (the payload as 64 unsigned bits).
CLASSIC_DATA_BITS = Kernel(classic_data_bits, "int64(uint64, int64, int64, int64, int64, int64)")


@lru_cache(maxsize=4096)
def _classic_bits(can_id: int, extended: bool, remote: bool, dlc: int, data: bytes) -> int:
    return int(CLASSIC_DATA_BITS(int.from_bytes(data, "little"), len(data),
                                 *_classic_header(can_id, extended, remote, dlc)))


@lru_cache(maxsize=4096)
def _classic_frame(can_id: int, extended: bool, remote: bool, dlc: int, data: bytes) -> tuple[int, int]:
    """(bits on the wire, arbitration key) of a classic frame; ValueError as :func:`check_frame`."""
    if not 0 <= can_id < (1 << (29 if extended else 11)):
        raise ValueError(f"{'extended' if extended else 'standard'} CAN ID out of range: {can_id:#x}")
    if remote and not 0 <= dlc <= 15:
        raise ValueError(f"DLC out of range 0..15: {dlc}")
    if len(data) > 8:
        raise ValueError(f"classic CAN carries 0..8 data bytes, got {len(data)}")
    return _classic_bits(can_id, extended, remote, dlc, data), _arbitration_key(can_id, extended, remote)


def frame_bits(msg: can.Message) -> int:
    """Bits a classic CAN data or remote frame occupies on the wire, stuff bits included.

    SOF through the CRC sequence is stuffed (a complementary bit after every 5 equal
    bits, stuff bits counting toward the next run); CRC delimiter, ACK, EOF and the
    3-bit interframe space are not. The CRC-15 is computed over SOF..data.
    Results are cached per (ID, format, DLC, data).
    """
    if msg.is_fd:
        raise ValueError("CAN FD frame: use frame_bits_fd")
    check_frame(msg)
    return _cached_classic_bits(msg, bytes(msg.data))


def _cached_classic_bits(msg: can.Message, data: bytes) -> int:
    if msg.is_remote_frame:
        return _classic_bits(msg.arbitration_id, msg.is_extended_id, True, msg.dlc, b"")
    return _classic_bits(msg.arbitration_id, msg.is_extended_id, False, len(data), data)


def frame_bits_fd(msg: can.Message) -> tuple[int, int]:
    """Bits of a CAN FD frame (ISO 11898-1:2015) as (nominal-rate bits, data-rate bits).

    Dynamic stuffing runs from SOF to the end of the data field; the CRC field (4-bit
    stuff count, CRC-17 up to 16 bytes or CRC-21 above) carries a fixed stuff bit before
    it and after every fourth bit, so the CRC value does not change the length. With
    ``bitrate_switch`` the data phase runs from ESI to the CRC delimiter (the
    sample-point split of the BRS and delimiter bits is neglected); without it every
    bit is a nominal-rate bit and the second count is 0. The payload is padded to the
    next valid FD length, as the interfaces do.
    """
    if not msg.is_fd:
        raise ValueError("classic CAN frame: use frame_bits")
    check_frame(msg)
    dlc = len2dlc(len(msg.data))
    length = dlc2len(dlc)
    payload = int.from_bytes(msg.data, "big") << 8 * (length - len(msg.data))
    brs = int(bool(msg.bitrate_switch))
    can_id = msg.arbitration_id
    if msg.is_extended_id:
        # SOF, base ID(11), SRR=1, IDE=1, ID extension(18), RRS, FDF=1, res, BRS
        arbitration = ((can_id >> 18) << 24) | (0b11 << 22) | ((can_id & 0x3FFFF) << 4)
        arbitration |= 0b0100 | brs
        arbitration_bits = 36
    else:
        # SOF, ID(11), RRS, IDE=0, FDF=1, res, BRS
        arbitration = (can_id << 5) | 0b00100 | brs
        arbitration_bits = 17
    # ESI, DLC(4), data
    data_field = (int(bool(msg.error_state_indicator)) << (4 + 8 * length)) | (dlc << 8 * length) | payload
    data_field_bits = 5 + 8 * length
    stuffed_arbitration, state = _stuff_bits(arbitration, arbitration_bits)
    stuffed_data, _ = _stuff_bits(data_field, data_field_bits, state)
    crc_bits = 17 if length <= _FD_CRC17_MAX_BYTES else 21
    crc_field = _FD_STUFF_COUNT_BITS + crc_bits
    fixed_stuff = 1 + crc_field // 4
    nominal = arbitration_bits + stuffed_arbitration + _FD_NOMINAL_TAIL_BITS
    data = data_field_bits + stuffed_data + crc_field + fixed_stuff + 1  # + CRC delimiter
    return (nominal, data) if brs else (nominal + data, 0)


def frame_time(msg: can.Message, bitrate: float, data_bitrate: float | None = None) -> float:
    """Time ``msg`` occupies a bus at ``bitrate`` (FD data phase at ``data_bitrate``) [s]."""
    if not msg.is_fd:
        return frame_bits(msg) / bitrate
    nominal, data = frame_bits_fd(msg)
    if not data:
        return nominal / bitrate
    if data_bitrate is None:
        raise ValueError("CAN FD frame with bit-rate switch needs a data bit rate")
    return nominal / bitrate + data / data_bitrate


class Delivery(NamedTuple):
    """One frame arriving at one node; ``msg.timestamp`` is the arrival time [s].

    ``corrupted`` is ground truth for statistics: a receiver has to find out through E2E.
    """

    receiver: str
    msg: can.Message
    sender: str
    tx_start: float
    tx_end: float
    corrupted: bool

    @property
    def time(self) -> float:
        """Arrival time [s]."""
        return self.msg.timestamp


@lru_cache(maxsize=4096)
def _arbitration_key(can_id: int, extended: bool, remote: bool) -> int:
    """Arbitration field as a 32-bit number: the lower one wins (dominant = 0).

    Base ID, RTR/SRR, IDE, ID extension, RTR: a standard frame beats an extended one
    with the same base ID, and a data frame beats a remote frame with the same ID.
    """
    if extended:
        return ((can_id >> 18) << 21) | (0b11 << 19) | ((can_id & 0x3FFFF) << 1) | bool(remote)
    return (can_id << 21) | (bool(remote) << 20)


#: ``accepts(can_id, extended, remote)``: whether a node can act on a frame with that identifier.
FrameFilter = Callable[[int, bool, bool], bool]


class _Node:
    __slots__ = ("accepts", "accepts_kept", "by_id", "last_arrival", "name", "overflow", "queue", "receivers",
                 "routes", "sent")

    def __init__(self, name: str, by_id: bool, accepts: FrameFilter | None = None, accepts_kept: bool = False):
        self.name = name
        self.by_id = by_id
        self.accepts = accepts
        self.accepts_kept = accepts_kept
        # entries (rank, node, fields, duration, draws); rank = (arbitration key, t, seq); a heap
        # (list, lowest rank first) when by_id, else a FIFO deque: Any, as the two pop differently
        self.queue: Any = [] if by_id else deque()
        self.last_arrival = -math.inf
        self.sent = 0
        self.overflow = 0
        #: The other nodes, in attachment order: the receivers of this node's frames.
        self.receivers: tuple[_Node, ...] = ()
        #: Per frame key (:func:`_route_key`), the receivers that may take this node's frames:
        #: (place among :attr:`receivers`, node, None when it takes them, else its filter to ask
        #: each time: one not kept).
        self.routes: dict[int, tuple[tuple[int, _Node, FrameFilter | None], ...]] = {}

    def route(self, can_id: int, extended: bool, remote: bool) -> tuple[tuple[int, _Node, FrameFilter | None], ...]:
        """The receivers that may take a frame of this identifier (kept in :attr:`routes`)."""
        route = tuple((place, node, None if node.accepts is None or node.accepts_kept else node.accepts)
                      for place, node in enumerate(self.receivers)
                      if node.accepts is None or not node.accepts_kept or node.accepts(can_id, extended, remote))
        self.routes[_route_key(can_id, extended, remote)] = route
        return route


def _route_key(can_id: int, extended: bool, remote: bool) -> int:
    """One integer for an identifier with its format and remote flags."""
    return can_id | extended << 29 | remote << 30


class _SettableClock(Protocol):
    """A clock whose ``now`` [s] :meth:`CanLink.deliver_through` sets to each arrival time."""

    now: float


_DRAWS_PER_FRAME = 4  # drop, corruption, jitter, flipped bit
_DRAW_BLOCK = 1024


class CanLink:
    """Discrete-event model of one CAN bus shared by named nodes.

    Parameters
    ----------
    bitrate : float or None
        Nominal bit rate [bit/s], 125 kbit/s..1 Mbit/s. ``None``: an ideal link whose
        frames take no time on the wire (still ordered by arbitration).
    seed : int
        Seed of the ``numpy.random.Generator`` behind jitter, drops and corruption.
    latency_s : float
        Fixed delay from end of frame to arrival at a receiver [s].
    jitter_s : float
        Extra delay per frame, uniform in [0, jitter_s] [s]. It shifts arrivals only,
        never the bus schedule.
    drop : float
        Probability that a frame reaches no receiver (it still occupies the bus).
    corrupt : float
        Probability that a frame that is not dropped arrives with one data bit flipped,
        the same bit at every receiver (frames without data bytes are never corrupted).
    data_bitrate : float or None
        CAN FD data-phase bit rate [bit/s], needed only for FD frames with bit-rate switch.
    tx_queue_depth : int or None
        Frames each node's transmit queue holds; a frame submitted to a full queue is
        refused and counted in :attr:`tx_overflow` (as SocketCAN's ENOBUFS when
        ``txqueuelen`` is reached; 10 is the Linux default for CAN devices). None:
        unbounded.

    Notes
    -----
    A frame occupies the bus for ``frame_bits / bitrate`` (interframe space included)
    and arrives at ``tx_end + latency_s + jitter``. Each submitted frame takes the next four uniform numbers of the generator (drop,
    corruption, jitter, flipped bit) whether or not they are used, so frame k sees the
    same numbers under any drop, corruption or jitter setting. Arrivals at one receiver
    keep bus order (a FIFO receive path): jitter delays but never reorders them.
    """

    def __init__(self, bitrate: float | None, seed: int = 0, latency_s: float = 0.0,
                 jitter_s: float = 0.0, drop: float = 0.0, corrupt: float = 0.0,
                 data_bitrate: float | None = None, tx_queue_depth: int | None = None):
        low, high = BITRATE_RANGE
        if bitrate is not None and not low <= bitrate <= high:
            raise ConfigError(f"bit rate must be {low}..{high} bit/s, got {bitrate}")
        if data_bitrate is not None and (bitrate is None or not bitrate <= data_bitrate <= FD_DATA_BITRATE_MAX):
            raise ConfigError(f"data bit rate must be bitrate..{FD_DATA_BITRATE_MAX} bit/s, got {data_bitrate}")
        for name, value in (("latency_s", latency_s), ("jitter_s", jitter_s)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"{name} must be finite and >= 0 s, got {value}")
        for name, value in (("drop", drop), ("corrupt", corrupt)):
            if not 0.0 <= value <= 1.0:
                raise ConfigError(f"{name} must be a probability in [0, 1], got {value}")
        if tx_queue_depth is not None and tx_queue_depth < 1:
            raise ConfigError(f"tx_queue_depth must be >= 1 or None, got {tx_queue_depth}")
        self.bitrate = bitrate
        self.data_bitrate = data_bitrate
        self.tx_queue_depth = tx_queue_depth
        if bitrate is not None:
            CLASSIC_DATA_BITS.resolve()   # compiled (or loaded from the cache) now: frames' bits in ~1 us, not ~7
        #: Frames refused because the sender's transmit queue was full.
        self.tx_overflow = 0
        self.latency_s = float(latency_s)
        self.jitter_s = float(jitter_s)
        self.drop = float(drop)
        self.corrupt = float(corrupt)
        self._rng = np.random.default_rng(seed)
        self._draws: Iterator[list[float]] = iter(())  # the next block's rows, one per frame
        self._nodes: dict[str, _Node] = {}
        self._node_list: list[_Node] = []
        self._submitted: list = []     # heap of (t, seq, queue entry)
        self._queued = 0               # entries in node queues, ready to arbitrate
        self._waiting: list[_Node] = []   # the nodes whose queues hold them
        self._arrivals: list = []      # heap of (time, seq, *Delivery fields)
        self._seq = 0
        # the latest arrival of all frames delivered since the last node was attached [s], its
        # sender, and the latest of those from the other senders: a node's last arrival is
        # the greater of its own last_arrival and the first (the second for that sender)
        self._latest, self._latest_sender, self._latest_other = -math.inf, None, -math.inf
        self._now = -math.inf
        self._bus_free = -math.inf
        self._tx_start = array("d")
        self._tx_end = array("d")
        #: Frames that reached no receiver.
        self.dropped = 0
        #: Frames delivered with a flipped data bit.
        self.corrupted = 0

    # -- nodes and submission -------------------------------------------------------

    def add_node(self, name: str, by_id: bool = False, accepts: FrameFilter | None = None,
                 accepts_kept: bool = False) -> None:
        """Attach node ``name``; it hears every frame sent from now on.

        ``by_id``: offer the lowest pending ID first, like a controller's transmit
        mailboxes; otherwise the node's frames leave in submission order (FIFO).
        A node first seen by :meth:`submit` is attached as FIFO. ``accepts(can_id,
        extended, remote)``: frames it returns False for are not handed to the node (a
        node that would ignore them; their arrival times and order at it are as without).
        ``accepts_kept``: its answer per identifier is asked once and kept until
        :meth:`filter_changed` is called for the node.
        """
        if name in self._nodes:
            raise ValueError(f"node {name!r} is already on the link")
        for each in self._node_list:
            each.last_arrival = self._last_arrival(each)
        self._latest, self._latest_sender, self._latest_other = -math.inf, None, -math.inf
        node = _Node(name, by_id, accepts, accepts_kept)
        self._nodes[name] = node
        self._node_list.append(node)
        for each in self._node_list:
            each.receivers = tuple(other for other in self._node_list if other is not each)
            each.routes.clear()

    def _last_arrival(self, node: _Node) -> float:
        """The last time a frame arrived (or would have, had it taken it) at ``node`` [s]."""
        latest = self._latest_other if node is self._latest_sender else self._latest
        return latest if latest > node.last_arrival else node.last_arrival

    def filter_changed(self, name: str) -> None:
        """Node ``name``'s kept ``accepts`` answers no longer hold: it is asked anew from the next frame on."""
        if self._nodes[name].accepts_kept:
            for each in self._node_list:
                each.routes.clear()

    @property
    def nodes(self) -> list[str]:
        """Names of the attached nodes, in attachment order."""
        return list(self._nodes)

    @property
    def now(self) -> float:
        """Time up to which the bus has been run [s] (-inf before the first advance)."""
        return self._now

    @property
    def sent(self) -> dict[str, int]:
        """Frames put on the wire per sender."""
        return {node.name: node.sent for node in self._node_list}

    @property
    def overflowed(self) -> dict[str, int]:
        """Frames refused by a full transmit queue per sender (their sum is :attr:`tx_overflow`)."""
        return {node.name: node.overflow for node in self._node_list}

    def submit(self, node: str, msg: can.Message, t: float) -> None:
        """Queue ``msg`` for transmission by ``node`` from time ``t`` [s].

        The frame's fields are copied now. ``t`` must not lie before :attr:`now` (by
        more than :data:`TIME_TOLERANCE_S`). Frames submitted for one instant
        arbitrate with each other when all of them are submitted before
        :meth:`advance` reaches that instant.
        """
        if t < self._now:
            if t < self._now - TIME_TOLERANCE_S:
                raise ValueError(f"submit at t={t} s lies before link time {self._now} s")
            t = self._now
        sender = self._nodes.get(node)
        if sender is None:
            self.add_node(node)
            sender = self._nodes[node]
        can_id, extended, remote, is_fd = msg.arbitration_id, msg.is_extended_id, msg.is_remote_frame, msg.is_fd
        data = bytes(msg.data)
        bitrate = self.bitrate
        if bitrate is None or is_fd or msg.is_error_frame:
            check_frame(msg)
            duration = 0.0 if bitrate is None else frame_time(msg, bitrate, self.data_bitrate)
            key = _arbitration_key(can_id, extended, remote)
        else:  # a classic frame: checked, timed and ranked by one cached call
            bits, key = (_classic_frame(can_id, extended, True, msg.dlc, b"") if remote
                         else _classic_frame(can_id, extended, False, len(data), data))
            duration = bits / bitrate
        draws = next(self._draws, None)
        if draws is None:
            self._draws = iter(self._rng.random((_DRAW_BLOCK, _DRAWS_PER_FRAME)).tolist())
            draws = next(self._draws)
        fields = (can_id, extended, remote, msg.dlc, data, is_fd, msg.bitrate_switch, msg.error_state_indicator,
                  msg.channel)
        seq = self._seq = self._seq + 1
        heapq.heappush(self._submitted, (t, seq, ((key, t, seq), sender, fields, duration, draws)))

    # -- running the bus ------------------------------------------------------------

    def advance(self, t_until: float) -> list[Delivery]:
        """Run the bus through time ``t_until`` [s] and return the arrivals due by then.

        Transmissions starting at or before ``t_until`` are committed (a frame on the
        wire cannot be overtaken); arrivals later than ``t_until`` stay pending.
        Arrivals come in time order (ties in order of sending, then of attachment).
        """
        if t_until < self._now:
            if t_until < self._now - TIME_TOLERANCE_S:
                raise ValueError(f"advance to t={t_until} s lies before link time {self._now} s")
            t_until = self._now
        self._now = t_until
        self._run_bus(t_until)
        arrivals = self._arrivals
        due = []
        while arrivals and arrivals[0][0] <= t_until:
            due.append(Delivery(*heapq.heappop(arrivals)[2:]))
        return due

    def deliver_through(self, t_until: float, handlers: Mapping[str, Callable[[can.Message, float], object]],
                        clock: _SettableClock) -> None:
        """Run the bus event by event through ``t_until`` [s], handing each arrival over at once.

        Equal to advancing to each :meth:`next_event_time` up to ``t_until`` in turn and
        passing the arrivals of each step on in their order, but without a
        :class:`Delivery` per frame: ``clock.now`` is set to the arrival time [s], then
        ``handlers[receiver](msg, clock.now)`` runs. A handler may :meth:`submit`
        frames; they take part from the next event on.
        """
        arrivals, submitted, pop, run_bus, inf = self._arrivals, self._submitted, heapq.heappop, self._run_bus, math.inf
        while True:
            arrival = arrivals[0][0] if arrivals else inf
            if self._queued:
                start = self._bus_free
            elif submitted:
                start = submitted[0][0] if submitted[0][0] > self._bus_free else self._bus_free  # max()
            else:
                start = inf
            t_event = start if start < arrival else arrival
            if t_event > t_until:
                return
            if t_event < self._now:
                t_event = self._now  # as advance() takes it
            self._now = t_event
            if start <= t_event:  # else no transmission starts by t_event: the bus has nothing to do
                run_bus(t_event)
            while arrivals and arrivals[0][0] <= t_event:
                entry = pop(arrivals)
                clock.now = entry[0]
                handlers[entry[2]](entry[3], entry[0])

    def next_event_time(self) -> float:
        """Earliest time at which a transmission starts or a frame arrives [s] (inf: none)."""
        arrival = self._arrivals[0][0] if self._arrivals else math.inf
        if self._queued:
            start = self._bus_free
        elif self._submitted:
            start = max(self._bus_free, self._submitted[0][0])
        else:
            return arrival
        return start if start < arrival else arrival

    def _run_bus(self, t_until: float) -> None:
        """Put on the wire, one after another, every frame whose transmission starts by ``t_until`` [s]."""
        submitted, depth = self._submitted, self.tx_queue_depth
        pop, push = heapq.heappop, heapq.heappush
        while True:
            start = self._bus_free
            if not self._queued and submitted and submitted[0][0] > start:
                start = submitted[0][0]  # the bus idles until the next submission
            if start > t_until:
                return
            while submitted and submitted[0][0] <= start:
                entry = pop(submitted)[2]
                node = entry[1]
                if depth is not None and len(node.queue) >= depth:
                    self.tx_overflow += 1
                    node.overflow += 1
                    continue
                if not node.queue:
                    self._waiting.append(node)
                if node.by_id:
                    push(node.queue, entry)
                else:
                    node.queue.append(entry)
                self._queued += 1
            if not self._queued:
                return
            # arbitration among the nodes' head frames: the lowest rank wins (twin: run_bus of
            # hydrahil.sim.compiled.link compares the same (key, t, seq) field by field, keys from
            # _arbitration_key; a call per frame here would slow the node engine)
            # ranks are unique (seq), so the nodes' order does not matter
            waiting = self._waiting
            winner = waiting[0]
            best = winner.queue[0][0]
            for node in waiting:
                rank = node.queue[0][0]
                if rank < best:
                    winner, best = node, rank
            entry = pop(winner.queue) if winner.by_id else winner.queue.popleft()
            if not winner.queue:
                waiting.remove(winner)
            self._transmit(start, entry)

    def _transmit(self, start: float, entry: tuple) -> None:
        """Put the frame of queue ``entry`` on the wire at ``start`` [s] and schedule its arrivals."""
        self._queued -= 1
        _, sender, fields, duration, (u_drop, u_corrupt, u_jitter, u_bit) = entry
        end = start + duration
        self._bus_free = end
        sender.sent += 1
        if duration:
            self._tx_start.append(start)
            self._tx_end.append(end)
        if u_drop < self.drop:
            self.dropped += 1
            return
        can_id, extended, remote, dlc, data, is_fd, brs, esi, channel = fields
        corrupted = bool(data) and u_corrupt < self.corrupt
        if corrupted:
            self.corrupted += 1
            flipped = bytearray(data)
            bit = int(u_bit * 8 * len(data))
            flipped[bit >> 3] ^= 0x80 >> (bit & 7)
            data = bytes(flipped)
        arrival = end + self.latency_s + u_jitter * self.jitter_s
        seq, sender_name, push, arrivals = self._seq, sender.name, heapq.heappush, self._arrivals
        route = sender.routes.get(can_id | extended << 29 | remote << 30)   # _route_key, inlined
        if route is None:
            route = sender.route(can_id, extended, remote)
        # each receiver in turn: its arrival no earlier than its last one, the next seq (the
        # route leaves out those that do not take the frame; _latest stands for their last arrival)
        latest, latest_sender, latest_other = self._latest, self._latest_sender, self._latest_other
        for place, node, asks in route:
            if asks is not None and not asks(can_id, extended, remote):
                continue
            last = latest_other if node is latest_sender else latest
            if node.last_arrival > last:
                last = node.last_arrival
            t = arrival if arrival > last else last
            # positional: timestamp, ID, extended, remote, error, channel, dlc, data, fd, rx, BRS, ESI
            push(arrivals, (t, seq + 1 + place, node.name, Frame(t, can_id, extended, remote, False, channel, dlc,
                                                                 data, is_fd, True, brs, esi),
                            sender_name, start, end, corrupted))
        self._seq = seq + len(sender.receivers)
        if sender is latest_sender:
            if arrival > latest:
                self._latest = arrival
        elif arrival > latest:
            self._latest, self._latest_sender, self._latest_other = arrival, sender, latest
        elif arrival > latest_other:
            self._latest_other = arrival

    # -- bus load -------------------------------------------------------------------

    def busy_intervals(self) -> np.ndarray:
        """(start, end) of every frame put on the wire so far, shape (n, 2) [s]."""
        if not self._tx_start:
            return np.empty((0, 2))
        return np.column_stack([np.frombuffer(self._tx_start), np.frombuffer(self._tx_end)])

    @property
    def busy_time_s(self) -> float:
        """Total time the bus has been occupied, interframe spaces included [s]."""
        if not self._tx_start:
            return 0.0
        return float(np.sum(np.frombuffer(self._tx_end) - np.frombuffer(self._tx_start)))

    def load_timeline(self, window_s: float, t_end: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Bus load per window of ``window_s`` [s] from t = 0 to ``t_end`` (default: now).

        Returns the window start times [s] and the busy fraction of each window (0..1).
        """
        if not window_s > 0:
            raise ValueError(f"window must be > 0 s, got {window_s}")
        if t_end is None:
            t_end = self._now if math.isfinite(self._now) else 0.0
        edges = np.arange(0.0, t_end + 0.5 * window_s, window_s)
        if len(edges) < 2:
            return np.empty(0), np.empty(0)
        if not self._tx_start:
            return edges[:-1], np.zeros(len(edges) - 1)
        starts = np.frombuffer(self._tx_start)
        durations = np.frombuffer(self._tx_end) - starts
        # Frames never overlap: before an edge lie all frames started earlier but the
        # last one, which may still be on the wire.
        started = np.searchsorted(starts, edges, side="right")
        last = np.maximum(started - 1, 0)
        finished = np.concatenate([[0.0], np.cumsum(durations)])[last]
        on_last = np.clip(edges - starts[last], 0.0, durations[last])
        busy = np.where(started > 0, finished + on_last, 0.0)
        return edges[:-1], np.diff(busy) / window_s
