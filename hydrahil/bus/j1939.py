"""SAE J1939 on top of the CAN matrix: 29-bit identifiers and the address claim (J1939-81).

Identifier (J1939-21): priority in bits 28-26, the parameter group number (PGN: extended
data page, data page, PDU format PF, PDU specific PS) in bits 25-8 and the source
address in bits 7-0. PF < 240 (PDU1) makes PS the destination address, which is then
not part of the PGN; PF >= 240 (PDU2) makes PS a group extension.

Address claim: before its first other frame a node sends *address claimed* (PGN 0xEE00
to the global address, priority 6, its 8-byte NAME as data) from the address it wants.
When another node claims the same address, the lower NAME wins: the winner repeats its
claim, the loser, unable to take another address (its identifiers are fixed by the
matrix), sends *cannot claim* (source address 254) and stays silent. A node with an
address in 0..127 or 248..253 may talk right after its claim, one in 128..247 after
250 ms without contention. A *request* for PGN 0xEE00 to the global or the node's
address is answered with its claim.

:class:`ClaimingNode` adds the claim to a hydrahil node (plant or controller) in both
clocks; the ``can-j1939`` package runs its own thread on wall-clock timers and cannot
follow a lockstep run, so it serves as the independent peer in the tests.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

import can

from hydrahil.bus.node import Clock, DurationStore, Send, TickedNode
from hydrahil.errors import ConfigError, DbcError
from hydrahil.matrix.codec import MatrixCodec, MessageCodec

PGN_ADDRESS_CLAIMED = 0xEE00
PGN_REQUEST = 0xEA00
GLOBAL_ADDRESS = 0xFF
NULL_ADDRESS = 0xFE        # source of *cannot claim*
CLAIM_PRIORITY = 6
#: Wait after an uncontested claim before other traffic, addresses 128..247 [s].
CLAIM_VETO_S = 0.25
PDU2_FIRST_FORMAT = 240


def make_id(priority: int, pgn: int, source: int, destination: int = GLOBAL_ADDRESS) -> int:
    """29-bit identifier of ``pgn`` from ``source``; ``destination`` fills PS for a PDU1 PGN."""
    if not (0 <= priority <= 7 and 0 <= pgn <= 0x3FFFF and 0 <= source <= 0xFF and 0 <= destination <= 0xFF):
        raise ValueError(f"not a J1939 identifier: priority {priority}, PGN {pgn:#x}, SA {source:#x}")
    if (pgn >> 8) & 0xFF < PDU2_FIRST_FORMAT:
        pgn = (pgn & 0x3FF00) | destination
    return (priority << 26) | (pgn << 8) | source


@dataclass(frozen=True)
class J1939Id:
    """Fields of a 29-bit identifier; ``destination`` is the global address for PDU2 PGNs."""

    priority: int
    pgn: int
    source: int
    destination: int

    @classmethod
    def parse(cls, can_id: int) -> J1939Id:
        """Split a 29-bit identifier."""
        pdu_format = (can_id >> 16) & 0xFF
        pgn = (can_id >> 8) & 0x3FFFF
        destination = GLOBAL_ADDRESS
        if pdu_format < PDU2_FIRST_FORMAT:
            destination, pgn = pgn & 0xFF, pgn & 0x3FF00
        return cls((can_id >> 26) & 0x7, pgn, can_id & 0xFF, destination)


@dataclass(frozen=True)
class Name:
    """The 64-bit J1939-81 NAME; the lower value wins an address contention.

    Fields from the least significant bit: identity number (21 bits), manufacturer code
    (11), ECU instance (3), function instance (5), function (8), one reserved bit,
    vehicle system (7), vehicle system instance (4), industry group (3), arbitrary
    address capable (1).
    """

    identity_number: int
    manufacturer_code: int = 0
    ecu_instance: int = 0
    function_instance: int = 0
    function: int = 0xFF
    vehicle_system: int = 0
    vehicle_system_instance: int = 0
    industry_group: int = 0
    arbitrary_address_capable: bool = False

    _LAYOUT = (("identity_number", 0, 21), ("manufacturer_code", 21, 11), ("ecu_instance", 32, 3),
               ("function_instance", 35, 5), ("function", 40, 8), ("vehicle_system", 49, 7),
               ("vehicle_system_instance", 56, 4), ("industry_group", 60, 3), ("arbitrary_address_capable", 63, 1))

    @property
    def value(self) -> int:
        """The NAME as one unsigned 64-bit number."""
        value = 0
        for field, shift, bits in self._LAYOUT:
            part = int(getattr(self, field))
            if not 0 <= part < 1 << bits:
                raise ConfigError(f"NAME field {field} = {part} does not fit {bits} bits")
            value |= part << shift
        return value

    def to_bytes(self) -> bytes:
        """The 8 data bytes of an address-claimed frame (least significant byte first)."""
        return self.value.to_bytes(8, "little")

    @classmethod
    def from_bytes(cls, data: bytes | bytearray) -> Name:
        """The NAME of an address-claimed frame's data."""
        value = int.from_bytes(bytes(data[:8]), "little")
        fields: dict[str, Any] = {field: (value >> shift) & ((1 << bits) - 1) for field, shift, bits in cls._LAYOUT}
        fields["arbitrary_address_capable"] = bool(fields["arbitrary_address_capable"])
        return cls(**fields)


class ClaimState:
    """States of one address claim."""

    CLAIMING = "claiming"    # claim sent, inside the 250 ms veto window
    CLAIMED = "claimed"
    LOST = "cannot claim"


class AddressClaim:
    """The address claim of one node with a fixed address, driven by the caller's clock.

    Parameters
    ----------
    name : Name
    address : int
        Source address the node's identifiers carry (0..253).
    """

    def __init__(self, name: Name, address: int):
        if not 0 <= address < NULL_ADDRESS:
            raise ConfigError(f"a J1939 source address is 0..253, got {address}")
        self.name = name
        self.address = address
        self.state = ClaimState.CLAIMING
        self.talk_from = float("inf")
        self.contentions_won = 0
        self.contender: Name | None = None

    def frame(self, now: float) -> can.Message:
        """The address-claimed frame for the present state (*cannot claim* once lost)."""
        source = NULL_ADDRESS if self.state == ClaimState.LOST else self.address
        return can.Message(arbitration_id=make_id(CLAIM_PRIORITY, PGN_ADDRESS_CLAIMED, source),
                           is_extended_id=True, data=self.name.to_bytes(), timestamp=now)

    def start(self, now: float) -> can.Message:
        """Begin the claim at ``now`` [s]; the frame to send."""
        self.state = ClaimState.CLAIMING
        immediate = self.address < 128 or self.address >= 248
        self.talk_from = now if immediate else now + CLAIM_VETO_S
        return self.frame(now)

    def move_to(self, address: int, now: float) -> can.Message:
        """Take ``address`` (a commanded address) and claim it anew at ``now`` [s]; the frame to send."""
        if not 0 <= address < NULL_ADDRESS:
            raise ConfigError(f"a J1939 source address is 0..253, got {address}")
        self.address = address
        self.contender = None
        return self.start(now)

    def may_talk(self, now: float) -> bool:
        """Whether frames other than the claim may be sent at ``now`` [s]."""
        if self.state == ClaimState.CLAIMING and now >= self.talk_from:
            self.state = ClaimState.CLAIMED
        return self.state == ClaimState.CLAIMED

    def on_frame(self, msg: can.Message, now: float) -> can.Message | None:
        """Handle a received claim or request; the frame to answer with, if any."""
        if not msg.is_extended_id:
            return None
        can_id = J1939Id.parse(msg.arbitration_id)
        if can_id.pgn == PGN_REQUEST:
            requested = int.from_bytes(bytes(msg.data[:3]), "little") if len(msg.data) >= 3 else -1
            if requested == PGN_ADDRESS_CLAIMED and can_id.destination in (GLOBAL_ADDRESS, self.address):
                return self.frame(now)
            return None
        if can_id.pgn != PGN_ADDRESS_CLAIMED or can_id.source != self.address or len(msg.data) < 8:
            return None
        if self.state == ClaimState.LOST:
            return None
        contender = Name.from_bytes(msg.data)
        if contender.value == self.name.value:
            return None  # our own claim echoed back
        self.contender = contender
        if self.name.value < contender.value:
            self.contentions_won += 1
            return self.frame(now)
        self.state = ClaimState.LOST
        return self.frame(now)


def is_claim_traffic(msg: can.Message) -> bool:
    """Whether ``msg`` is an address claim or a request (PF 0xEE or 0xEA)."""
    return msg.is_extended_id and ((msg.arbitration_id >> 16) & 0xFF) in (0xEE, 0xEA)


class MatrixNode(TickedNode, Protocol):
    """A node that sends messages of a CAN matrix (every node of :mod:`hydrahil.nodes`)."""

    codec: MatrixCodec
    tx: list[MessageCodec]


_Node = TypeVar("_Node", bound=MatrixNode)


def node_address(codecs: Sequence[MessageCodec]) -> int | None:
    """The one source address of a node's J1939 messages; None for a matrix that is not J1939.

    ``codecs`` are the node's sent :class:`~hydrahil.matrix.codec.MessageCodec`.
    """
    j1939 = [c for c in codecs if c.message.protocol == "j1939"]
    if not j1939:
        return None
    if len(j1939) != len(codecs) or not all(c.is_extended_id for c in j1939):
        raise DbcError(f"messages {', '.join(c.name for c in codecs)} of one node mix J1939 and other frames")
    addresses = {c.frame_id & 0xFF for c in j1939}
    if len(addresses) != 1:
        raise DbcError(f"messages {', '.join(c.name for c in codecs)} of one node carry source addresses "
                       f"{', '.join(f'{a:#04x}' for a in sorted(addresses))}; one node claims one address")
    address = addresses.pop()
    if address >= NULL_ADDRESS:
        raise DbcError(f"messages {', '.join(c.name for c in codecs)} of one node carry source address "
                       f"{address:#04x}, which no node may claim (0x00..0xfd)")
    return address


class ClaimingNode(TickedNode):
    """A hydrahil node that claims its J1939 address before it talks.

    Every attribute not its own is the wrapped node's (the :class:`~hydrahil.bus.node.TickedNode`
    ones declared here), so drivers, reports and fault stages see the node itself.
    Frames the node sends before its address is claimed, or after it
    lost the address, are held back (counted in :attr:`held_back`).

    Parameters
    ----------
    node : Node
        Plant or controller node; its sent messages give the source address.
    name : Name, optional
        Default: identity number = the address, function not available, not
        arbitrary-address capable.
    """

    _OWN = ("node", "claim", "held_back", "_send", "_clock")

    def __init__(self, node: MatrixNode, name: Name | None = None):
        address = node_address(node.tx)
        if address is None:
            raise DbcError(f"{node.codec.path.name} is not a J1939 matrix (no J1939 frames sent by the node)")
        object.__setattr__(self, "node", node)
        object.__setattr__(self, "claim", AddressClaim(name or Name(identity_number=address), address))
        object.__setattr__(self, "held_back", 0)
        object.__setattr__(self, "_send", None)
        object.__setattr__(self, "_clock", None)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.node, name)

    def __setattr__(self, name, value):
        if name in self._OWN:
            object.__setattr__(self, name, value)
        else:
            setattr(self.node, name, value)

    @property
    def period_s(self) -> float:
        return self.node.period_s

    @period_s.setter
    def period_s(self, value: float) -> None:
        self.node.period_s = value

    @property
    def phase_s(self) -> float | None:
        return self.node.phase_s

    @phase_s.setter
    def phase_s(self, value: float | None) -> None:
        self.node.phase_s = value

    @property
    def frame_due(self) -> float | None:
        return self.node.frame_due

    @frame_due.setter
    def frame_due(self, value: float | None) -> None:
        self.node.frame_due = value

    @property
    def overruns(self) -> int:
        return self.node.overruns

    @overruns.setter
    def overruns(self, value: int) -> None:
        self.node.overruns = value

    def duration_store(self) -> DurationStore:
        return self.node.duration_store()

    def on_send_error(self, exc: Exception) -> None:
        self.node.on_send_error(exc)

    def start(self, now: float, send: Send, clock: Clock | None = None) -> None:
        """Send the claim at ``now`` [s], then start the node behind the claim's gate."""
        self._send = send
        self._clock = clock or (lambda: now)
        send(self.claim.start(now))
        self.node.start(now, self._gated, clock)
        object.__setattr__(self, "on_tick", self.node.on_tick)   # the tick path stays the node's

    def _gated(self, msg: can.Message) -> None:
        if self.claim.may_talk(self._clock()):
            self._send(msg)
        else:
            self.held_back += 1

    def on_frame(self, msg: can.Message, now: float) -> None:
        """Claims and requests go to the claim, every other frame to the node."""
        if is_claim_traffic(msg):
            answer = self.claim.on_frame(msg, now)
            if answer is not None:
                try:
                    self._send(answer)
                except can.CanError as exc:
                    self.node.on_send_error(exc)
            return
        self.node.on_frame(msg, now)

    def on_tick(self, now: float) -> None:
        """The node's tick."""
        self.node.on_tick(now)

    def stop(self, now: float) -> None:
        """The node's stop."""
        self.node.stop(now)


def claiming(node: _Node) -> _Node | ClaimingNode:
    """``node`` wrapped in a :class:`ClaimingNode` when its matrix is J1939, else ``node``."""
    return node if node_address(node.tx) is None else ClaimingNode(node)
