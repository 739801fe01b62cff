"""LSS of a CANopen slave (CiA 305): its node ID and bit rate set over the bus.

The LSS master sends on 0x7E5, the slaves answer on 0x7E4, eight bytes each way. A slave
is in the LSS waiting state or the configuration state; it leaves waiting by a switch
state global (all slaves) or selective (the one whose LSS address matches: vendor ID,
product code, revision number and serial number of 0x1018), or by fast scan (the
unconfigured slave of the lowest LSS address, found bit by bit). In configuration state
it takes a pending node ID and bit timing, stores them, and tells its identity.

A slave whose node ID is :data:`UNCONFIGURED` (0xFF) does not boot: it answers LSS only.
Once it has a pending node ID, the switch back to the waiting state activates it (the
slave resets its communication and boots with it: the ``on_activate`` callback); a
configured slave's new node ID becomes active at its next NMT reset communication.
What store configuration saved is what the slave starts with at its next power-on.
"""
from __future__ import annotations

import struct
from collections.abc import Callable

#: COB-IDs: master -> slave, slave -> master.
LSS_MASTER_COB_ID, LSS_SLAVE_COB_ID = 0x7E5, 0x7E4
#: The node ID of a slave that has none.
UNCONFIGURED = 0xFF
WAITING, CONFIGURATION = "waiting", "configuration"
#: Command specifiers (CiA 305).
SWITCH_GLOBAL, CONFIGURE_NODE_ID, CONFIGURE_BIT_TIMING = 0x04, 0x11, 0x13
ACTIVATE_BIT_TIMING, STORE_CONFIGURATION = 0x15, 0x17
SWITCH_SELECTIVE_FIRST, SWITCH_SELECTIVE_LAST, SWITCH_SELECTIVE_RESPONSE = 0x40, 0x43, 0x44
IDENTIFY_REMOTE_FIRST, IDENTIFY_REMOTE_LAST = 0x46, 0x4B
IDENTIFY_NON_CONFIGURED, IDENTIFY_SLAVE, NON_CONFIGURED_SLAVE = 0x4C, 0x4F, 0x50
FAST_SCAN, INQUIRE_FIRST, INQUIRE_NODE_ID = 0x51, 0x5A, 0x5E
#: Fast scan's "bit checked" that restarts the scan: every unconfigured slave answers.
FAST_SCAN_RESTART = 0x80
#: Bit timing table 0 (CiA 305): index -> bit rate [kbit/s]; 5 is 100 kbit/s, which no EDS lists.
BIT_RATES_KBIT = (1000, 800, 500, 250, 125, 100, 50, 20, 10)
#: Error codes of the configure and store answers.
OK, REFUSED = 0, 1


class LssSlave:
    """The LSS slave of one device.

    Parameters
    ----------
    address : callable
        ``address() -> (vendor ID, product code, revision number, serial number)``: the
        device's 0x1018 sub 1-4, read at each request.
    node_id : int
        Node ID at power-on, 1..127 or :data:`UNCONFIGURED`.
    bit_rates_kbit : set of int
        Bit rates the device supports [kbit/s] (its EDS's ``BaudRate_*``).
    bit_rate_kbit : int
        Bit rate at power-on [kbit/s].
    reply : callable
        ``reply(data)``: send an 8-byte answer on :data:`LSS_SLAVE_COB_ID`.
    on_activate : callable
        ``on_activate(node_id)``: an unconfigured slave's pending node ID is to become
        active: the device resets its communication (:meth:`node_id_activated`) and boots.

    Attributes
    ----------
    state : {"waiting", "configuration"}
    active_node_id, pending_node_id : int
    pending_bit_rate_kbit, active_bit_rate_kbit : int
        Bit rate configured, and the one activated (the device would switch to it) [kbit/s].
    stored : tuple of (int, int) or None
        (node ID, bit rate [kbit/s]) saved by store configuration: the power-on values.
    counts : dict of str to int
        Requests taken, answers sent, malformed requests.
    """

    def __init__(self, address: Callable[[], tuple[int, int, int, int]], node_id: int, bit_rates_kbit: set[int],
                 bit_rate_kbit: int, reply: Callable[[bytes], None], on_activate: Callable[[int], None]):
        self.address = address
        self.bit_rates_kbit = bit_rates_kbit
        self._reply = reply
        self.on_activate = on_activate
        self.stored: tuple[int, int] | None = None
        self._power_on_values = (node_id, bit_rate_kbit)
        self.counts = dict.fromkeys(("requests", "answers", "malformed"), 0)
        self.power_on()

    def power_on(self) -> None:
        """The device is switched on: waiting state, the stored node ID and bit rate (else the initial ones)."""
        node_id, bit_rate = self.stored or self._power_on_values
        self.state = WAITING
        self.active_node_id = self.pending_node_id = node_id
        self.active_bit_rate_kbit = self.pending_bit_rate_kbit = bit_rate
        self._selected: list[bool] = []     # matches of the switch state selective sequence so far
        self._identify: list[int] = []      # values of the identify remote slave sequence so far
        self._scan_position = 0             # fast scan: the LSS address part under scan

    @property
    def configured(self) -> bool:
        """The active node ID is a valid one (1..127)."""
        return self.active_node_id != UNCONFIGURED

    def node_id_activated(self) -> None:
        """NMT reset communication: the pending node ID is now the active one."""
        self.active_node_id = self.pending_node_id

    def on_request(self, data: bytes) -> None:
        """An LSS request from the master (``data``, 8 bytes); one of another length is counted malformed."""
        if len(data) != 8:
            self.counts["malformed"] += 1
            return
        self.counts["requests"] += 1
        cs = data[0]
        value = struct.unpack_from("<L", data, 1)[0]
        if cs == SWITCH_GLOBAL:
            self._switch_global(data[1])
        elif SWITCH_SELECTIVE_FIRST <= cs <= SWITCH_SELECTIVE_LAST:
            self._switch_selective(cs - SWITCH_SELECTIVE_FIRST, value)
        elif IDENTIFY_REMOTE_FIRST <= cs <= IDENTIFY_REMOTE_LAST:
            self._identify_remote(cs - IDENTIFY_REMOTE_FIRST, value)
        elif cs == IDENTIFY_NON_CONFIGURED:
            if self._non_configured():
                self._answer(NON_CONFIGURED_SLAVE)
        elif cs == FAST_SCAN:
            self._fast_scan(value, data[5], data[6], data[7])
        elif self.state == CONFIGURATION:
            self._configuration_request(cs, data)

    # --- waiting state: getting into configuration ------------------------------------------
    def _switch_global(self, mode: int) -> None:
        if mode == 1:
            self.state = CONFIGURATION
        elif mode == 0:
            leaving = self.state == CONFIGURATION
            self.state, self._selected = WAITING, []
            if leaving and not self.configured and self.pending_node_id != UNCONFIGURED:
                self.on_activate(self.pending_node_id)

    def _switch_selective(self, part: int, value: int) -> None:
        if self.state != WAITING:
            return
        if part == 0:
            self._selected = []
        if len(self._selected) != part:     # out of sequence: start again with the vendor ID
            self._selected = []
            return
        self._selected.append(self.address()[part] == value)
        if part == 3:
            matched, self._selected = all(self._selected), []
            if matched:
                self.state = CONFIGURATION
                self._answer(SWITCH_SELECTIVE_RESPONSE)

    def _identify_remote(self, part: int, value: int) -> None:
        """Vendor, product, revision low / high, serial low / high: the slaves inside the range answer."""
        if part == 0:
            self._identify = []
        if len(self._identify) != part:
            self._identify = []
            return
        self._identify.append(value)
        if part == 5:
            vendor, product, revision_low, revision_high, serial_low, serial_high = self._identify
            own = self.address()
            if (own[0], own[1]) == (vendor, product) and revision_low <= own[2] <= revision_high \
                    and serial_low <= own[3] <= serial_high:
                self._answer(IDENTIFY_SLAVE)
            self._identify = []

    def _non_configured(self) -> bool:
        return not self.configured and self.pending_node_id == UNCONFIGURED

    def _fast_scan(self, id_number: int, bit_checked: int, sub: int, following: int) -> None:
        """Answer while the bits ``bit_checked``..31 of LSS address part ``sub`` are ``id_number``'s;
        the whole address matched (bit 0 of the serial number, then back to part 0): configuration."""
        if self.state != WAITING or not self._non_configured():
            return
        if bit_checked == FAST_SCAN_RESTART:
            self._scan_position = 0
            self._answer(IDENTIFY_SLAVE)
            return
        if bit_checked > 31 or sub > 3 or following > 3 or sub != self._scan_position:
            return
        mask = (0xFFFFFFFF << bit_checked) & 0xFFFFFFFF
        if self.address()[sub] & mask != id_number & mask:
            return
        self._answer(IDENTIFY_SLAVE)
        self._scan_position = following
        if bit_checked == 0 and following < sub:
            self.state = CONFIGURATION

    # --- configuration state ----------------------------------------------------------------
    def _configuration_request(self, cs: int, data: bytes) -> None:
        if cs == CONFIGURE_NODE_ID:
            node_id = data[1]
            valid = 1 <= node_id <= 127 or node_id == UNCONFIGURED
            if valid:
                self.pending_node_id = node_id
            self._answer(CONFIGURE_NODE_ID, bytes([OK if valid else REFUSED]))
        elif cs == CONFIGURE_BIT_TIMING:
            table, index = data[1], data[2]
            rate = BIT_RATES_KBIT[index] if table == 0 and index < len(BIT_RATES_KBIT) else None
            if rate in self.bit_rates_kbit:
                self.pending_bit_rate_kbit = rate
            self._answer(CONFIGURE_BIT_TIMING, bytes([OK if rate in self.bit_rates_kbit else REFUSED]))
        elif cs == ACTIVATE_BIT_TIMING:
            self.active_bit_rate_kbit = self.pending_bit_rate_kbit
        elif cs == STORE_CONFIGURATION:
            self.stored = (self.pending_node_id, self.pending_bit_rate_kbit)
            self._answer(STORE_CONFIGURATION, bytes([OK]))
        elif INQUIRE_FIRST <= cs < INQUIRE_NODE_ID:
            self._answer(cs, struct.pack("<L", self.address()[cs - INQUIRE_FIRST]))
        elif cs == INQUIRE_NODE_ID:
            self._answer(INQUIRE_NODE_ID, bytes([self.active_node_id]))

    def _answer(self, cs: int, payload: bytes = b"") -> None:
        self.counts["answers"] += 1
        self._reply(bytes([cs]) + payload.ljust(7, b"\x00"))
