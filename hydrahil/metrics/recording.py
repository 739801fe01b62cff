"""Analysis of a recorded bus (any python-can log format) against a CAN matrix.

Works on recordings of hydrahil's nodes and on ones taken on real hardware: only the
DBC and the frames' timestamps are used.
"""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np

from hydrahil.bus.codec import FrameInbox, MatrixCodec
from hydrahil.errors import ConfigError
from hydrahil.metrics.latency import percentiles_us


@dataclass
class MessageTrack:
    """What one message did in a recording: arrival times, decoded values, E2E outcome."""

    name: str
    times: list = field(default_factory=list)
    values: list = field(default_factory=list)

    def cycle_stats(self) -> dict:
        """Inter-frame time percentiles [us] of the accepted frames."""
        return percentiles_us(np.diff(self.times), points=(50, 99)) if len(self.times) > 1 else {}


@dataclass
class Recording:
    """A decoded recording: per-message tracks and E2E counts."""

    codec: MatrixCodec
    tracks: dict[str, MessageTrack]
    rejected: Counter
    lost: int
    frames: int
    foreign: int

    def signal(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Times [s] and values [DBC units] of one signal."""
        message = self.codec.message_for_signal(name).name
        track = self.tracks[message]
        return np.asarray(track.times), np.asarray([v[name] for v in track.values])


def read_recording(path: str | Path, codec: MatrixCodec) -> Recording:
    """Decode every frame of the log at ``path`` that ``codec`` knows, checking E2E.

    A frame recorded twice (sent by one node and received by another, both logged at
    the same instant by a node's recorder) is counted once.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"recording not found: {path}")
    inbox = FrameInbox(list(codec.by_name.values()))
    tracks = {name: MessageTrack(name) for name in codec.by_name}
    frames = foreign = 0
    try:
        reader = can.LogReader(str(path))
    except ValueError as exc:
        raise ConfigError(f"cannot read {path}: {exc}") from None
    with reader:
        for msg in reader:
            if msg.is_error_frame or msg.is_remote_frame:
                continue
            frames += 1
            accepted = inbox.accept(msg.arbitration_id, msg.is_extended_id, msg.data, msg.timestamp)
            if accepted is None:
                if (msg.arbitration_id, msg.is_extended_id) not in codec.by_id:
                    foreign += 1
                continue
            message, values = accepted
            tracks[message.name].times.append(msg.timestamp)
            tracks[message.name].values.append(values)
    return Recording(codec, tracks, inbox.rejected, inbox.lost, frames, foreign)


def sensor_to_command_latency(recording: Recording, sensor_messages, command_messages) -> np.ndarray:
    """Latency [s] from each completed sensor set to the first command frame after it.

    A set is complete at the last arrival of a frame of each sensor message since the
    previous command; commands with no complete set before them are skipped.
    """
    events = []
    for name in sensor_messages:
        events += [(t, 0, name) for t in recording.tracks[name].times]
    for name in command_messages:
        events += [(t, 1, name) for t in recording.tracks[name].times]
    events.sort()
    wanted = set(sensor_messages)
    seen, set_time, latencies = set(), None, []
    for t, kind, name in events:
        if kind == 0:
            seen.add(name)
            if seen >= wanted:
                set_time, seen = t, set()
        elif set_time is not None:
            latencies.append(t - set_time)
            set_time = None
    return np.asarray(latencies)
