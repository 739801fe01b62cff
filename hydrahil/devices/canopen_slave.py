"""A CANopen slave (CiA 301) clocked by ticks, on top of ``canopen.LocalNode``.

``canopen``'s local node keeps the object dictionary's data store and answers SDO
(expedited and segmented); everything else a device does on the bus is here: boot-up,
the NMT state machine with reset node and reset communication, the heartbeat producer
(0x1017) and consumer (0x1016), the SYNC consumer (0x1005), TPDOs by transmission type
with their mapping read from 0x1A00.. (so a master's re-mapping over SDO takes effect),
RPDOs from 0x1400../0x1600.., and the EMCY producer (0x1014, 0x1001, 0x1003).

All of it happens in ``start`` / ``on_frame`` / ``on_tick``: no thread, no
``send_periodic``, no wall clock, so a lockstep run is a pure function of its inputs.
Times are quantised to ticks: a heartbeat or an event timer fires at the first tick
within half a tick of its due time.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field

import can
import canopen
from canopen import objectdictionary
from canopen.sdo import SdoAbortedError
from canopen.sdo import constants as sdo

from hydrahil.bus.node import Clock, Send, TickedNode
from hydrahil.errors import ConfigError
from hydrahil.metrics.streaming import DurationHistogram

INITIALISING, PRE_OPERATIONAL = "INITIALISING", "PRE-OPERATIONAL"
OPERATIONAL, STOPPED = "OPERATIONAL", "STOPPED"
#: NMT state -> the state byte of boot-up (0) and heartbeat frames.
STATE_BYTE = {INITIALISING: 0x00, STOPPED: 0x04, OPERATIONAL: 0x05, PRE_OPERATIONAL: 0x7F}
#: NMT command specifiers (CiA 301).
NMT_START, NMT_STOP, NMT_PRE_OPERATIONAL, NMT_RESET_NODE, NMT_RESET_COMMUNICATION = 0x01, 0x02, 0x80, 0x81, 0x82

NMT_COB_ID, DEFAULT_SYNC_COB_ID = 0x000, 0x080
SDO_RX_BASE, SDO_TX_BASE, HEARTBEAT_BASE, EMCY_BASE = 0x600, 0x580, 0x700, 0x080
RPDO_COMM, RPDO_MAP, TPDO_COMM, TPDO_MAP = 0x1400, 0x1600, 0x1800, 0x1A00
PDO_RANGE = 512
COMMUNICATION_OBJECTS = range(0x1000, 0x2000)
#: COB-ID bits of PDO, SYNC and EMCY objects.
COB_ID_INVALID, COB_ID_EXTENDED = 1 << 31, 1 << 29
PDO_MAX_BITS = 64
#: Indices below this one are the dummy (filler) data types a mapping may name.
DUMMY_LIMIT = 0x0020
#: Error register bits (0x1001).
ERROR_GENERIC, ERROR_COMMUNICATION = 0x01, 0x10
#: EMCY codes the communication layer raises itself.
EMCY_HEARTBEAT_LOST, EMCY_PDO_LENGTH = 0x8130, 0x8210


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


class _SlaveNetwork(canopen.Network):
    """The ``canopen.Network`` the local node talks through: every frame goes to the slave's
    ``send`` at the slave's present time; a periodic task is refused (no threads)."""

    def __init__(self, slave: CanopenSlave):
        super().__init__(bus=None)
        self._slave = slave

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        self._slave.transmit(can_id, bytes(data))

    def send_periodic(self, can_id, data, period, remote=False):
        raise RuntimeError("a tick-driven slave sends nothing periodically by itself")


class CanopenSlave(TickedNode):
    """A CANopen slave node, run by the drivers as a :class:`~hydrahil.bus.node.TickedNode`.

    Parameters
    ----------
    od : canopen.ObjectDictionary
        The device's object dictionary (a fresh one per node, e.g. from
        :func:`hydrahil.devices.eds.load_eds` with this ``node_id``).
    node_id : int
        CANopen node ID, 1..127.
    period_s : float
        Tick period [s]: physics, heartbeat and event timers run on it.
    name : str, optional
        Name in reports.

    Profiles override the hooks :meth:`device_tick`, :meth:`on_sync`, :meth:`on_rpdo`,
    :meth:`on_nmt_state`, :meth:`on_reset_node`, :meth:`on_heartbeat_lost`, and refuse an
    SDO or RPDO write by raising ``SdoAbortedError(code)`` from a callback registered with
    ``self.local.add_write_callback`` (called with ``index, subindex, od, data`` before
    the value is stored). :attr:`sdo_writing` tells a callback an SDO write is under way.
    """

    def __init__(self, od: canopen.ObjectDictionary, node_id: int, period_s: float, name: str = ""):
        if not 1 <= node_id <= 127:
            raise ConfigError(f"CANopen node ID {node_id} out of range 1..127")
        if period_s <= 0:
            raise ConfigError(f"tick period {period_s} s must be positive")
        if od.node_id is not None and od.node_id != node_id:
            raise ConfigError(f"object dictionary resolved for node ID {od.node_id}, not {node_id}: "
                              f"load it with load_eds(name, {node_id})")
        self.node_id = node_id
        self.period_s = period_s
        self.name = name or f"canopen-{node_id}"
        self.local = canopen.LocalNode(node_id, od)
        # NmtSlave would start a send_periodic heartbeat on a 0x1017 write: this class owns NMT.
        self.local._write_callbacks.remove(self.local.nmt.on_write)
        self.local.associate_network(_SlaveNetwork(self))
        self.local.add_write_callback(self._check_write)
        self.nmt_state = INITIALISING
        self.overruns = 0
        self.sdo_writing = False
        #: Stages in this node's path (see :mod:`hydrahil.faults`): ``wrap_send``, ``before_tick``.
        self.stages: list = []
        self.counts = dict.fromkeys(
            ("frames_sent", "send_errors", "boot_ups", "heartbeats", "nmt_commands", "sync", "sdo_requests",
             "sdo_aborts", "rpdo", "rpdo_refused", "tpdo", "emcy", "emcy_suppressed", "heartbeats_lost",
             "malformed"), 0)
        self.last_abort_code = 0
        self._send: Send | None = None
        self._now = 0.0
        self._tpdos: list[PdoConfig] | None = None
        #: SYNC COB-ID (0x1005) and consumed heartbeats (0x1016), read once per change
        self._sync_cob: tuple[int, bool] | None = None
        self._consumers: dict[int, float] | None = None
        self._rpdos: dict[tuple[int, bool], PdoConfig] | None = None
        self._sync_count: dict[int, int] = {}
        self._next_event: dict[int, float] = {}
        self._pending: set[int] = set()
        self._changed: set[int] = set()
        self._buffered_rpdo: dict[int, bytes] = {}
        self._next_heartbeat: float | None = None
        self._consumed: dict[int, float] = {}   # producer node ID -> last heartbeat [s]
        self._lost: set[int] = set()
        self._sdo_segment: str | None = None      # "upload" / "download" while a segmented transfer runs
        self._sdo_request = b""

    # --- Node protocol -------------------------------------------------------------------
    def duration_store(self) -> DurationHistogram:
        """Tick lateness [s], counted in bins (constant memory)."""
        return DurationHistogram()

    def start(self, now: float, send: Send, clock: Clock | None = None) -> None:
        """Boot at ``now`` [s]: boot-up frame, then PRE-OPERATIONAL; frames go to ``send``."""
        for stage in self.stages:
            send = stage.wrap_send(send)
        self._send = send
        self._now = now
        self._boot(now)

    def on_frame(self, msg: can.Message, now: float) -> None:
        """Handle NMT, SYNC, SDO, RPDO and consumed heartbeats; a malformed frame is counted."""
        self._now = now
        if msg.is_error_frame or msg.is_remote_frame:
            return
        can_id, data, basic = msg.arbitration_id, bytes(msg.data), not msg.is_extended_id
        try:
            if can_id == NMT_COB_ID and basic:
                self._on_nmt(data, now)
            elif basic and HEARTBEAT_BASE < can_id <= HEARTBEAT_BASE + 127:   # NMT error control: any state
                self._on_heartbeat(can_id - HEARTBEAT_BASE, data, now)
            elif self.nmt_state == STOPPED:
                return
            elif can_id == SDO_RX_BASE + self.node_id and basic:
                self._on_sdo(data)
            elif (can_id, msg.is_extended_id) == self._sync_id():
                self._on_sync(data, now)
            elif self.nmt_state == OPERATIONAL and (can_id, msg.is_extended_id) in self._rpdo_table():
                self._on_rpdo(self._rpdo_table()[can_id, msg.is_extended_id], data, now)
        except (SdoAbortedError, struct.error, ValueError, KeyError, TypeError, objectdictionary.ObjectDictionaryError):
            self.counts["malformed"] += 1

    def on_tick(self, now: float) -> None:
        """One tick at ``now`` [s]: stages, :meth:`device_tick`, heartbeat, event-driven TPDOs."""
        self._now = now
        for stage in self.stages:
            stage.before_tick(self, now)
        self.device_tick(now)
        self._heartbeat_tick(now)
        self._consumer_tick(now)
        if self.nmt_state == OPERATIONAL:
            self._event_tick(now)

    def stop(self, now: float) -> None:
        """End of the run at ``now`` [s]."""
        self._now = now

    def on_send_error(self, exc: Exception) -> None:
        """A frame could not be sent (bus-off, full buffers): counted, not fatal."""
        self.counts["send_errors"] += 1

    # --- hooks a profile overrides ---------------------------------------------------------
    def device_tick(self, now: float) -> None:
        """Every tick, in any NMT state: the device's own work (physics) at ``now`` [s]."""

    def on_sync(self, now: float) -> None:
        """A SYNC in OPERATIONAL, after synchronous RPDOs were applied, before synchronous TPDOs go out."""

    def on_rpdo(self, number: int, now: float) -> None:
        """RPDO ``number`` (1..512) has written its objects into the store."""

    def on_nmt_state(self, old: str, new: str) -> None:
        """The NMT state changed from ``old`` to ``new``."""

    def on_reset_node(self) -> None:
        """Application reset (NMT reset node): the profile goes back to its initial state."""

    def on_heartbeat_lost(self, producer_id: int, now: float) -> None:
        """The heartbeat of node ``producer_id`` (monitored through 0x1016) stopped at ``now`` [s]."""

    # --- services ----------------------------------------------------------------------------
    def value(self, index: int, subindex: int = 0):
        """The decoded value of ``index``:``subindex`` (read callbacks, store, EDS default)."""
        obj = self.local._find_object(index, subindex)
        return obj.decode_raw(self.local.get_data(index, subindex))

    def set_value(self, index: int, subindex: int, value) -> None:
        """Store the device's own ``value`` in ``index``:``subindex``.

        A local write: access rights and the write callbacks do not apply (a read-only
        actual value is written this way). Use :meth:`mark_changed` to send event-driven
        TPDOs that map it.
        """
        obj = self.local._find_object(index, subindex)
        if obj.data_type in objectdictionary.INTEGER_TYPES:
            raw = obj.STRUCT_TYPES[obj.data_type].pack(int(value))
        elif obj.data_type in objectdictionary.NUMBER_TYPES:
            raw = obj.STRUCT_TYPES[obj.data_type].pack(value)
        else:
            raw = obj.encode_raw(value)
        self.local.data_store.setdefault(index, {})[subindex] = raw
        self._forget_settings(index)

    def mark_changed(self, index: int, subindex: int = 0) -> None:
        """An application event: event-driven (254/255) TPDOs mapping ``index``:``subindex`` go
        out at the next tick, acyclic synchronous ones (type 0) at the next SYNC."""
        for pdo in self._tpdo_list():
            if any(i == index and s == subindex for i, s, _ in pdo.entries):
                if pdo.event_driven:
                    self._pending.add(pdo.number)
                elif pdo.transmission_type == 0:
                    self._changed.add(pdo.number)

    def send_tpdo(self, number: int) -> bool:
        """Send TPDO ``number`` now if it is valid and the node OPERATIONAL; whether it went out."""
        pdo = next((p for p in self._tpdo_list() if p.number == number), None)
        if pdo is None or not pdo.valid or self.nmt_state != OPERATIONAL:
            return False
        self._transmit_pdo(pdo)
        return True

    def emcy(self, code: int, register: int, data: bytes = b"") -> None:
        """Raise an emergency: error register 0x1001, history 0x1003, EMCY frame (if allowed).

        Parameters
        ----------
        code : int
            EMCY error code (CiA 301 / the device profile), 16 bits.
        register : int
            Error register bits besides bit 0 (generic, always set with an error).
        data : bytes
            Up to 5 bytes of manufacturer-specific error data.
        """
        register = (register | ERROR_GENERIC) & 0xFF
        self._store(0x1001, 0, bytes([register]))
        self._push_error(code)
        self._send_emcy(code, register, data)

    def clear_emcy(self) -> None:
        """Error reset: error register 0, EMCY frame with code 0x0000."""
        self._store(0x1001, 0, b"\x00")
        self._send_emcy(0x0000, 0, b"")

    def summary(self) -> dict:
        """Counts of this run: frames, NMT, SYNC, SDO requests and aborts, PDOs, EMCY, heartbeats."""
        return {"name": self.name, "node_id": self.node_id, "nmt_state": self.nmt_state,
                "overruns": self.overruns, **self.counts, "last_abort_code": self.last_abort_code}

    def transmit(self, can_id: int, data: bytes, extended: bool = False) -> None:
        """Send one frame stamped with the present time; an SDO abort is counted."""
        if self._send is None:
            raise RuntimeError(f"{self.name}: sent before start")
        if can_id == SDO_TX_BASE + self.node_id and not extended:
            self._sdo_response_sent(data)
        msg = can.Message(arbitration_id=can_id, is_extended_id=extended, data=data, timestamp=self._now)
        self.counts["frames_sent"] += 1
        try:
            self._send(msg)
        except can.CanError as exc:
            self.on_send_error(exc)

    # --- NMT ---------------------------------------------------------------------------------
    def _boot(self, now: float) -> None:
        self._enter(INITIALISING)
        self.counts["boot_ups"] += 1
        self.transmit(HEARTBEAT_BASE + self.node_id, b"\x00")
        self._restart_heartbeat(now)
        self._enter(PRE_OPERATIONAL)

    def _enter(self, new: str) -> None:
        old, self.nmt_state = self.nmt_state, new
        if new == old:
            return
        if new == OPERATIONAL:
            self._sync_count.clear()
            self._changed.clear()
            self._buffered_rpdo.clear()
            self._pending = {p.number for p in self._tpdo_list() if p.event_driven}
        self.on_nmt_state(old, new)

    def _on_nmt(self, data: bytes, now: float) -> None:
        if len(data) != 2:
            self.counts["malformed"] += 1
            return
        command, target = data
        if target not in (0, self.node_id):
            return
        self.counts["nmt_commands"] += 1
        if command == NMT_START:
            self._enter(OPERATIONAL)
        elif command == NMT_STOP:
            self._enter(STOPPED)
        elif command == NMT_PRE_OPERATIONAL:
            self._enter(PRE_OPERATIONAL)
        elif command in (NMT_RESET_NODE, NMT_RESET_COMMUNICATION):
            self._reset(application=command == NMT_RESET_NODE, now=now)
        else:
            self.counts["malformed"] += 1

    def _reset(self, application: bool, now: float) -> None:
        """Reset communication: objects 0x1000-0x1FFF back to their EDS defaults; reset node:
        every object, and :meth:`on_reset_node`. Then boot again."""
        store = self.local.data_store
        for index in list(store):
            if application or index in COMMUNICATION_OBJECTS:
                del store[index]
        self._invalidate_settings()
        self._consumed.clear()
        self._lost.clear()
        self._sdo_segment = None
        self._enter(INITIALISING)
        if application:
            self.on_reset_node()
        self._boot(now)

    # --- heartbeat -------------------------------------------------------------------------
    def _heartbeat_ms(self) -> int:
        return self._u(0x1017, 0) if 0x1017 in self.local.object_dictionary else 0

    def _restart_heartbeat(self, now: float, period_ms: int | None = None) -> None:
        period_ms = self._heartbeat_ms() if period_ms is None else period_ms
        self._next_heartbeat = now + period_ms * 1e-3 if period_ms > 0 else None

    def _heartbeat_tick(self, now: float) -> None:
        if self._next_heartbeat is None or now < self._next_heartbeat - self.period_s / 2:
            return
        self.counts["heartbeats"] += 1
        self.transmit(HEARTBEAT_BASE + self.node_id, bytes([STATE_BYTE[self.nmt_state]]))
        period_s = self._heartbeat_ms() * 1e-3
        self._next_heartbeat = max(self._next_heartbeat + period_s, now + period_s / 2)

    def _consumer_times(self) -> dict[int, float]:
        """Monitored producers (0x1016): node ID -> heartbeat time [s]."""
        if self._consumers is None:
            self._consumers = self._read_consumer_times()
        return self._consumers

    def _read_consumer_times(self) -> dict[int, float]:
        times = {}
        for subindex in self._subindices(0x1016)[1:]:
            entry = self._u(0x1016, subindex)
            producer, time_ms = (entry >> 16) & 0x7F, entry & 0xFFFF
            if producer and time_ms:
                times[producer] = time_ms * 1e-3
        return times

    def _on_heartbeat(self, producer: int, data: bytes, now: float) -> None:
        if producer in self._consumer_times() and len(data) == 1:
            self._consumed[producer] = now
            self._lost.discard(producer)

    def _consumer_tick(self, now: float) -> None:
        if not self._consumed:
            return
        for producer, time_s in self._consumer_times().items():
            seen = self._consumed.get(producer)
            if seen is not None and producer not in self._lost and now - seen > time_s:
                self._lost.add(producer)
                self.counts["heartbeats_lost"] += 1
                if self.nmt_state != STOPPED:
                    self.emcy(EMCY_HEARTBEAT_LOST, ERROR_COMMUNICATION, bytes([producer]))
                self.on_heartbeat_lost(producer, now)

    # --- SYNC and PDOs -------------------------------------------------------------------------
    def _sync_id(self) -> tuple[int, bool]:
        if self._sync_cob is None:
            self._sync_cob = self._read_sync_id()
        return self._sync_cob

    def _read_sync_id(self) -> tuple[int, bool]:
        if 0x1005 not in self.local.object_dictionary:
            return DEFAULT_SYNC_COB_ID, False
        cob = self._u(0x1005, 0)
        extended = bool(cob & COB_ID_EXTENDED)
        return cob & (0x1FFFFFFF if extended else 0x7FF), extended

    def _on_sync(self, data: bytes, now: float) -> None:
        if len(data) > 1:
            self.counts["malformed"] += 1
            return
        if self.nmt_state != OPERATIONAL:
            return
        self.counts["sync"] += 1
        rpdos = {p.number: p for p in self._rpdo_table().values()}
        for number in sorted(self._buffered_rpdo):
            if number in rpdos:
                self._apply_rpdo(rpdos[number], self._buffered_rpdo[number], now)
        self._buffered_rpdo.clear()
        self.on_sync(now)
        for pdo in self._tpdo_list():
            if not pdo.valid or not pdo.synchronous:
                continue
            if pdo.transmission_type == 0:
                if pdo.number in self._changed:
                    self._changed.discard(pdo.number)
                    self._transmit_pdo(pdo)
                continue
            count = self._sync_count.get(pdo.number, 0) + 1
            if count >= pdo.transmission_type:
                count = 0
                self._transmit_pdo(pdo)
            self._sync_count[pdo.number] = count

    def _event_tick(self, now: float) -> None:
        for pdo in self._tpdo_list():
            if not pdo.valid or not pdo.event_driven:
                continue
            due = self._next_event.get(pdo.number)
            timer_due = pdo.event_timer_ms > 0 and (due is None or now >= due - self.period_s / 2)
            if pdo.number in self._pending or timer_due:
                self._pending.discard(pdo.number)
                self._transmit_pdo(pdo)
                self._next_event[pdo.number] = now + pdo.event_timer_ms * 1e-3

    def _transmit_pdo(self, pdo: PdoConfig) -> None:
        packed, offset = 0, 0
        for index, subindex, bits in pdo.entries:
            if index >= DUMMY_LIMIT:
                try:
                    raw = self.local.get_data(index, subindex)
                except SdoAbortedError:
                    raw = b""
                packed |= (int.from_bytes(raw, "little") & ((1 << bits) - 1)) << offset
            offset += bits
        self.counts["tpdo"] += 1
        self.transmit(pdo.cob_id, packed.to_bytes((offset + 7) // 8, "little"), pdo.extended)

    def _on_rpdo(self, pdo: PdoConfig, data: bytes, now: float) -> None:
        if len(data) * 8 < pdo.bits:
            self.counts["malformed"] += 1
            self.emcy(EMCY_PDO_LENGTH, ERROR_COMMUNICATION)
            return
        if pdo.synchronous:
            self._buffered_rpdo[pdo.number] = data
        else:
            self._apply_rpdo(pdo, data, now)

    def _apply_rpdo(self, pdo: PdoConfig, data: bytes, now: float) -> None:
        packed, offset = int.from_bytes(data, "little"), 0
        self.counts["rpdo"] += 1
        for index, subindex, bits in pdo.entries:
            if index >= DUMMY_LIMIT:
                obj = self.local._find_object(index, subindex)
                value = (packed >> offset) & ((1 << bits) - 1)
                try:
                    self.local.set_data(index, subindex, value.to_bytes(max(len(obj) // 8, 1), "little"))
                except SdoAbortedError:
                    self.counts["rpdo_refused"] += 1
            offset += bits
        self.on_rpdo(pdo.number, now)

    def _forget_settings(self, index: int) -> None:
        """Object ``index`` was written: drop what was read from it (PDOs, SYNC, heartbeat consumer)."""
        if RPDO_COMM <= index < RPDO_MAP + PDO_RANGE or TPDO_COMM <= index < TPDO_MAP + PDO_RANGE \
                or index in (0x1005, 0x1016):
            self._invalidate_settings()

    def _invalidate_settings(self) -> None:
        self._tpdos = self._rpdos = None
        self._sync_cob = self._consumers = None

    def _tpdo_list(self) -> list[PdoConfig]:
        if self._tpdos is None:
            self._tpdos = self._read_pdos(TPDO_COMM, TPDO_MAP)
        return self._tpdos

    def _rpdo_table(self) -> dict[tuple[int, bool], PdoConfig]:
        if self._rpdos is None:
            self._rpdos = {(p.cob_id, p.extended): p for p in self._read_pdos(RPDO_COMM, RPDO_MAP) if p.valid}
        return self._rpdos

    def _read_pdos(self, comm_base: int, map_base: int) -> list[PdoConfig]:
        od, pdos = self.local.object_dictionary, []
        for k in range(PDO_RANGE):
            if comm_base + k not in od or map_base + k not in od:
                continue
            cob = self._u(comm_base + k, 1)
            extended = bool(cob & COB_ID_EXTENDED)
            pdo = PdoConfig(k + 1, cob & (0x1FFFFFFF if extended else 0x7FF), extended,
                            not cob & COB_ID_INVALID, self._u(comm_base + k, 2))
            if comm_base == TPDO_COMM and 5 in self._subindices(comm_base + k):
                pdo.event_timer_ms = self._u(comm_base + k, 5)
            for subindex in range(1, self._u(map_base + k, 0) + 1):
                entry = self._u(map_base + k, subindex)
                pdo.entries.append((entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF))
            pdos.append(pdo)
        return pdos

    # --- SDO -----------------------------------------------------------------------------------
    def _on_sdo(self, data: bytes) -> None:
        if len(data) != 8:
            self.counts["malformed"] += 1
            return
        self.counts["sdo_requests"] += 1
        ccs = data[0] & 0xE0
        index, subindex = struct.unpack_from("<HB", data, 1)
        segment = {sdo.REQUEST_SEGMENT_UPLOAD: "upload", sdo.REQUEST_SEGMENT_DOWNLOAD: "download"}.get(ccs)
        if ccs == sdo.REQUEST_ABORTED:
            self._sdo_segment = None
            self.local.sdo.request_aborted(data)
            return
        if segment is not None and segment != self._sdo_segment:
            self._sdo_abort(*self._sdo_target(), sdo.ABORT_INVALID_COMMAND_SPECIFIER)
            return
        if ccs not in (sdo.REQUEST_UPLOAD, sdo.REQUEST_DOWNLOAD) and segment is None:
            self._sdo_segment = None
            self._sdo_abort(index, subindex, sdo.ABORT_INVALID_COMMAND_SPECIFIER)
            return
        if ccs == sdo.REQUEST_DOWNLOAD and not data[0] & sdo.EXPEDITED:
            try:   # a segmented download into a missing or read-only object: refused at once
                obj = self.local._find_object(index, subindex)
                if not obj.writable:
                    raise SdoAbortedError(sdo.ABORT_WRITE_READONLY)
            except SdoAbortedError as exc:
                self._sdo_abort(index, subindex, exc.code)
                return
        self._sdo_request = data
        self.sdo_writing = True
        try:
            self.local.sdo.on_request(SDO_RX_BASE + self.node_id, bytearray(data), self._now)
        finally:
            self.sdo_writing = False

    def _sdo_target(self) -> tuple[int, int]:
        if len(self._sdo_request) == 8 and self._sdo_request[0] & 0xE0 in (sdo.REQUEST_UPLOAD, sdo.REQUEST_DOWNLOAD):
            return struct.unpack_from("<HB", self._sdo_request, 1)
        return 0, 0

    def _sdo_abort(self, index: int, subindex: int, code: int) -> None:
        self.transmit(SDO_TX_BASE + self.node_id, struct.pack("<BHBL", sdo.RESPONSE_ABORTED, index, subindex, code))

    def _sdo_response_sent(self, response: bytes) -> None:
        """Follow the server's answers: which segmented transfer runs, how many aborts."""
        scs, request = response[0] & 0xE0, self._sdo_request
        if scs == sdo.RESPONSE_ABORTED:
            self.counts["sdo_aborts"] += 1
            self.last_abort_code = struct.unpack_from("<L", response, 4)[0]
            self._sdo_segment = None
        elif scs == sdo.RESPONSE_UPLOAD:
            self._sdo_segment = None if response[0] & sdo.EXPEDITED else "upload"
        elif scs == sdo.RESPONSE_SEGMENT_UPLOAD and response[0] & sdo.NO_MORE_DATA:
            self._sdo_segment = None
        elif scs == sdo.RESPONSE_DOWNLOAD:
            self._sdo_segment = None if request and request[0] & sdo.EXPEDITED else "download"
        elif scs == sdo.RESPONSE_SEGMENT_DOWNLOAD and request and request[0] & sdo.NO_MORE_DATA:
            self._sdo_segment = None

    def _check_write(self, index: int, subindex: int, od, data: bytes, **_) -> None:
        """Write callback: value range and PDO rules for SDO writes, bookkeeping for every write."""
        if self.sdo_writing:
            if od.data_type in objectdictionary.NUMBER_TYPES:
                value = od.decode_raw(data)
                if od.max is not None and value > od.max:
                    raise SdoAbortedError(sdo.ABORT_VALUE_TOO_HIGH)
                if od.min is not None and value < od.min:
                    raise SdoAbortedError(sdo.ABORT_VALUE_TOO_LOW)
            self._check_pdo_write(index, subindex, data)
            if index == 0x1003 and subindex == 0 and od.decode_raw(data) != 0:
                raise SdoAbortedError(sdo.ABORT_INVALID_VALUE)
        if index == 0x1003 and subindex == 0:
            for k in list(self.local.data_store.get(0x1003, {})):
                if k:
                    del self.local.data_store[0x1003][k]
        if index == 0x1017:
            self._restart_heartbeat(self._now, od.decode_raw(data))
        if index == 0x1016:
            self._consumed.clear()
            self._lost.clear()
        self._forget_settings(index)

    def _check_pdo_write(self, index: int, subindex: int, data: bytes) -> None:
        """Refuse a PDO parameter the device cannot honour, with the CiA 301 abort code.

        A mapping changes only as CiA 301 lays down: PDO invalid (COB-ID bit 31), number of
        entries 0, entries, number of entries (checked: at most 64 bits), PDO valid.
        """
        is_map = RPDO_MAP <= index < RPDO_MAP + PDO_RANGE or TPDO_MAP <= index < TPDO_MAP + PDO_RANGE
        is_comm = RPDO_COMM <= index < RPDO_COMM + PDO_RANGE or TPDO_COMM <= index < TPDO_COMM + PDO_RANGE
        receive = index < TPDO_COMM
        if is_comm and subindex == 1:
            old, new = self._u(index, 1), int.from_bytes(data, "little")
            if not old & COB_ID_INVALID and not new & COB_ID_INVALID and (old ^ new) & 0x3FFFFFFF:
                raise SdoAbortedError(sdo.ABORT_INVALID_VALUE)   # change the COB-ID of a valid PDO
        elif is_comm and subindex == 2 and 241 <= data[0] <= 251:
            raise SdoAbortedError(sdo.ABORT_INVALID_VALUE)       # reserved transmission types
        elif is_map and (not self._u(index - (RPDO_MAP - RPDO_COMM), 1) & COB_ID_INVALID
                         or subindex and self._u(index, 0)):
            raise SdoAbortedError(sdo.ABORT_APPLICATION_DEVICE_STATE)   # CiA 301 order: invalid PDO, 0 entries
        elif is_map and subindex == 0:
            count = data[0]
            if count > max(self._subindices(index)):
                raise SdoAbortedError(sdo.ABORT_VALUE_TOO_HIGH)
            if sum(self._u(index, k) & 0xFF for k in range(1, count + 1)) > PDO_MAX_BITS:
                raise SdoAbortedError(sdo.ABORT_PDO_LENGTH_EXCEEDED)
        elif is_map:
            entry = int.from_bytes(data, "little")
            self._check_mapping(entry >> 16, (entry >> 8) & 0xFF, entry & 0xFF, receive)

    def _check_mapping(self, index: int, subindex: int, bits: int, receive: bool) -> None:
        if index == 0:
            return
        obj = self.local._find_object(index, subindex)   # 0x06020000 / 0x06090011
        if index < DUMMY_LIMIT:
            if not receive:
                raise SdoAbortedError(sdo.ABORT_PDO_CANNOT_MAP)
        elif not obj.pdo_mappable or not (obj.writable if receive else obj.readable):
            raise SdoAbortedError(sdo.ABORT_PDO_CANNOT_MAP)
        if bits != len(obj):
            raise SdoAbortedError(sdo.ABORT_PARAMETER_INCOMPATIBLE)

    # --- EMCY and the store --------------------------------------------------------------------
    def _push_error(self, code: int) -> None:
        depth = max(self._subindices(0x1003), default=0)
        if not depth:
            return
        history = [self._u(0x1003, k) for k in range(1, self._u(0x1003, 0) + 1)]
        history = ([code & 0xFFFF] + history)[:depth]
        self._store(0x1003, 0, bytes([len(history)]))
        for k, entry in enumerate(history, start=1):
            self._store(0x1003, k, struct.pack("<L", entry))

    def _send_emcy(self, code: int, register: int, data: bytes) -> None:
        if 0x1014 in self.local.object_dictionary:
            cob = self._u(0x1014, 0)
        else:
            cob = EMCY_BASE + self.node_id
        if cob & COB_ID_INVALID or self.nmt_state not in (PRE_OPERATIONAL, OPERATIONAL):
            self.counts["emcy_suppressed"] += 1
            return
        self.counts["emcy"] += 1
        extended = bool(cob & COB_ID_EXTENDED)
        payload = struct.pack("<HB5s", code & 0xFFFF, register, bytes(data[:5]))
        self.transmit(cob & (0x1FFFFFFF if extended else 0x7FF), payload, extended)

    def _subindices(self, index: int) -> list[int]:
        """Sub-indices of object ``index`` in ascending order: [0] for a variable, [] if absent."""
        obj = self.local.object_dictionary.get(index)
        if obj is None:
            return []
        return sorted(obj) if isinstance(obj, (objectdictionary.ODRecord, objectdictionary.ODArray)) else [0]

    def _store(self, index: int, subindex: int, raw: bytes) -> None:
        self.local.data_store.setdefault(index, {})[subindex] = raw

    def _u(self, index: int, subindex: int) -> int:
        """An unsigned object from the store as an integer (0 if it holds nothing)."""
        try:
            return int.from_bytes(self.local.get_data(index, subindex), "little")
        except SdoAbortedError:
            return 0
