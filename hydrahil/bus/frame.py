"""The frame record of the in-process paths: a ``can.Message`` built without its argument handling.

The nodes send and the link model delivers several frames per simulated millisecond;
``can.Message.__init__`` resolves defaults, the data's type and the DLC for each of
them, about half the cost of a frame record. :class:`Frame` is a ``can.Message`` (every
python-can bus, listener and writer takes it; its copies are plain messages) whose
fields are given whole by code that has them already consistent.
"""
from __future__ import annotations

import can


class Frame(can.Message):
    """A ``can.Message`` made from its fields as they are, with no defaults or checks.

    Parameters
    ----------
    timestamp : float
        Time stamp [s].
    arbitration_id : int
        CAN identifier.
    is_extended_id, is_remote_frame, is_error_frame : bool
        Frame format and type.
    channel : object
        python-can channel (None in process).
    dlc : int
        Data length code (the number of data bytes for a classic frame) [bytes].
    data : bytes-like
        Data bytes, copied into a fresh ``bytearray`` as ``can.Message`` copies bytes
        (empty for a remote frame: the caller passes none).
    is_fd, is_rx, bitrate_switch, error_state_indicator : bool
        CAN FD and direction flags.

    The arguments are ``can.Message``'s, in its order, all required; no ``check``.
    """

    __slots__ = ()

    def __init__(self, timestamp: float, arbitration_id: int, is_extended_id: bool, is_remote_frame: bool,
                 is_error_frame: bool, channel: can.typechecking.Channel | None, dlc: int,
                 data: bytes | bytearray, is_fd: bool, is_rx: bool,
                 bitrate_switch: bool, error_state_indicator: bool):
        self.timestamp = timestamp
        self.arbitration_id = arbitration_id
        self.is_extended_id = is_extended_id
        self.is_remote_frame = is_remote_frame
        self.is_error_frame = is_error_frame
        self.channel = channel
        self.dlc = dlc
        self.data = bytearray(data)
        self.is_fd = is_fd
        self.is_rx = is_rx
        self.bitrate_switch = bitrate_switch
        self.error_state_indicator = error_state_indicator
