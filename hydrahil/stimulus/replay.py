"""Replay of a recording into the bus as a rest-bus source: at its timing, freshly protected.

The recording's frames (python-can's formats, :class:`~hydrahil.metrics.log_files.LogFile`)
go out at their times from the first frame on, at the replay node's 1 ms ticks. Before
that each is filtered (``only``, ``drop``) and remapped (``OLD=NEW``, frame IDs or the
DBC's message names); a frame of a DBC message with E2E attributes, or with an alive
counter (``SigType`` ``MessageCounter`` or a counter's name), is decoded and encoded
again, so it carries this run's counter and CRC and an ECU's E2E check accepts it.
Frames of the run's own messages (the drive's and the ECU's) are never replayed: the
nodes of the run send those; nor frames no CAN controller sends (counted: ``unsendable``).
"""
from __future__ import annotations

from array import array
from dataclasses import dataclass, field
from pathlib import Path

import can
from cantools.database.can import Database, Message

from hydrahil.bus.frame import Frame
from hydrahil.bus.link import check_frame
from hydrahil.bus.node import Clock, Send, TickedNode, not_started
from hydrahil.errors import ConfigError, DbcError
from hydrahil.matrix.codec import build_protected, e2e_data_id, load_database
from hydrahil.metrics.log_files import LogFile
from hydrahil.restbus.protection import COUNTER_PATTERN, E2EEncoder, PlainEncoder, find_signal

#: Tick of the replay node [s]: frames leave within this of their recorded time.
REPLAY_TICK_S = 1e-3
#: Most frames replayed from one recording.
REPLAY_FRAMES_LIMIT = 2_000_000


@dataclass(frozen=True)
class ReplayOptions:
    """What of a recording is replayed, and as what.

    Attributes
    ----------
    remap : tuple of (str, str)
        ``(OLD, NEW)``: frames of OLD go out as NEW (frame IDs, ``0x`` hex or decimal, or message names).
    only : tuple of str
        Replay only these (recorded IDs or names); empty: all.
    drop : tuple of str
        Never replay these (recorded IDs or names).
    """

    remap: tuple[tuple[str, str], ...] = ()
    only: tuple[str, ...] = ()
    drop: tuple[str, ...] = ()


def parse_remap(text: str) -> tuple[str, str]:
    """``OLD=NEW`` (``--replay-map``) as a pair; :class:`ConfigError` when it is not one."""
    old, sep, new = text.partition("=")
    if not sep or not old.strip() or not new.strip():
        raise ConfigError(f"--replay-map {text!r}: expected OLD=NEW (frame IDs or message names)")
    return old.strip(), new.strip()


@dataclass
class ReplayCounts:
    """What became of the recording's frames."""

    recorded: int = 0
    sent: int = 0
    reprotected: int = 0
    remapped: int = 0
    filtered: int = 0
    own: int = 0
    unsendable: int = 0
    undecodable: int = 0
    by_id: dict = field(default_factory=dict)


class ReplayNode(TickedNode):
    """Sends a recording's frames at their recorded times from its start, renewed where protected.

    Parameters
    ----------
    frames : list of (float, int, bool, bytes, bool)
        Time from the first frame [s], frame ID, extended, payload, FD; in time order.
    encoders : dict
        (frame ID, extended) -> (cantools Message, encoder) of the messages whose frames are
        decoded and encoded again.
    """

    label = "replay"

    def __init__(self, frames: list, encoders: dict, counts: ReplayCounts, source: str):
        self.frames = frames
        self.encoders = encoders
        self.counts = counts
        self.source = source
        self.period_s = REPLAY_TICK_S
        self.phase_s = 0.0
        self.overruns = 0
        self.ticks = 0
        self.t0 = 0.0
        self.stages: list = []
        self._next = 0
        self._send: Send = not_started
        self.clock: Clock = not_started

    def start(self, now: float, send: Send, clock: Clock | None = None) -> None:
        self.t0 = now
        self._send = send
        self.clock = clock or (lambda: now)

    def on_frame(self, msg: can.Message, now: float) -> None:
        """A replay does not listen."""

    def on_tick(self, now: float) -> None:
        """Send every frame recorded up to this tick's time (those a skipped tick held back too)."""
        t = now - self.t0 + 1e-9
        frames, k = self.frames, self._next
        while k < len(frames) and frames[k][0] <= t:
            _, frame_id, extended, data, fd = frames[k]
            k += 1
            encoder = self.encoders.get((frame_id, extended))
            if encoder is not None:
                message, codec = encoder
                try:
                    values = message.decode(data, decode_choices=False, scaling=True, allow_truncated=False)
                    data = codec.encode(values)
                    self.counts.reprotected += 1
                except Exception:
                    self.counts.undecodable += 1
            self.counts.sent += 1
            self._send(Frame(now, frame_id, extended, False, False, None, len(data), data, fd, True, False, False))
        self._next = k
        self.ticks += 1

    def stop(self, now: float) -> None:
        """End of the run."""

    def duration_store(self) -> array:
        return array("d")

    def summary(self) -> dict:
        """``{"replay": ...}``: the recording, and what became of its frames."""
        c = self.counts
        return {"replay": {"file": self.source, "frames_recorded": c.recorded, "frames_sent": c.sent,
                           "reprotected": c.reprotected, "remapped": c.remapped, "filtered": c.filtered,
                           "own_messages_left_out": c.own, "unsendable": c.unsendable,
                           "undecodable": c.undecodable}}


def build_replay(path: str | Path, dbc: str | Path, options: ReplayOptions = ReplayOptions(),
                 own: tuple[tuple[int, bool], ...] = ()) -> ReplayNode:
    """The :class:`ReplayNode` of the recording at ``path`` with the DBC at ``dbc``; ``own``:
    (frame ID, extended) of the run's own messages, never replayed."""
    try:
        database = load_database(dbc)
    except DbcError as exc:
        raise ConfigError(f"--replay: {exc}") from None
    remap = {_frame_id(database, old, "--replay-map"): _frame_id(database, new, "--replay-map")
             for old, new in options.remap}
    only = {_frame_id(database, text, "--replay-only") for text in options.only}
    drop = {_frame_id(database, text, "--replay-drop") for text in options.drop}
    counts = ReplayCounts()
    frames = []
    first = None
    log = LogFile(path)
    for msg in log:
        if msg.is_error_frame or msg.is_remote_frame:
            continue
        counts.recorded += 1
        try:
            check_frame(msg)
        except ValueError:
            counts.unsendable += 1   # no controller sends it (an ID out of range, too many bytes)
            continue
        if counts.recorded > REPLAY_FRAMES_LIMIT:
            raise ConfigError(f"--replay {path}: more than {REPLAY_FRAMES_LIMIT} frames")
        first = msg.timestamp if first is None else first
        frame_id = msg.arbitration_id
        if (only and frame_id not in only) or frame_id in drop:
            counts.filtered += 1
            continue
        if frame_id in remap:
            frame_id = remap[frame_id]
            counts.remapped += 1
        if (frame_id, msg.is_extended_id) in own:
            counts.own += 1
            continue
        frames.append((max(0.0, msg.timestamp - first), frame_id, msg.is_extended_id, bytes(msg.data), msg.is_fd))
    if log.damage() is not None:
        raise ConfigError(f"--replay {path}: {log.damage()}")
    frames.sort(key=lambda f: f[0])
    if not frames:
        raise ConfigError(f"--replay {path}: no frame left to replay ({counts.recorded} recorded, "
                          f"{counts.filtered} filtered out, {counts.own} the run's own)")
    ids = {(f[1], f[2]) for f in frames}
    encoders = {key: encoder for key in ids if (encoder := _encoder(database, Path(dbc), key)) is not None}
    return ReplayNode(frames, encoders, counts, str(path))


def _encoder(database: Database, dbc: Path, key: tuple[int, bool]) -> tuple[Message, PlainEncoder | E2EEncoder] | None:
    """The message of ``key`` and an encoder renewing its counter and CRC; None when there is nothing to renew."""
    message = next((m for m in database.messages if (m.frame_id, m.is_extended_frame) == key), None)
    if message is None:
        return None
    if e2e_data_id(database, message) is not None:
        try:
            return message, E2EEncoder(build_protected(database, message, dbc.name))
        except DbcError as exc:
            raise ConfigError(f"--replay: {exc}") from None
    counter = find_signal(database, message, "MessageCounter", COUNTER_PATTERN)
    return (message, PlainEncoder(message, counter)) if counter is not None else None


def _frame_id(database: Database, text: str, option: str) -> int:
    """The frame ID ``text`` names: a number (``0x`` hex or decimal) or a message of the DBC."""
    try:
        return int(text, 0)
    except ValueError:
        pass
    try:
        return database.get_message_by_name(text).frame_id
    except KeyError:
        raise ConfigError(f"{option} {text}: neither a frame ID nor a message of the DBC") from None
