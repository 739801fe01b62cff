"""The PDOs of a CANopen slave (CiA 301): TPDOs by transmission type, RPDOs, their rules.

The mapping is read from the data store (0x1600.., 0x1A00..) whenever it may have
changed, so a master's re-mapping over SDO takes effect. TPDOs go out on SYNC (type 0
once an application event marked them, 1..240 every n-th SYNC) or on the slave's ticks
(254/255: on an application event or the event timer, sub-index 5 [ms], at the first
tick within half a tick of its due time); synchronous RPDOs wait for the next SYNC.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from canopen.sdo import SdoAbortedError
from canopen.sdo import constants as sdo

from hydrahil.devices.slave.cob_id import COB_ID_INVALID, split_cob_id
from hydrahil.devices.slave.local_node import LocalStore

RPDO_COMM, RPDO_MAP, TPDO_COMM, TPDO_MAP = 0x1400, 0x1600, 0x1800, 0x1A00
PDO_RANGE = 512
PDO_MAX_BITS = 64
#: Indices below this one are the dummy (filler) data types a mapping may name.
DUMMY_LIMIT = 0x0020


@dataclass
class PdoConfig:
    """One PDO's communication and mapping parameters as the data store holds them now.

    Attributes
    ----------
    number : int
        PDO number, 1..512.
    cob_id, extended, valid : int, bool, bool
        Identifier, 29-bit frame, and valid bit (bit 31 clear) of sub-index 1.
    transmission_type : int
        Sub-index 2: 0 acyclic synchronous, 1..240 every n-th SYNC, 254/255 event-driven.
    event_timer_ms : int
        Sub-index 5 (TPDO): period of event-driven transmission [ms], 0 = none.
    entries : list of (index, subindex, bits)
        Mapped objects in frame order; index below 0x20 is a dummy (filler).
    """

    number: int
    cob_id: int
    extended: bool
    valid: bool
    transmission_type: int
    event_timer_ms: int = 0
    entries: list = field(default_factory=list)

    @property
    def bits(self) -> int:
        return sum(bits for _, _, bits in self.entries)

    @property
    def synchronous(self) -> bool:
        return self.transmission_type <= 240

    @property
    def event_driven(self) -> bool:
        return self.transmission_type >= 254


def is_pdo_parameter(index: int) -> bool:
    """Object ``index`` is a PDO's communication or mapping parameter."""
    return RPDO_COMM <= index < RPDO_MAP + PDO_RANGE or TPDO_COMM <= index < TPDO_MAP + PDO_RANGE


class Pdos:
    """The slave's TPDOs and RPDOs: what to send when, what a received one writes.

    Parameters
    ----------
    store : LocalStore
    transmit : callable
        ``transmit(can_id, data, extended)``: the slave sends a frame.
    counts : dict
        The slave's counts: ``tpdo``, ``rpdo``, ``rpdo_refused`` go up here.
    on_rpdo : callable
        ``on_rpdo(number, now)``: RPDO ``number`` wrote its objects at ``now`` [s].
    """

    def __init__(self, store: LocalStore, transmit: Callable[[int, bytes, bool], None], counts: dict,
                 on_rpdo: Callable[[int, float], None]):
        self.store = store
        self._transmit = transmit
        self.counts = counts
        self._on_rpdo = on_rpdo
        self._tpdos: list[PdoConfig] | None = None
        self._rpdos: dict[tuple[int, bool], PdoConfig] | None = None
        self._sync_count: dict[int, int] = {}
        self._next_event: dict[int, float] = {}
        self._pending: set[int] = set()
        self._changed: set[int] = set()
        self._buffered: dict[int, bytes] = {}

    # --- configuration -----------------------------------------------------------------------
    def tpdos(self) -> list[PdoConfig]:
        """Every TPDO the dictionary has, as the store holds it now."""
        if self._tpdos is None:
            self._tpdos = self._read(TPDO_COMM, TPDO_MAP)
        return self._tpdos

    def rpdos(self) -> dict[tuple[int, bool], PdoConfig]:
        """The valid RPDOs by (identifier, 29-bit)."""
        if self._rpdos is None:
            self._rpdos = {(p.cob_id, p.extended): p for p in self._read(RPDO_COMM, RPDO_MAP) if p.valid}
        return self._rpdos

    def forget(self) -> None:
        """A PDO parameter may have changed: read them again when next needed."""
        self._tpdos = self._rpdos = None

    def _read(self, comm_base: int, map_base: int) -> list[PdoConfig]:
        store, pdos = self.store, []
        for k in range(PDO_RANGE):
            if comm_base + k not in store or map_base + k not in store:
                continue
            cob_id, extended = split_cob_id(cob := store.unsigned(comm_base + k, 1))
            pdo = PdoConfig(k + 1, cob_id, extended, not cob & COB_ID_INVALID, store.unsigned(comm_base + k, 2))
            if comm_base == TPDO_COMM and 5 in store.subindices(comm_base + k):
                pdo.event_timer_ms = store.unsigned(comm_base + k, 5)
            for subindex in range(1, store.unsigned(map_base + k, 0) + 1):
                entry = store.unsigned(map_base + k, subindex)
                pdo.entries.append((entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF))
            pdos.append(pdo)
        return pdos

    # --- transmission ------------------------------------------------------------------------
    def enter_operational(self) -> None:
        """OPERATIONAL entered: SYNC counts and buffers start afresh, every event-driven TPDO goes once."""
        self._sync_count.clear()
        self._changed.clear()
        self._buffered.clear()
        self._pending = {p.number for p in self.tpdos() if p.event_driven}

    def mark_changed(self, index: int, subindex: int) -> None:
        """An application event on ``index``:``subindex``: event-driven TPDOs mapping it at the
        next tick, acyclic synchronous ones at the next SYNC."""
        for pdo in self.tpdos():
            if any(i == index and s == subindex for i, s, _ in pdo.entries):
                if pdo.event_driven:
                    self._pending.add(pdo.number)
                elif pdo.transmission_type == 0:
                    self._changed.add(pdo.number)

    def tpdo(self, number: int) -> PdoConfig | None:
        """TPDO ``number``, None if the dictionary has none."""
        return next((p for p in self.tpdos() if p.number == number), None)

    def send(self, pdo: PdoConfig) -> None:
        """Send ``pdo`` with its mapped objects' present values."""
        packed, offset = 0, 0
        for index, subindex, bits in pdo.entries:
            if index >= DUMMY_LIMIT:
                try:
                    raw = self.store.raw(index, subindex)
                except SdoAbortedError:
                    raw = b""
                packed |= (int.from_bytes(raw, "little") & ((1 << bits) - 1)) << offset
            offset += bits
        self.counts["tpdo"] += 1
        self._transmit(pdo.cob_id, packed.to_bytes((offset + 7) // 8, "little"), pdo.extended)

    def event_tick(self, now: float, period_s: float) -> None:
        """The event-driven TPDOs due at the tick at ``now`` [s] (tick period ``period_s`` [s])."""
        for pdo in self.tpdos():
            if not pdo.valid or not pdo.event_driven:
                continue
            due = self._next_event.get(pdo.number)
            timer_due = pdo.event_timer_ms > 0 and (due is None or now >= due - period_s / 2)
            if pdo.number in self._pending or timer_due:
                self._pending.discard(pdo.number)
                self.send(pdo)
                self._next_event[pdo.number] = now + pdo.event_timer_ms * 1e-3

    def apply_buffered(self, now: float) -> None:
        """A SYNC at ``now`` [s]: the synchronous RPDOs received since the last one write their objects."""
        rpdos = {p.number: p for p in self.rpdos().values()}
        for number in sorted(self._buffered):
            if number in rpdos:
                self._apply(rpdos[number], self._buffered[number], now)
        self._buffered.clear()

    def send_synchronous(self) -> None:
        """A SYNC: the synchronous TPDOs due at it go out."""
        for pdo in self.tpdos():
            if not pdo.valid or not pdo.synchronous:
                continue
            if pdo.transmission_type == 0:
                if pdo.number in self._changed:
                    self._changed.discard(pdo.number)
                    self.send(pdo)
                continue
            count = self._sync_count.get(pdo.number, 0) + 1
            if count >= pdo.transmission_type:
                count = 0
                self.send(pdo)
            self._sync_count[pdo.number] = count

    # --- reception ---------------------------------------------------------------------------
    def receive(self, pdo: PdoConfig, data: bytes, now: float) -> bool:
        """RPDO frame ``data`` at ``now`` [s]: applied, or buffered until the next SYNC;
        False if it is shorter than the mapping (nothing written)."""
        if len(data) * 8 < pdo.bits:
            return False
        if pdo.synchronous:
            self._buffered[pdo.number] = data
        else:
            self._apply(pdo, data, now)
        return True

    def _apply(self, pdo: PdoConfig, data: bytes, now: float) -> None:
        packed, offset = int.from_bytes(data, "little"), 0
        self.counts["rpdo"] += 1
        for index, subindex, bits in pdo.entries:
            if index >= DUMMY_LIMIT:
                obj = self.store.find(index, subindex)
                value = (packed >> offset) & ((1 << bits) - 1)
                try:
                    self.store.write(index, subindex, value.to_bytes(max(len(obj) // 8, 1), "little"))
                except SdoAbortedError:
                    self.counts["rpdo_refused"] += 1
            offset += bits
        self._on_rpdo(pdo.number, now)

    # --- the rules of a write over SDO ---------------------------------------------------------
    def check_write(self, index: int, subindex: int, data: bytes) -> None:
        """Refuse a PDO parameter the device cannot honour, with the CiA 301 abort code.

        A mapping changes only as CiA 301 lays down: PDO invalid (COB-ID bit 31), number of
        entries 0, entries, number of entries (checked: at most 64 bits), PDO valid.
        """
        u = self.store.unsigned
        is_map = RPDO_MAP <= index < RPDO_MAP + PDO_RANGE or TPDO_MAP <= index < TPDO_MAP + PDO_RANGE
        is_comm = RPDO_COMM <= index < RPDO_COMM + PDO_RANGE or TPDO_COMM <= index < TPDO_COMM + PDO_RANGE
        receive = index < TPDO_COMM
        if is_comm and subindex == 1:
            old, new = u(index, 1), int.from_bytes(data, "little")
            if not old & COB_ID_INVALID and not new & COB_ID_INVALID and (old ^ new) & 0x3FFFFFFF:
                raise SdoAbortedError(sdo.ABORT_INVALID_VALUE)   # change the COB-ID of a valid PDO
        elif is_comm and subindex == 2 and 241 <= data[0] <= 251:
            raise SdoAbortedError(sdo.ABORT_INVALID_VALUE)       # reserved transmission types
        elif is_map and (not u(index - (RPDO_MAP - RPDO_COMM), 1) & COB_ID_INVALID
                         or (subindex and u(index, 0))):
            raise SdoAbortedError(sdo.ABORT_APPLICATION_DEVICE_STATE)   # CiA 301 order: invalid PDO, 0 entries
        elif is_map and subindex == 0:
            count = data[0]
            if count > max(self.store.subindices(index)):
                raise SdoAbortedError(sdo.ABORT_VALUE_TOO_HIGH)
            if sum(u(index, k) & 0xFF for k in range(1, count + 1)) > PDO_MAX_BITS:
                raise SdoAbortedError(sdo.ABORT_PDO_LENGTH_EXCEEDED)
        elif is_map:
            entry = int.from_bytes(data, "little")
            self._check_mapping(entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF, receive)

    def _check_mapping(self, index: int, subindex: int, bits: int, receive: bool) -> None:
        if index == 0:
            return
        obj = self.store.find(index, subindex)   # 0x06020000 / 0x06090011
        if index < DUMMY_LIMIT:
            if not receive:
                raise SdoAbortedError(sdo.ABORT_PDO_CANNOT_MAP)
        elif not obj.pdo_mappable or not (obj.writable if receive else obj.readable):
            raise SdoAbortedError(sdo.ABORT_PDO_CANNOT_MAP)
        if bits != len(obj):
            raise SdoAbortedError(sdo.ABORT_PARAMETER_INCOMPATIBLE)
