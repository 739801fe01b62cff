"""A CANopen slave (CiA 301) clocked by ticks, on top of ``canopen.LocalNode``.

``canopen``'s local node keeps the object dictionary's data store and answers SDO
(expedited and segmented); everything else a device does on the bus is here, one
service per module of :mod:`hydrahil.devices.slave` as canopen splits them: boot-up and
the NMT state machine with reset node and reset communication (:mod:`~.slave.nmt`), the
heartbeat producer (0x1017) and consumer (0x1016, :mod:`~.slave.heartbeat`), node and life
guarding (0x100C, 0x100D, :mod:`~.slave.guarding`), the SYNC
consumer (0x1005, :mod:`~.slave.sync`), TPDOs by transmission type with their mapping
read from 0x1A00.. (so a master's re-mapping over SDO takes effect) and RPDOs from
0x1400../0x1600.. (:mod:`~.slave.pdo`), the tracking of SDO transfers
(:mod:`~.slave.sdo`), the EMCY producer (0x1014, 0x1001, 0x1003, :mod:`~.slave.emcy`)
and LSS (CiA 305, :mod:`~.slave.lss`: node ID and bit rate set over the bus; a slave
built with node ID 0xFF answers nothing else until it has one). :class:`CanopenSlave`
runs them in NMT order.

All of it happens in ``start`` / ``on_frame`` / ``on_tick``: no thread, no
``send_periodic``, no wall clock, so a lockstep run is a pure function of its inputs.
Times are quantised to ticks: a heartbeat or an event timer fires at the first tick
within half a tick of its due time.
"""
from __future__ import annotations

import struct

import can
import canopen
from canopen import objectdictionary
from canopen.sdo import SdoAbortedError
from canopen.sdo import constants as sdo

from hydrahil.bus.node import Clock, Send, TickedNode
from hydrahil.devices.slave.emcy import (
    EMCY_HEARTBEAT_LOST,
    EMCY_PDO_LENGTH,
    ERROR_COMMUNICATION,
    ERROR_HISTORY,
    EmcyProducer,
)
from hydrahil.devices.slave.guarding import Guarding
from hydrahil.devices.slave.heartbeat import CONSUMER_TIMES, HEARTBEAT_BASE, PRODUCER_TIME, Heartbeat
from hydrahil.devices.slave.local_node import LocalStore
from hydrahil.devices.slave.lss import LSS_MASTER_COB_ID, LSS_SLAVE_COB_ID, UNCONFIGURED, LssSlave
from hydrahil.devices.slave.nmt import (
    COMMUNICATION_OBJECTS,
    INITIALISING,
    NMT_COB_ID,
    NMT_RESET_COMMUNICATION,
    NMT_RESET_NODE,
    NMT_TARGETS,
    OPERATIONAL,
    PRE_OPERATIONAL,
    STATE_BYTE,
    STOPPED,
    nmt_command,
)
from hydrahil.devices.slave.pdo import PdoConfig, Pdos, is_pdo_parameter
from hydrahil.devices.slave.sdo import SDO_RX_BASE, SdoTracker, check_value_range
from hydrahil.devices.slave.sync import SYNC_COB_ID, SyncConsumer
from hydrahil.errors import ConfigError, EdsError
from hydrahil.metrics.streaming import DurationHistogram

#: The identity object: vendor ID, product code, revision and serial number in sub 1-4.
IDENTITY = 0x1018
#: A value of the object dictionary as canopen decodes it (numbers, strings, domains).
ODValue = int | float | str | bytes | bytearray

__all__ = ["INITIALISING", "OPERATIONAL", "PRE_OPERATIONAL", "STOPPED", "CanopenSlave", "decoded_integer"]


def decoded_integer(od: objectdictionary.ODVariable, data: bytes) -> int:
    """``data`` of the object ``od`` as the integer it encodes.

    Raises
    ------
    EdsError
        The object dictionary gives ``od`` a data type that is no integer (REAL32, a string).
    """
    value = od.decode_raw(data)
    if not isinstance(value, int):
        raise EdsError(f"0x{od.index:04X} sub {od.subindex} ({od.name}) holds {value!r}, not an integer")
    return value


class CanopenSlave(TickedNode):
    """A CANopen slave node, run by the drivers as a :class:`~hydrahil.bus.node.TickedNode`.

    Parameters
    ----------
    od : canopen.ObjectDictionary
        The device's object dictionary (a fresh one per node, e.g. from
        :func:`hydrahil.devices.eds.load_eds` with this ``node_id``).
    node_id : int
        CANopen node ID, 1..127, or 0xFF: unconfigured, the node waits for one by LSS
        (then ``od`` is loaded without a node ID, ``load_eds(name)``).
    period_s : float
        Tick period [s]: physics, heartbeat and event timers run on it.
    name : str, optional
        Name in reports.

    Attributes
    ----------
    nmt_state : str
        INITIALISING, PRE-OPERATIONAL, OPERATIONAL or STOPPED.
    counts : dict of str to int
        Frames sent, send errors, boot-ups, heartbeats, NMT commands, SYNCs, SDO requests
        and aborts, RPDOs (and refused writes), TPDOs, EMCYs (and suppressed ones), lost
        heartbeats, malformed frames.
    local : canopen.LocalNode
        The data store and SDO server (``store`` reaches into it for the services).
    heartbeat, sync, pdos, sdo, emergency, lss
        The services of :mod:`hydrahil.devices.slave`.

    Profiles override the hooks :meth:`device_tick`, :meth:`on_sync`, :meth:`on_rpdo`,
    :meth:`on_nmt_state`, :meth:`on_reset_node`, :meth:`on_heartbeat_lost`, and refuse an
    SDO or RPDO write by raising ``SdoAbortedError(code)`` from a callback registered with
    ``self.local.add_write_callback`` (called with ``index, subindex, od, data`` before
    the value is stored). :attr:`sdo_writing` tells a callback an SDO write is under way.
    """

    #: Remote frames reach :meth:`on_frame` (node guarding requests), on any runtime.
    takes_remote_frames = True

    def __init__(self, od: canopen.ObjectDictionary, node_id: int, period_s: float, name: str = ""):
        if not 1 <= node_id <= 127 and node_id != UNCONFIGURED:
            raise ConfigError(f"CANopen node ID {node_id} out of range 1..127 (or 0xFF: set by LSS)")
        if period_s <= 0:
            raise ConfigError(f"tick period {period_s} s must be positive")
        if od.node_id is not None and od.node_id != node_id:
            raise ConfigError(f"object dictionary resolved for node ID {od.node_id}, not {node_id}: "
                              f"load it with load_eds(name, {node_id})")
        self.node_id = node_id
        self.period_s = period_s
        self.name = name or f"canopen-{node_id}"
        self.store = LocalStore(node_id, od, self.transmit)
        self.local = self.store.local
        self.local.add_write_callback(self._check_write)
        self.nmt_state = INITIALISING
        self.overruns = 0
        #: Stages in this node's path (see :mod:`hydrahil.faults`): ``wrap_send``, ``before_tick``.
        self.stages: list = []
        self.counts = dict.fromkeys(
            ("frames_sent", "send_errors", "boot_ups", "heartbeats", "nmt_commands", "sync", "sdo_requests",
             "sdo_aborts", "rpdo", "rpdo_refused", "tpdo", "emcy", "emcy_suppressed", "heartbeats_lost",
             "malformed", "guard_requests", "life_guarding_events"), 0)
        self._send: Send | None = None
        self._now = 0.0
        self.heartbeat = Heartbeat(self.store, period_s)
        self.sync = SyncConsumer(self.store)
        self.pdos = Pdos(self.store, self.transmit, self.counts, lambda number, now: self.on_rpdo(number, now))
        self.sdo = SdoTracker(self.store, node_id, self.transmit, self.counts)
        self.emergency = EmcyProducer(self.store, node_id, self.transmit, self.counts)
        rates = {rate // 1000 for rate in od.device_information.allowed_baudrates}
        bit_rate = od.bitrate // 1000 if od.bitrate else max(rates, default=1000)
        self.lss = LssSlave(self._lss_address, node_id, rates, bit_rate, lambda data: self.transmit(LSS_SLAVE_COB_ID, data),
                            lambda _: self._reset(application=False, now=self._now))
        self._powered = False
        self.guarding = Guarding(self.store)

    @property
    def sdo_writing(self) -> bool:
        """An SDO write is under way: a write callback sees a write from the bus's SDO client."""
        return self.sdo.writing

    @property
    def last_abort_code(self) -> int:
        """The abort code of the last SDO abort this slave sent."""
        return self.sdo.last_abort_code

    # --- Node protocol -------------------------------------------------------------------
    def duration_store(self) -> DurationHistogram:
        """Tick lateness [s], counted in bins (constant memory)."""
        return DurationHistogram()

    def start(self, now: float, send: Send, clock: Clock | None = None) -> None:
        """Power on at ``now`` [s]: boot-up frame, then PRE-OPERATIONAL (an unconfigured node:
        LSS only); frames go to ``send``. Started again, the node starts afresh: every
        object at its default, the node ID and bit rate LSS stored."""
        for stage in self.stages:
            send = stage.wrap_send(send)
        self._send = send
        self._now = now
        if self._powered:
            self.lss.power_on()
            self._clear(application=True)
        self._powered = True
        self._boot(now)

    def on_frame(self, msg: can.Message, now: float) -> None:
        """Handle NMT, SYNC, SDO, RPDO and consumed heartbeats; a malformed frame is counted."""
        self._now = now
        if msg.is_error_frame:
            return
        if msg.is_remote_frame:
            if self.lss.configured and msg.arbitration_id == HEARTBEAT_BASE + self.node_id and not msg.is_extended_id:
                self.counts["guard_requests"] += 1
                self.transmit(msg.arbitration_id, self.guarding.answer(STATE_BYTE[self.nmt_state], now))
            return
        can_id, data, basic = msg.arbitration_id, bytes(msg.data), not msg.is_extended_id
        try:
            if can_id == LSS_MASTER_COB_ID and basic:
                self.lss.on_request(data)
            elif not self.lss.configured:
                return
            elif can_id == NMT_COB_ID and basic:
                self._on_nmt(data, now)
            elif basic and HEARTBEAT_BASE < can_id <= HEARTBEAT_BASE + 127:   # NMT error control: any state
                self.heartbeat.heard(can_id - HEARTBEAT_BASE, data, now)
            elif self.nmt_state == STOPPED:
                return
            elif can_id == SDO_RX_BASE + self.node_id and basic:
                self.sdo.on_request(data, now)
            elif (can_id, msg.is_extended_id) == self.sync.cob_id():
                self._on_sync(data, now)
            elif self.nmt_state == OPERATIONAL and (can_id, msg.is_extended_id) in self.pdos.rpdos():
                self._on_rpdo(self.pdos.rpdos()[can_id, msg.is_extended_id], data, now)
        except (SdoAbortedError, struct.error, ValueError, KeyError, TypeError, objectdictionary.ObjectDictionaryError):
            self.counts["malformed"] += 1

    def on_tick(self, now: float) -> None:
        """One tick at ``now`` [s]: stages, :meth:`device_tick`, heartbeat, event-driven TPDOs."""
        self._now = now
        for stage in self.stages:
            stage.before_tick(self, now)
        self.device_tick(now)
        if not self.lss.configured:
            return
        if self.heartbeat.due(now):
            self.counts["heartbeats"] += 1
            self.transmit(HEARTBEAT_BASE + self.node_id, bytes([STATE_BYTE[self.nmt_state]]))
            self.heartbeat.sent(now)
        for producer in self.heartbeat.newly_lost(now):
            self.counts["heartbeats_lost"] += 1
            if self.nmt_state != STOPPED:
                self.emcy(EMCY_HEARTBEAT_LOST, ERROR_COMMUNICATION, bytes([producer]))
            self.on_heartbeat_lost(producer, now)
        if self.guarding.newly_lost(now):
            self.counts["life_guarding_events"] += 1
            if self.nmt_state != STOPPED:
                self.emcy(EMCY_HEARTBEAT_LOST, ERROR_COMMUNICATION)   # 0x8130: life guard or heartbeat error
            self.on_guarding_lost(now)
        if self.nmt_state == OPERATIONAL:
            self.pdos.event_tick(now, self.period_s)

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

    def on_guarding_lost(self, now: float) -> None:
        """Life guarding event at ``now`` [s]: the master's guard requests stopped (0x100C x 0x100D)."""

    # --- services ----------------------------------------------------------------------------
    def value(self, index: int, subindex: int = 0) -> ODValue:
        """The decoded value of ``index``:``subindex`` (read callbacks, store, EDS default)."""
        return self.store.find(index, subindex).decode_raw(self.store.raw(index, subindex))

    def integer(self, index: int, subindex: int = 0) -> int:
        """:meth:`value` of an object of an integer data type (:func:`decoded_integer`)."""
        return decoded_integer(self.store.find(index, subindex), self.store.raw(index, subindex))

    def set_value(self, index: int, subindex: int, value: ODValue) -> None:
        """Store the device's own ``value`` in ``index``:``subindex``.

        A local write: access rights and the write callbacks do not apply (a read-only
        actual value is written this way). Use :meth:`mark_changed` to send event-driven
        TPDOs that map it.
        """
        obj = self.store.find(index, subindex)
        if obj.data_type in objectdictionary.INTEGER_TYPES:
            raw = obj.STRUCT_TYPES[obj.data_type].pack(int(value))
        elif obj.data_type in objectdictionary.NUMBER_TYPES:
            raw = obj.STRUCT_TYPES[obj.data_type].pack(value)
        else:
            raw = obj.encode_raw(value)
        self.store.store(index, subindex, raw)
        self._forget_settings(index)

    def mark_changed(self, index: int, subindex: int = 0) -> None:
        """An application event: event-driven (254/255) TPDOs mapping ``index``:``subindex`` go
        out at the next tick, acyclic synchronous ones (type 0) at the next SYNC."""
        self.pdos.mark_changed(index, subindex)

    def send_tpdo(self, number: int) -> bool:
        """Send TPDO ``number`` now if it is valid and the node OPERATIONAL; whether it went out."""
        pdo = self.pdos.tpdo(number)
        if pdo is None or not pdo.valid or self.nmt_state != OPERATIONAL:
            return False
        self.pdos.send(pdo)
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
        self.emergency.raise_error(code, register, data, self._emcy_allowed())

    def clear_emcy(self) -> None:
        """Error reset: error register 0, EMCY frame with code 0x0000."""
        self.emergency.clear(self._emcy_allowed())

    def _emcy_allowed(self) -> bool:
        return self.nmt_state in (PRE_OPERATIONAL, OPERATIONAL)

    def summary(self) -> dict:
        """Counts of this run: frames, NMT, SYNC, SDO requests and aborts, PDOs, EMCY, heartbeats."""
        return {"name": self.name, "node_id": self.node_id, "nmt_state": self.nmt_state,
                "overruns": self.overruns, **self.counts, "last_abort_code": self.last_abort_code}

    def transmit(self, can_id: int, data: bytes, extended: bool = False) -> None:
        """Send one frame stamped with the present time; an SDO abort is counted."""
        if self._send is None:
            raise RuntimeError(f"{self.name}: sent before start")
        if can_id == self.sdo.response_id() and not extended:
            self.sdo.response_sent(data)
        msg = can.Message(arbitration_id=can_id, is_extended_id=extended, data=data, timestamp=self._now)
        self.counts["frames_sent"] += 1
        try:
            self._send(msg)
        except can.CanError as exc:
            self.on_send_error(exc)

    # --- NMT ---------------------------------------------------------------------------------
    def _boot(self, now: float) -> None:
        """Boot-up and PRE-OPERATIONAL; an unconfigured node stays INITIALISING (LSS only)."""
        self._enter(INITIALISING)
        if not self.lss.configured:
            return
        self.counts["boot_ups"] += 1
        self.transmit(HEARTBEAT_BASE + self.node_id, b"\x00")
        self.heartbeat.restart(now)
        self._enter(PRE_OPERATIONAL)

    def _enter(self, new: str) -> None:
        old, self.nmt_state = self.nmt_state, new
        if new == old:
            return
        if new == OPERATIONAL:
            self.pdos.enter_operational()
        self.on_nmt_state(old, new)

    def _on_nmt(self, data: bytes, now: float) -> None:
        command = nmt_command(data, self.node_id)
        if command is None:
            return
        self.counts["nmt_commands"] += 1
        if command in NMT_TARGETS:
            self._enter(NMT_TARGETS[command])
        elif command in (NMT_RESET_NODE, NMT_RESET_COMMUNICATION):
            self._reset(application=command == NMT_RESET_NODE, now=now)
        else:
            self.counts["malformed"] += 1

    def _reset(self, application: bool, now: float) -> None:
        """Reset communication: the node ID LSS configured becomes active, objects
        0x1000-0x1FFF back to their EDS defaults; reset node: every object, and
        :meth:`on_reset_node`. Then boot again."""
        self._clear(application)
        self._boot(now)

    def _clear(self, application: bool) -> None:
        """What a reset clears (see :meth:`_reset`), up to INITIALISING; no boot yet."""
        self.lss.node_id_activated()
        if self.lss.active_node_id != self.node_id:
            self._renumber(self.lss.active_node_id)
        self.store.reset_to_defaults(keep=lambda index: not application and index not in COMMUNICATION_OBJECTS)
        self._invalidate_settings()
        self.heartbeat.reset_monitoring()
        self.guarding.reset()
        self.sdo.reset()
        self._enter(INITIALISING)
        if application:
            self.on_reset_node()

    def _renumber(self, node_id: int) -> None:
        """The node is node ``node_id`` from now on (its ``$NODEID`` COB-IDs follow)."""
        self.node_id = self.sdo.node_id = self.emergency.node_id = node_id
        self.store.renumber(node_id)

    # --- SYNC and RPDOs ------------------------------------------------------------------------
    def _on_sync(self, data: bytes, now: float) -> None:
        if not self.sync.valid_frame(data):
            self.counts["malformed"] += 1
            return
        if self.nmt_state != OPERATIONAL:
            return
        self.counts["sync"] += 1
        self.pdos.apply_buffered(now)
        self.on_sync(now)
        self.pdos.send_synchronous()

    def _on_rpdo(self, pdo: PdoConfig, data: bytes, now: float) -> None:
        if not self.pdos.receive(pdo, data, now):
            self.counts["malformed"] += 1
            self.emcy(EMCY_PDO_LENGTH, ERROR_COMMUNICATION)

    # --- what a write changes ------------------------------------------------------------------
    def _forget_settings(self, index: int) -> None:
        """Object ``index`` was written: drop what was read from it (PDOs, SYNC, heartbeat consumer)."""
        if is_pdo_parameter(index) or index in (SYNC_COB_ID, CONSUMER_TIMES):
            self._invalidate_settings()

    def _invalidate_settings(self) -> None:
        self.pdos.forget()
        self.sync.forget()
        self.heartbeat.forget_consumers()

    def _lss_address(self) -> tuple[int, int, int, int]:
        """The LSS address: vendor ID, product code, revision and serial number (0x1018 sub 1-4; 0 where absent)."""
        vendor, product, revision, serial = (self.store.unsigned(IDENTITY, sub) for sub in range(1, 5))
        return vendor, product, revision, serial

    def _check_write(self, index: int, subindex: int, od: objectdictionary.ODVariable, data: bytes,
                     **_: object) -> None:
        """Write callback: value range and PDO rules for SDO writes, bookkeeping for every write."""
        if self.sdo_writing:
            check_value_range(od, data)
            self.pdos.check_write(index, subindex, data)
            if index == ERROR_HISTORY and subindex == 0 and od.decode_raw(data) != 0:
                raise SdoAbortedError(sdo.ABORT_INVALID_VALUE)
        if index == ERROR_HISTORY and subindex == 0:
            self.store.drop_stored_entries(ERROR_HISTORY)
        if index == PRODUCER_TIME:
            self.heartbeat.restart(self._now, decoded_integer(od, data))
        if index == CONSUMER_TIMES:
            self.heartbeat.reset_monitoring()
        self._forget_settings(index)
