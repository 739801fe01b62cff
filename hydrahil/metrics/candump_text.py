"""python-can reader for candump's default output (``candump can0``, without ``-l``/``-L``).

The default output is meant for a screen, one frame a line::

      can0  123   [8]  11 22 33 44 55 66 77 88
     (1436509052.249713)  can0  12345678   [2]  11 22
      can0  123   [0]  remote request

python-can reads only the ``-l``/``-L`` form (``(time) can0 123#1122``). The lines are
parsed by cantools' log reader; this module turns them into :class:`can.Message`
objects. Times come from ``-t a`` (seconds since the epoch), ``-t A`` (local date and
time) or ``-t z``/``-t d`` (seconds since the start / the previous frame, as printed);
without ``-t`` a frame's time is unknown (NaN). Error frames are skipped.
"""
from __future__ import annotations

import datetime
import io
import re
from collections.abc import Iterator
from typing import Any, cast

import can
from can.io.generic import TextIOMessageReader
from cantools.logreader import CandumpDefaultPattern, CandumpTimestampedPattern, Parser

#: The frame lines of candump's default output, without and with ``-t``.
CANDUMP_PATTERNS = (CandumpDefaultPattern.pattern, CandumpTimestampedPattern.pattern)
_LENGTH = re.compile(r"\[(\d+)\]")


def _seconds(timestamp: datetime.datetime | datetime.timedelta | None) -> float:
    if isinstance(timestamp, datetime.datetime):
        return timestamp.timestamp()
    if isinstance(timestamp, datetime.timedelta):
        return timestamp.total_seconds()
    return float("nan")


class CandumpTextReader(TextIOMessageReader):
    """Frames of candump's default output; ``file`` needs ``readline``.

    Raises ValueError at a line that is not a frame, or that carries fewer data bytes
    than its ``[length]`` announces (a line cut short).
    """

    def __init__(self, file: Any, **kwargs: Any) -> None:
        super().__init__(file, mode="r")

    def __iter__(self) -> Iterator[can.Message]:
        for line, frame in Parser(cast(io.TextIOBase, self.file)).iterlines(keep_unknowns=True):
            if frame is None:  # blank, -e's error-frame explanation, an error frame, or no frame at all
                if line.strip() and not line.startswith("\t") and not any(p.match(line) for p in CANDUMP_PATTERNS):
                    raise ValueError(f"not a candump frame line: {line.strip()[:60]!r}")
                continue
            announced = _LENGTH.search(line)
            length = int(announced[1]) if announced else len(frame.data)
            if not frame.is_remote_frame and len(frame.data) < length:
                raise ValueError(f"[{length}] announces {length} data bytes, the line has {len(frame.data)}")
            yield can.Message(timestamp=_seconds(frame.timestamp), arbitration_id=frame.frame_id,
                              is_extended_id=frame.is_extended_frame, is_remote_frame=frame.is_remote_frame,
                              dlc=length, data=None if frame.is_remote_frame else frame.data,
                              is_fd=length > 8, channel=frame.channel)
        self.stop()
