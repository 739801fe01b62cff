"""NMT of a CANopen slave (CiA 301): its states and the commands of the master.

The slave (:class:`~hydrahil.devices.canopen_slave.CanopenSlave`) runs the state
machine: boot-up to PRE-OPERATIONAL, start, stop, pre-operational, reset node (every
object back to its EDS default) and reset communication (objects 0x1000-0x1FFF).
"""
from __future__ import annotations

INITIALISING, PRE_OPERATIONAL = "INITIALISING", "PRE-OPERATIONAL"
OPERATIONAL, STOPPED = "OPERATIONAL", "STOPPED"
#: NMT state -> the state byte of boot-up (0) and heartbeat frames.
STATE_BYTE = {INITIALISING: 0x00, STOPPED: 0x04, OPERATIONAL: 0x05, PRE_OPERATIONAL: 0x7F}
#: NMT command specifiers (CiA 301).
NMT_START, NMT_STOP, NMT_PRE_OPERATIONAL, NMT_RESET_NODE, NMT_RESET_COMMUNICATION = 0x01, 0x02, 0x80, 0x81, 0x82
#: Command specifier -> the state it enters (the resets boot again instead).
NMT_TARGETS = {NMT_START: OPERATIONAL, NMT_STOP: STOPPED, NMT_PRE_OPERATIONAL: PRE_OPERATIONAL}
NMT_COB_ID = 0x000
#: The communication profile area: what reset communication restores.
COMMUNICATION_OBJECTS = range(0x1000, 0x2000)


def nmt_command(data: bytes, node_id: int) -> int | None:
    """The command specifier of NMT frame ``data`` for node ``node_id`` (None: for another node).

    Raises ``ValueError`` for a frame that is not two bytes long.
    """
    if len(data) != 2:
        raise ValueError(f"NMT frame of {len(data)} bytes")
    command, target = data
    return command if target in (0, node_id) else None
