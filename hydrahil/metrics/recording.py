"""Analysis of a recorded bus (any python-can log format) against a CAN matrix.

Works on recordings of hydrahil's nodes and on ones taken on real hardware: only the
DBC and the frames' timestamps are used. Damaged files read up to the damage
(:mod:`hydrahil.metrics.log_files`).
"""
from __future__ import annotations

import math
from collections import Counter, deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np

from hydrahil.matrix.codec import FrameInbox, MatrixCodec
from hydrahil.metrics.latency import percentiles_us
from hydrahil.metrics.log_files import LogFile


@dataclass
class MessageTrack:
    """What one message did in a recording: arrival times, decoded values, E2E outcome."""

    name: str
    times: list = field(default_factory=list)
    values: list = field(default_factory=list)

    def cycle_stats(self) -> dict:
        """Inter-frame time percentiles [us] of the accepted frames."""
        return percentiles_us(np.diff(self.times), points=(50, 99)) if len(self.times) > 1 else {}


#: Largest time [s] between two logged copies of one bus frame.
COPY_WINDOW_S = 1e-3


@dataclass
class _Original:
    time: float
    seen: set


class CopyFilter:
    """Recognises copies of one bus frame logged more than once.

    A hardware logger or a node's recorder may log a frame once as sent (TX) and again
    as received (RX), or once on each of two channels bridged to one bus. A frame is a
    copy when an earlier logged frame has the same ID, ID kind and data within
    ``window_s`` [s] and was logged in another direction or on another channel (each
    direction and channel copies an original once), or when it is that very record again
    (same time too). A frame sent twice by a node is logged twice in one place: no copy.
    Frames without a time are never copies.
    """

    def __init__(self, window_s: float = COPY_WINDOW_S):
        self.window_s = window_s
        self.copies = 0
        self._recent: dict[tuple, list[_Original]] = {}
        self._order: deque[tuple[float, tuple]] = deque()

    def is_copy(self, msg: can.Message) -> bool:
        """Whether ``msg`` is a copy of a frame seen before (counted in :attr:`copies`)."""
        where, t = (msg.is_rx, msg.channel), msg.timestamp
        if not math.isfinite(t):
            return False  # a frame without time (candump without -t): copies cannot be told
        key = (msg.arbitration_id, msg.is_extended_id, bytes(msg.data))
        while self._order and self._order[0][0] < t - self.window_s:
            _, old = self._order.popleft()
            originals = self._recent[old]
            originals.pop(0)
            if not originals:
                del self._recent[old]
        for original in self._recent.get(key, ()):
            dt = abs(t - original.time)
            if dt <= self.window_s and (where not in original.seen or dt == 0):
                original.seen.add(where)
                self.copies += 1
                return True
        self._recent.setdefault(key, []).append(_Original(t, {where}))
        self._order.append((t, key))
        return False


@dataclass
class Recording:
    """A decoded recording: per-message tracks, E2E counts and how the file read.

    ``frames`` counts the data frames on the bus (a frame logged twice once),
    ``copies`` the second logged copies skipped, ``damage`` the one-line account of a
    damaged file (None when it read to the end).
    """

    codec: MatrixCodec
    tracks: dict[str, MessageTrack]
    rejected: Counter
    lost: int
    frames: int
    foreign: int
    copies: int
    format: str
    damage: str | None

    def signal(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Times [s] and values [DBC units] of one signal."""
        message = self.codec.message_for_signal(name).name
        track = self.tracks[message]
        return np.asarray(track.times), np.asarray([v[name] for v in track.values])


def read_recording(path: str | Path, codec: MatrixCodec) -> Recording:
    """Decode every frame of the log at ``path`` that ``codec`` knows, checking E2E.

    The format is told by the content (:class:`LogFile`); a damaged file is read up to
    the damage, which :attr:`Recording.damage` describes. A frame logged more than once
    (TX and RX copies, two bridged channels: :class:`CopyFilter`) counts once.
    """
    log = LogFile(path)
    inbox = FrameInbox(list(codec.by_name.values()))
    tracks = {name: MessageTrack(name) for name in codec.by_name}
    copies = CopyFilter()
    frames = foreign = 0
    for msg in log:
        if msg.is_error_frame or msg.is_remote_frame or copies.is_copy(msg):
            continue
        frames += 1
        now = msg.timestamp if math.isfinite(msg.timestamp) else None  # untimed candump output
        accepted = inbox.accept(msg.arbitration_id, msg.is_extended_id, msg.data, now)
        if accepted is None:
            if (msg.arbitration_id, msg.is_extended_id) not in codec.by_id:
                foreign += 1
            continue
        message, values = accepted
        tracks[message.name].times.append(msg.timestamp)
        tracks[message.name].values.append(values)
    return Recording(codec, tracks, inbox.rejected, inbox.lost, frames, foreign, copies.copies,
                     log.format, log.damage())


def controller_reactions(recording: Recording, sensor_messages: Sequence[str],
                         command_messages: Sequence[str]) -> np.ndarray:
    """Controller reaction times [s]: last sensor frame of a complete set to the next command frame.

    Measured on the recording's timestamps. A set is complete at the last arrival of a
    frame of each sensor message since the previous command; commands with no complete
    set before them are skipped, and so are frames without a time (NaN).
    """
    events = []
    for name in sensor_messages:
        events += [(t, 0, name) for t in recording.tracks[name].times if math.isfinite(t)]
    for name in command_messages:
        events += [(t, 1, name) for t in recording.tracks[name].times if math.isfinite(t)]
    events.sort()
    wanted = set(sensor_messages)
    seen, set_time, reactions = set(), None, []
    for t, kind, name in events:
        if kind == 0:
            seen.add(name)
            if seen >= wanted:
                set_time, seen = t, set()
        elif set_time is not None:
            reactions.append(t - set_time)
            set_time = None
    return np.asarray(reactions)
