"""The EMCY producer of a CANopen slave (CiA 301): error register 0x1001, history 0x1003,
EMCY frame on the COB-ID of 0x1014 (default 0x080 + node ID)."""
from __future__ import annotations

import struct
from collections.abc import Callable

from hydrahil.devices.slave.cob_id import COB_ID_INVALID, split_cob_id
from hydrahil.devices.slave.local_node import LocalStore

EMCY_BASE = 0x080
ERROR_REGISTER, ERROR_HISTORY, EMCY_COB_ID = 0x1001, 0x1003, 0x1014
#: Error register bits (0x1001).
ERROR_GENERIC, ERROR_COMMUNICATION = 0x01, 0x10
#: EMCY codes the communication layer raises itself.
EMCY_HEARTBEAT_LOST, EMCY_PDO_LENGTH = 0x8130, 0x8210


class EmcyProducer:
    """Raises and clears the slave's emergencies.

    Parameters
    ----------
    store : LocalStore
    node_id : int
    transmit : callable
        ``transmit(can_id, data, extended)``: the slave sends a frame.
    counts : dict
        The slave's counts: ``emcy`` and ``emcy_suppressed`` go up here.
    """

    def __init__(self, store: LocalStore, node_id: int, transmit: Callable[[int, bytes, bool], None], counts: dict):
        self.store = store
        self.node_id = node_id
        self._transmit = transmit
        self.counts = counts

    def raise_error(self, code: int, register: int, data: bytes, may_send: bool) -> None:
        """Error ``code`` with register bits ``register`` (the generic bit added) and up to 5
        bytes of ``data``: stored, and sent if ``may_send`` (the NMT state allows it)."""
        register = (register | ERROR_GENERIC) & 0xFF
        self.store.store(ERROR_REGISTER, 0, bytes([register]))
        self._push(code)
        self._send(code, register, data, may_send)

    def clear(self, may_send: bool) -> None:
        """Error reset: error register 0, EMCY frame with code 0x0000."""
        self.store.store(ERROR_REGISTER, 0, b"\x00")
        self._send(0x0000, 0, b"", may_send)

    def _push(self, code: int) -> None:
        store = self.store
        depth = max(store.subindices(ERROR_HISTORY), default=0)
        if not depth:
            return
        history = [store.unsigned(ERROR_HISTORY, k) for k in range(1, store.unsigned(ERROR_HISTORY, 0) + 1)]
        history = ([code & 65535, *history])[:depth]
        store.store(ERROR_HISTORY, 0, bytes([len(history)]))
        for k, entry in enumerate(history, start=1):
            store.store(ERROR_HISTORY, k, struct.pack("<L", entry))

    def _send(self, code: int, register: int, data: bytes, may_send: bool) -> None:
        if EMCY_COB_ID in self.store:
            cob = self.store.unsigned(EMCY_COB_ID, 0)
        else:
            cob = EMCY_BASE + self.node_id
        if cob & COB_ID_INVALID or not may_send:
            self.counts["emcy_suppressed"] += 1
            return
        self.counts["emcy"] += 1
        payload = struct.pack("<HB5s", code & 0xFFFF, register, bytes(data[:5]))
        can_id, extended = split_cob_id(cob)
        self._transmit(can_id, payload, extended)
