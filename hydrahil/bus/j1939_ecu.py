"""A J1939 ECU as a ticked node: address claim, transport protocol, diagnostics, requests.

:class:`J1939Ecu` is the base of hydrahil's J1939 devices (auxiliary valve sections,
the joystick). It composes the J1939-81 claim (:class:`~hydrahil.bus.j1939.AddressClaim`),
the J1939-21 transport (:class:`~hydrahil.bus.j1939_transport.TransportProtocol`) and
the J1939-73 log (:class:`~hydrahil.bus.j1939_diagnostics.DiagnosticLog`), and serves:

- requests (PGN 59904): address claimed, DM1, DM2 (by RTS/CTS to a requester when longer
  than a frame), DM3 and DM11 (clears, positively acknowledged), the subclass's own
  (:meth:`J1939Ecu.answer_request`); a request to this node for anything else is
  negatively acknowledged;
- DM1 every second and on every change of the active DTCs, by BAM when long;
- Commanded Address (PGN 65240, 9 bytes by BAM: the NAME, then the new address): the
  node with that NAME moves to the address and claims it anew.

The node ticks on its own clock (``period_s`` with ``drift_ppm``) in both drivers; a
subclass does its work in :meth:`J1939Ecu.device_tick` and takes parameter groups for it
in :meth:`J1939Ecu.on_message`.
"""
from __future__ import annotations

from collections.abc import Callable

import can

from hydrahil.bus import j1939_diagnostics as dm
from hydrahil.bus.j1939 import (
    GLOBAL_ADDRESS,
    PDU2_FIRST_FORMAT,
    PGN_ADDRESS_CLAIMED,
    PGN_REQUEST,
    AddressClaim,
    Name,
)
from hydrahil.bus.j1939_transport import PGN_TP_CM, PGN_TP_DT, Received, TransportProtocol
from hydrahil.bus.node import Clock, Send, TickedNode, not_started

PGN_COMMANDED_ADDRESS = 65240
ACK, NACK = 0, 1


def _split(can_id: int) -> tuple[int, int, int]:
    """``(pgn, destination, source)`` of a 29-bit identifier (destination global for PDU2)."""
    if (can_id >> 16) & 0xFF < PDU2_FIRST_FORMAT:
        return (can_id >> 8) & 0x3FF00, (can_id >> 8) & 0xFF, can_id & 0xFF
    return (can_id >> 8) & 0x3FFFF, GLOBAL_ADDRESS, can_id & 0xFF


class J1939Ecu(TickedNode):
    """One J1939 controller application with its own address, clock and diagnostics.

    Parameters
    ----------
    name : Name
        Its NAME (the lower wins an address contention).
    address : int
        Preferred source address.
    period_s : float
        Tick period of its own clock [s] (before drift).
    drift_ppm : float
        Clock error [ppm].
    phase_s : float or None
        First tick after start [s]; None: one period.
    cts_window : int
        Packets granted per CTS when it receives by RTS/CTS.
    label : str
        Name in reports.

    Attributes
    ----------
    listens : frozenset of int or None
        PGNs of single-frame groups passed to :meth:`on_message` (None: all); multi-packet
        groups always are.
    """

    listens: frozenset[int] | None = None

    def __init__(self, name: Name, address: int, period_s: float, drift_ppm: float = 0.0,
                 phase_s: float | None = None, cts_window: int = 16, label: str = ""):
        self.claim = AddressClaim(name, address)
        self.transport = TransportProtocol(address, self._gated, self._on_received, cts_window)
        self.diagnostics = dm.DiagnosticLog()
        self.period_s = period_s * (1.0 + drift_ppm * 1e-6)
        self.phase_s = phase_s
        self.frame_due: float | None = None
        self.overruns = 0
        self.label = label or f"ecu-{address:#04x}"
        self.held_back = 0
        self.send_errors = 0
        self.dm1_sent = 0
        self.requests_answered = 0
        self.moves: list[tuple[float, int]] = []
        self._send: Send = not_started
        self._clock: Clock = not_started
        self._next_dm1 = 0.0
        self._accepts: dict[int, bool] = {}   # accepts_frame's answers per 29-bit identifier
        self._accepts_address: int | None = None
        self._accepts_listens: frozenset[int] | None = None
        self._filter_watcher: Callable[[], None] | None = None

    @property
    def address(self) -> int:
        """The present source address."""
        return self.claim.address

    # -- the driver's calls ------------------------------------------------------------------------
    def start(self, now: float, send: Send, clock: Clock | None = None) -> None:
        """Claim the address at ``now`` [s]; DM1 from the first tick it may talk."""
        self._send = send
        self._clock = clock or (lambda: now)
        self._raw(self.claim.start(now))
        self._next_dm1 = now

    def on_frame(self, msg: can.Message, now: float) -> None:
        """Claims, requests, transport frames; single-frame groups for this node to :meth:`on_message`.

        A node hears every frame of the bus: the identifier is split with integer operations
        and a group outside :attr:`listens` is dropped before anything is built for it.
        """
        if not msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
            return
        pgn, destination, source = _split(msg.arbitration_id)
        if pgn == PGN_ADDRESS_CLAIMED:
            self._answer(self.claim.on_frame(msg, now))
        elif source == self.address:
            return   # another node talks from our address: its claim decides
        elif pgn == PGN_TP_CM or pgn == PGN_TP_DT:
            self.transport.on_frame(msg, now)
        elif destination == GLOBAL_ADDRESS or destination == self.address:
            if pgn == PGN_REQUEST:
                if len(msg.data) >= 3:
                    self._on_request(int.from_bytes(bytes(msg.data[:3]), "little"), source, destination, msg, now)
            elif self.listens is None or pgn in self.listens:
                self._on_received(Received(pgn, source, destination, bytes(msg.data), now))

    def accepts_frame(self, can_id: int, extended: bool, remote: bool) -> bool:
        """Whether :meth:`on_frame` may act on a frame with this identifier (the modelled link hands
        over only those): claims; else not from this node's address, to it or global, and a request,
        a transport frame or a group it :attr:`listens` to. Answers are kept per identifier while
        the address and :attr:`listens` stay."""
        if not extended or remote:
            return False
        if self.claim.address != self._accepts_address or self.listens is not self._accepts_listens:
            self._check_filter()
        accepted = self._accepts.get(can_id)
        if accepted is None:
            accepted = self._accepts[can_id] = self._accepts_id(can_id)
        return accepted

    def watch_filter(self, changed: Callable[[], None]) -> None:
        """Have ``changed()`` called whenever :meth:`accepts_frame`'s answers change (the address
        moves, or :attr:`listens` is set anew by the device's own code), so that a caller may keep them."""
        self._filter_watcher = changed

    def _check_filter(self) -> None:
        """Tell the filter's watcher when the address or :attr:`listens` changed since last asked."""
        if self.claim.address != self._accepts_address or self.listens is not self._accepts_listens:
            self._accepts.clear()
            self._accepts_address, self._accepts_listens = self.claim.address, self.listens
            if self._filter_watcher is not None:
                self._filter_watcher()

    def _accepts_id(self, can_id: int) -> bool:
        pgn, destination, source = _split(can_id)
        if pgn == PGN_ADDRESS_CLAIMED:
            return True
        address = self.claim.address
        if source == address or (destination != GLOBAL_ADDRESS and destination != address):
            return False
        listens = self.listens
        return (pgn == PGN_REQUEST or pgn == PGN_TP_CM or pgn == PGN_TP_DT or listens is None
                or pgn in listens)

    def on_tick(self, now: float) -> None:
        """Transport timing, the device's own tick, then DM1 when due or changed."""
        if not self.claim.may_talk(now):
            return
        self.transport.poll(now)
        self.device_tick(now)
        self._check_filter()
        if now >= self._next_dm1 or self.diagnostics.changed:
            self.send_dm1(now)

    def stop(self, now: float) -> None:
        """Nothing to release."""

    def on_send_error(self, exc: Exception) -> None:
        """A frame the driver could not send: counted."""
        self.send_errors += 1

    # -- what a device adds ------------------------------------------------------------------------
    def device_tick(self, now: float) -> None:
        """The device's work at each tick (before DM1 goes out, so a change it makes goes out now)."""

    def on_message(self, message: Received) -> None:
        """A parameter group for this node (single frame or reassembled)."""

    def answer_request(self, pgn: int, requester: int, now: float) -> bool:
        """Answer a request for ``pgn`` the base does not serve; whether it was answered."""
        return False

    # -- sending -----------------------------------------------------------------------------------
    def send_pg(self, pgn: int, data: bytes, now: float, destination: int = GLOBAL_ADDRESS,
                priority: int = dm.DM_PRIORITY) -> bool:
        """Send one parameter group (padded with 0xFF to 8 bytes when shorter); False when not sent."""
        if not self.claim.may_talk(now):
            self.held_back += 1
            return False
        payload = bytes(data) + b"\xff" * (8 - len(data)) if len(data) < 8 else bytes(data)
        return self.transport.send(pgn, payload, now, destination, priority)

    def send_dm1(self, now: float) -> None:
        """DM1 now (the next one a period later); waits a tick while an earlier BAM is under way."""
        payload = self.diagnostics.dm1()
        if len(payload) > 8 and self.transport.busy():
            return
        if self.send_pg(dm.PGN_DM1, payload, now):
            self.dm1_sent += 1
            self.diagnostics.changed = False
            self._next_dm1 = now + dm.DM1_PERIOD_S

    def _acknowledge(self, control: int, pgn: int, requester: int, now: float) -> None:
        data = bytes([control, 0xFF, 0xFF, 0xFF, requester]) + pgn.to_bytes(3, "little")
        self.send_pg(dm.PGN_ACKNOWLEDGEMENT, data, now, GLOBAL_ADDRESS)

    def _on_request(self, pgn: int, requester: int, destination: int, msg: can.Message, now: float) -> None:
        to_us = destination == self.address
        reply_to = requester if to_us else GLOBAL_ADDRESS
        if pgn == PGN_ADDRESS_CLAIMED:
            self._answer(self.claim.on_frame(msg, now))
            return
        if pgn == dm.PGN_DM1:
            answered = self.send_pg(dm.PGN_DM1, self.diagnostics.dm1(), now, reply_to)
        elif pgn == dm.PGN_DM2:
            answered = self.send_pg(dm.PGN_DM2, self.diagnostics.dm2(), now, reply_to)
        elif pgn in (dm.PGN_DM3, dm.PGN_DM11):
            (self.diagnostics.clear_previous if pgn == dm.PGN_DM3 else self.diagnostics.clear_active)()
            if to_us:
                self._acknowledge(ACK, pgn, requester, now)
            answered = True
        else:
            answered = self.answer_request(pgn, requester, now)
            self._check_filter()
            if not answered and to_us:
                self._acknowledge(NACK, pgn, requester, now)
        self.requests_answered += answered

    def _on_received(self, message: Received) -> None:
        if message.pgn == PGN_COMMANDED_ADDRESS:
            if len(message.data) >= 9 and Name.from_bytes(message.data[:8]).value == self.claim.name.value:
                self._move(message.data[8], message.time)
            return
        self.on_message(message)
        self._check_filter()

    def _move(self, address: int, now: float) -> None:
        if address >= 0xFE or address == self.address:
            return
        self.moves.append((now, address))
        self.transport.move_to(address)
        self._raw(self.claim.move_to(address, now))
        self._check_filter()

    # -- frames ------------------------------------------------------------------------------------
    def _gated(self, msg: can.Message) -> None:
        if self.claim.may_talk(self._clock()):
            self._raw(msg)
        else:
            self.held_back += 1

    def _answer(self, msg: can.Message | None) -> None:
        if msg is not None:
            self._raw(msg)

    def _raw(self, msg: can.Message) -> None:
        try:
            self._send(msg)
        except can.CanError as exc:
            self.on_send_error(exc)

    def summary(self) -> dict:
        """Address, claim state, transport counts, DTCs and frames held back."""
        return {"label": self.label, "address": self.address, "claim": self.claim.state,
                "dm1_sent": self.dm1_sent, "active_dtcs": [d.key for d in self.diagnostics.active.values()],
                "transport_completed": dict(self.transport.completed),
                "transport_aborted": {f"{d} {r}": n for (d, r), n in self.transport.aborted.items()},
                "held_back": self.held_back, "send_errors": self.send_errors, "moves": self.moves}
