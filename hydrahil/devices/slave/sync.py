"""The SYNC consumer of a CANopen slave (CiA 301): the COB-ID it listens to (0x1005)."""
from __future__ import annotations

from hydrahil.devices.slave.cob_id import split_cob_id
from hydrahil.devices.slave.local_node import LocalStore

DEFAULT_SYNC_COB_ID = 0x080
SYNC_COB_ID = 0x1005


class SyncConsumer:
    """The SYNC identifier of ``store``'s 0x1005 (default 0x080), read once per change."""

    def __init__(self, store: LocalStore):
        self.store = store
        self._cob: tuple[int, bool] | None = None

    def cob_id(self) -> tuple[int, bool]:
        """The SYNC frame's identifier and whether it is a 29-bit one."""
        if self._cob is None:
            if SYNC_COB_ID not in self.store:
                self._cob = (DEFAULT_SYNC_COB_ID, False)
            else:
                self._cob = split_cob_id(self.store.unsigned(SYNC_COB_ID, 0))
        return self._cob

    @staticmethod
    def valid_frame(data: bytes) -> bool:
        """A SYNC frame carries no data or its one-byte counter."""
        return len(data) <= 1

    def forget(self) -> None:
        """0x1005 may have changed: read it again when next needed."""
        self._cob = None
