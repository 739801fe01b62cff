"""SDO of a CANopen slave (CiA 301): canopen's server answers, the slave tracks the transfers.

``canopen``'s SDO server answers expedited and segmented transfers. Before it, the slave
refuses what the server would take wrongly (a segment of no transfer, an unknown command
specifier, a segmented download into a read-only object); after it, it follows the
answers (which segmented transfer runs, how many aborts) and checks the value written
against the object's range.
"""
from __future__ import annotations

import struct
from collections.abc import Callable

from canopen import objectdictionary
from canopen.sdo import SdoAbortedError
from canopen.sdo import constants as sdo

from hydrahil.devices.slave.local_node import LocalStore

SDO_RX_BASE, SDO_TX_BASE = 0x600, 0x580
_SEGMENTS = {sdo.REQUEST_SEGMENT_UPLOAD: "upload", sdo.REQUEST_SEGMENT_DOWNLOAD: "download"}


def check_value_range(od: objectdictionary.ODVariable, data: bytes) -> None:
    """Refuse a number written over SDO outside the object's range (abort 0x06090031/32)."""
    if od.data_type in objectdictionary.NUMBER_TYPES:
        value = od.decode_raw(data)
        assert isinstance(value, (int, float))   # a number type decodes to a number
        if od.max is not None and value > od.max:
            raise SdoAbortedError(sdo.ABORT_VALUE_TOO_HIGH)
        if od.min is not None and value < od.min:
            raise SdoAbortedError(sdo.ABORT_VALUE_TOO_LOW)


class SdoTracker:
    """The slave's side of its SDO server.

    Parameters
    ----------
    store : LocalStore
    node_id : int
    transmit : callable
        ``transmit(can_id, data)``: the slave sends a frame.
    counts : dict
        The slave's counts: ``sdo_requests``, ``sdo_aborts`` and ``malformed`` go up here.

    Attributes
    ----------
    writing : bool
        A request is being served: a write callback sees an SDO write.
    last_abort_code : int
        The abort code of the last abort the server sent.
    """

    def __init__(self, store: LocalStore, node_id: int, transmit: Callable[[int, bytes], None], counts: dict):
        self.store = store
        self.node_id = node_id
        self._transmit = transmit
        self.counts = counts
        self.writing = False
        self.last_abort_code = 0
        self._segment: str | None = None      # "upload" / "download" while a segmented transfer runs
        self._request = b""

    def response_id(self) -> int:
        """The identifier of the server's answers (0x580 + node ID)."""
        return SDO_TX_BASE + self.node_id

    def on_request(self, data: bytes, now: float) -> None:
        """An SDO request frame at ``now`` [s]: refused here, or handed to canopen's server."""
        if len(data) != 8:
            self.counts["malformed"] += 1
            return
        self.counts["sdo_requests"] += 1
        ccs = data[0] & 0xE0
        index, subindex = struct.unpack_from("<HB", data, 1)
        segment = _SEGMENTS.get(ccs)
        if ccs == sdo.REQUEST_ABORTED:
            self._segment = None
            self.store.sdo_aborted(data)
            return
        if segment is not None and segment != self._segment:
            self._abort(*self._target(), sdo.ABORT_INVALID_COMMAND_SPECIFIER)
            return
        if ccs not in (sdo.REQUEST_UPLOAD, sdo.REQUEST_DOWNLOAD) and segment is None:
            self._segment = None
            self._abort(index, subindex, sdo.ABORT_INVALID_COMMAND_SPECIFIER)
            return
        if ccs == sdo.REQUEST_DOWNLOAD and not data[0] & sdo.EXPEDITED:
            try:   # a segmented download into a missing or read-only object: refused at once
                obj = self.store.find(index, subindex)
                if not obj.writable:
                    raise SdoAbortedError(sdo.ABORT_WRITE_READONLY)
            except SdoAbortedError as exc:
                self._abort(index, subindex, exc.code)
                return
        self._request = data
        self.writing = True
        try:
            self.store.serve_sdo(SDO_RX_BASE + self.node_id, data, now)
        finally:
            self.writing = False

    def _target(self) -> tuple[int, int]:
        if len(self._request) == 8 and self._request[0] & 0xE0 in (sdo.REQUEST_UPLOAD, sdo.REQUEST_DOWNLOAD):
            return struct.unpack_from("<HB", self._request, 1)
        return 0, 0

    def _abort(self, index: int, subindex: int, code: int) -> None:
        self._transmit(self.response_id(), struct.pack("<BHBL", sdo.RESPONSE_ABORTED, index, subindex, code))

    def response_sent(self, response: bytes) -> None:
        """Follow the server's answers: which segmented transfer runs, how many aborts."""
        scs, request = response[0] & 0xE0, self._request
        if scs == sdo.RESPONSE_ABORTED:
            self.counts["sdo_aborts"] += 1
            self.last_abort_code = struct.unpack_from("<L", response, 4)[0]
            self._segment = None
        elif scs == sdo.RESPONSE_UPLOAD:
            self._segment = None if response[0] & sdo.EXPEDITED else "upload"
        elif scs == sdo.RESPONSE_SEGMENT_UPLOAD and response[0] & sdo.NO_MORE_DATA:
            self._segment = None
        elif scs == sdo.RESPONSE_DOWNLOAD:
            self._segment = None if request and request[0] & sdo.EXPEDITED else "download"
        elif scs == sdo.RESPONSE_SEGMENT_DOWNLOAD and request and request[0] & sdo.NO_MORE_DATA:
            self._segment = None

    def reset(self) -> None:
        """No transfer runs (a reset)."""
        self._segment = None
