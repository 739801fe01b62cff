"""Reader for candump's default output (``candump can0``, without ``-l``/``-L``).

The default output is meant for a screen, one frame a line::

      can0  123   [8]  11 22 33 44 55 66 77 88
    (1436509052.249713)  can0  12345678   [2]  11 22
      can0  123   [0]  remote request
      can0  TX - -  123  [12]  00 11 22 33 44 55 66 77 88 99 AA BB

python-can reads only the ``-l``/``-L`` form (``(time) can0 123#1122``); this reader
yields :class:`can.Message` objects from the default one. Times come from
``-t a`` (seconds since the epoch), ``-t A`` (local date and time) or ``-t z`` (seconds
since the start); without ``-t`` a frame's time is unknown (NaN). ``-t d`` prints
differences between frames and is read as if it were ``-t z``.
"""
from __future__ import annotations

import re
from collections.abc import Iterator
from datetime import datetime
from typing import Any

import can
from can.io.generic import TextIOMessageReader

#: One frame line of candump's default output (colours and ``-a`` ASCII allowed).
CANDUMP_LINE = re.compile(
    r"\s*(?:\((?P<time>[^)]*)\)\s+)?(?P<channel>\S+)\s+(?:(?P<direction>[RT]X)\s+\S\s+\S\s+)?"
    r"(?P<id>[0-9A-Fa-f]{3}|[0-9A-Fa-f]{8})\s+\[(?P<length>\d{1,2})\]\s*(?P<payload>.*)")
_COLOUR = re.compile(r"\x1b\[[0-9;]*m")
_BYTE = re.compile(r"[0-9A-Fa-f]{2}")
_CAN_ERR_FLAG = 0x20000000


def _timestamp(text: str | None) -> float:
    """Seconds from a candump ``-t`` time; NaN without one."""
    if text is None:
        return float("nan")
    text = text.strip()
    if "-" in text:  # -t A: local date and time
        return datetime.strptime(text, "%Y-%m-%d %H:%M:%S.%f").timestamp()
    return float(text)


def parse_line(line: str) -> can.Message | None:
    """The frame on one line of candump's default output; None for a blank or note line.

    Raises ValueError when the line is not a frame or carries fewer data bytes than its
    length field announces (a line cut short).
    """
    text = _COLOUR.sub("", line).rstrip()
    if not text.strip() or text.startswith("\t"):  # blank, or -e's error-frame explanation
        return None
    match = CANDUMP_LINE.fullmatch(text)
    if match is None:
        raise ValueError(f"not a candump frame line: {text.strip()[:60]!r}")
    id_text, length_text = match["id"], match["length"]
    can_id, length = int(id_text, 16), int(length_text)
    common: dict[str, Any] = dict(timestamp=_timestamp(match["time"]), channel=match["channel"],
                                  is_rx=match["direction"] != "TX", is_extended_id=len(id_text) == 8)
    if len(id_text) == 8 and can_id & _CAN_ERR_FLAG:
        return can.Message(is_error_frame=True, arbitration_id=can_id & 0x1FFFFFFF, **common)
    if match["payload"].startswith("remote request"):
        return can.Message(arbitration_id=can_id, is_remote_frame=True, dlc=length, **common)
    tokens = match["payload"].split()[:length]
    data = bytes(int(token, 16) for token in tokens if _BYTE.fullmatch(token))
    if len(data) < length:
        raise ValueError(f"[{length}] announces {length} data bytes, the line has {len(data)}")
    return can.Message(arbitration_id=can_id, data=data, is_fd=len(length_text) == 2, **common)


class CandumpTextReader(TextIOMessageReader):
    """python-can reader of candump's default output; see :func:`parse_line`."""

    def __init__(self, file, **kwargs: Any) -> None:
        super().__init__(file, mode="r")

    def __iter__(self) -> Iterator[can.Message]:
        for line in self.file:
            msg = parse_line(line)
            if msg is not None:
                yield msg
        self.stop()
