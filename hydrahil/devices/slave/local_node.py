"""What the slave needs of ``canopen.LocalNode`` beyond its public interface, in one place.

``canopen``'s local node keeps the object dictionary's data store and answers SDO. The
slave also resolves objects (``LocalNode._find_object``), writes its own values into the
store without the write callbacks, takes NMT away from canopen's ``NmtSlave`` (which would
start a threaded heartbeat on a 0x1017 write), feeds SDO requests to the server by hand
and gives the node another node ID (LSS: its SDO server's COB-IDs and the ``$NODEID``
defaults of the object dictionary, resolved by canopen's EDS reader). Every such reach into canopen is here, so a canopen release that changes them
breaks this module only.
"""
from __future__ import annotations

from collections.abc import Callable

import canopen
from canopen import objectdictionary
from canopen.objectdictionary.eds import _convert_variable
from canopen.sdo import SdoAbortedError


class _SlaveNetwork(canopen.Network):
    """The ``canopen.Network`` the local node talks through: every frame goes to
    ``transmit(can_id, data)``; a periodic task is refused (no threads)."""

    def __init__(self, transmit: Callable[[int, bytes], None]):
        super().__init__(bus=None)
        self._transmit = transmit

    def send_message(self, can_id: int, data: bytes, remote: bool = False) -> None:
        self._transmit(can_id, bytes(data))

    def send_periodic(self, can_id, data, period, remote=False):
        raise RuntimeError("a tick-driven slave sends nothing periodically by itself")


class LocalStore:
    """A ``canopen.LocalNode`` for node ``node_id`` on ``od`` whose frames go to
    ``transmit(can_id, data)``, with the object access the slave's services use.

    Attributes
    ----------
    local : canopen.LocalNode
        For profiles: ``add_write_callback`` / ``add_read_callback``.
    od : canopen.ObjectDictionary
    """

    def __init__(self, node_id: int, od: canopen.ObjectDictionary, transmit: Callable[[int, bytes], None]):
        self.local = canopen.LocalNode(node_id, od)
        self.od = od
        # NmtSlave would start a send_periodic heartbeat on a 0x1017 write: the slave owns NMT.
        self.local._write_callbacks.remove(self.local.nmt.on_write)
        self.local.associate_network(_SlaveNetwork(transmit))

    def __contains__(self, index: int) -> bool:
        return index in self.od

    def find(self, index: int, subindex: int) -> objectdictionary.ODVariable:
        """The object ``index``:``subindex``; ``SdoAbortedError`` if the dictionary has none."""
        return self.local._find_object(index, subindex)

    def raw(self, index: int, subindex: int) -> bytes:
        """The object's bytes (read callbacks, store, EDS default)."""
        return self.local.get_data(index, subindex)

    def write(self, index: int, subindex: int, raw: bytes) -> None:
        """A write from the bus (an RPDO): the write callbacks may refuse it (``SdoAbortedError``)."""
        self.local.set_data(index, subindex, raw)

    def store(self, index: int, subindex: int, raw: bytes) -> None:
        """The device's own write: no access rights, no write callbacks."""
        self.local.data_store.setdefault(index, {})[subindex] = raw

    def unsigned(self, index: int, subindex: int) -> int:
        """An unsigned object as an integer (0 if it holds nothing)."""
        try:
            return int.from_bytes(self.raw(index, subindex), "little")
        except SdoAbortedError:
            return 0

    def subindices(self, index: int) -> list[int]:
        """Sub-indices of object ``index`` in ascending order: [0] for a variable, [] if absent."""
        obj = self.od.get(index)
        if obj is None:
            return []
        return sorted(obj) if isinstance(obj, (objectdictionary.ODRecord, objectdictionary.ODArray)) else [0]

    def drop_stored_entries(self, index: int) -> None:
        """Forget the stored sub-indices above 0 of ``index`` (an emptied error history)."""
        stored = self.local.data_store.get(index, {})
        for k in list(stored):
            if k:
                del stored[k]

    def reset_to_defaults(self, keep: Callable[[int], bool]) -> None:
        """Forget every stored object except those ``keep(index)``: they read as their EDS default again."""
        store = self.local.data_store
        for index in list(store):
            if not keep(index):
                del store[index]

    def renumber(self, node_id: int) -> None:
        """The node is node ``node_id`` from now on: SDO server COB-IDs and every ``$NODEID``
        default (and DCF ``ParameterValue``) of the object dictionary follow it."""
        self.local.id = self.od.node_id = node_id
        self.local.sdo.rx_cobid, self.local.sdo.tx_cobid = 0x600 + node_id, 0x580 + node_id
        for obj in self.od.values():
            members = obj.values() if isinstance(obj, (objectdictionary.ODRecord, objectdictionary.ODArray)) else [obj]
            for var in members:
                default_raw, value_raw = getattr(var, "default_raw", None), getattr(var, "value_raw", None)
                if var.relative and default_raw is not None:
                    var.default = _convert_variable(node_id, var.data_type, default_raw)
                if value_raw is not None and "$NODEID" in value_raw.upper():
                    var.value = _convert_variable(node_id, var.data_type, value_raw)

    def serve_sdo(self, cob_id: int, request: bytes, now: float) -> None:
        """Hand an SDO request to canopen's server; it answers through ``transmit``."""
        self.local.sdo.on_request(cob_id, bytearray(request), now)

    def sdo_aborted(self, request: bytes) -> None:
        """The client aborted the transfer under way."""
        self.local.sdo.request_aborted(request)
