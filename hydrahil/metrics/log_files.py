"""Recording files: the format told by the content, frames read up to the first damage.

python-can picks its log reader by the file's suffix and raises on the first record it
cannot parse. :class:`LogFile` lets the content decide (a candump ``.log`` named
``.asc`` still reads; candump's default output reads too) and, on a file cut short (a
logger killed mid-write) or damaged, yields every frame before the damage and keeps a
:class:`Problem` saying where it is and what was wrong.
"""
from __future__ import annotations

import gc
import gzip
import logging
import re
import sqlite3
import struct
import sys
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
from can.io.asc import ASC_MESSAGE_REGEX
from can.io.blf import BLFParseError

from hydrahil.errors import ConfigError
from hydrahil.metrics.candump_text import CANDUMP_PATTERNS, CandumpTextReader

#: What each format is called in messages; the keys are python-can's suffixes without the dot.
FORMAT_NAMES = {"log": "candump -l", "asc": "Vector ASC", "blf": "Vector BLF", "csv": "python-can CSV",
                "trc": "PEAK TRC", "db": "python-can SQLite", "mf4": "ASAM MF4", "candump": "candump output"}
_TEXT_FORMATS = {"log", "asc", "csv", "trc", "candump"}
_BINARY_FORMATS = {"blf"}   # .db and .mf4: python-can opens the file itself
_HEAD_BYTES = 1 << 16

#: Signs of each text format on one of a file's first lines, checked in this order.
_TEXT_SIGNS = (
    ("csv", re.compile(r"timestamp,arbitration_id,")),
    ("trc", re.compile(r";")),
    ("asc", re.compile(r"date\s|base\s+(hex|dec)\b|begin\s+triggerblock|(no\s+)?internal\s+events|//",
                       re.IGNORECASE)),
    ("asc", ASC_MESSAGE_REGEX),
    ("log", re.compile(r"\(\s*[\d.]+\)\s+\S+\s+[0-9A-Fa-f]{1,8}#")),
    *(("candump", pattern) for pattern in CANDUMP_PATTERNS),
)
_MAGIC = ((b"LOGG", "blf"), (b"SQLite format 3\x00", "db"), (b"MDF     ", "mf4"))

def _mdf_errors() -> tuple[type[Exception], ...]:
    """asammdf's own error, which python-can's MF4 reader lets through (none without asammdf)."""
    try:
        from asammdf.blocks.utils import MdfException
    except ImportError:
        return ()
    return (MdfException,)


#: What a python-can reader raises on content it cannot parse.
_UNREADABLE: tuple[type[Exception], ...] = (
    ValueError, IndexError, KeyError, TypeError, EOFError, OSError, struct.error, zlib.error, sqlite3.Error,
    BLFParseError, NotImplementedError, *_mdf_errors())


def _readers() -> dict:
    readers = {suffix.lstrip("."): reader for suffix, reader in can.io.MESSAGE_READERS.items()}
    readers["candump"] = CandumpTextReader
    return readers


def _is_binary(head: bytes) -> bool:
    return any(b < 9 or 13 < b < 27 or 27 < b < 32 for b in head[:1024])


def format_by_content(head: bytes) -> str | None:
    """The format key of a recording that starts with ``head``; None when unrecognised."""
    for magic, key in _MAGIC:
        if head.startswith(magic):
            return key
    if _is_binary(head):
        return None
    lines = [line.strip() for line in head.decode("utf-8", errors="replace").splitlines() if line.strip()]
    for line in lines[:20]:
        for key, sign in _TEXT_SIGNS:
            if sign.match(line):
                return key
    return None


def describe(head: bytes) -> str:
    """What the start of a file looks like, for a message."""
    if not head:
        return "the file is empty"
    if _is_binary(head):
        return f"binary data starting {head[:8].hex(' ')}"
    lines = [line.strip() for line in head.decode("utf-8", errors="replace").splitlines() if line.strip()]
    return f"text starting {lines[0][:60]!r}" if lines else "blank text"


def _incomplete(msg: can.Message) -> str | None:
    """Why a parsed frame cannot be whole (fewer data bytes than its DLC); None if it can."""
    if msg.is_remote_frame or msg.is_error_frame:
        return None
    wanted = msg.dlc if msg.is_fd else min(msg.dlc, 8)
    if len(msg.data) < wanted:
        return f"frame 0x{msg.arbitration_id:X} has {len(msg.data)} data bytes, its DLC says {msg.dlc}; skipped"
    return None


@dataclass(frozen=True)
class Problem:
    """One place where a recording is damaged: ``position`` ("line 12", "byte 4096") and what."""

    position: str
    text: str


class _Source:
    """Where a reader is in a file, and how the file ended."""

    #: the text of a last line without line end (text files)
    unfinished: str | None = None
    #: a read cut short by the end of the file (binary files)
    cut: Problem | None = None
    @property
    def whole(self) -> bool:
        """Whether a whole line or record was read (else the file is no more than a fragment)."""
        return True

    def position(self) -> str:
        raise NotImplementedError

    def close(self) -> None:
        pass


class _Lines(_Source):
    """The text lines of a binary stream, counted; notes a last line without line end."""

    def __init__(self, stream):
        self._stream = stream
        self.number = 0
        self.broken = False

    def __iter__(self):
        return self

    def __next__(self) -> str:
        try:
            raw = self._stream.readline()
        except EOFError:  # a compressed file cut short: the damage is on the next line
            self.number += 1
            self.broken = True
            raise
        if not raw:
            raise StopIteration
        self.number += 1
        line = raw.decode("utf-8", errors="replace")
        if not raw.endswith(b"\n"):
            self.unfinished = line
        return line

    def readline(self) -> str:
        return next(self, "")

    @property
    def whole(self) -> bool:
        return self.number > (self.unfinished is not None) + self.broken

    def position(self) -> str:
        return f"line {self.number}"

    def close(self) -> None:
        self._stream.close()


class _Bytes(_Source):
    """A binary stream that notes the first read cut short by the end of the file.

    A read that comes back empty is a clean end of the file, unless more is read after
    it: then the file ended where a record should have been.
    """

    def __init__(self, stream):
        self._stream = stream
        self.offset = 0
        self.record_start = 0
        self._empty_read: int | None = None

    @property
    def whole(self) -> bool:
        return self.cut is None or self.cut.position != "byte 0"

    def read(self, size: int = -1) -> bytes:
        if self.cut is None and self._empty_read is not None:
            self.cut = Problem(f"byte {self.offset}", f"the file ends before a {self._empty_read}-byte record "
                                                      "(cut short?)")
        self.record_start = self.offset
        data = self._stream.read(size)
        self.offset += len(data)
        if self.cut is None and size is not None and len(data) < size:
            if data:
                self.cut = Problem(f"byte {self.record_start}", f"the file ends {len(data)} bytes into a "
                                                                f"{size}-byte record (cut short?)")
            else:
                self._empty_read = size
        return data

    def position(self) -> str:
        return f"byte {self.record_start}"

    def close(self) -> None:
        self._stream.close()


class _FrameCount(_Source):
    """Position of a reader that opens the file itself (sqlite): frames read so far."""

    def __init__(self):
        self.frames = 0

    def position(self) -> str:
        return f"after frame {self.frames}"


class _PythonCanWarnings(logging.Handler):
    """python-can's logged warnings (skipped lines, unknown objects) as problems at their position."""

    def __init__(self, source: _Source, problems: list[Problem]):
        super().__init__(logging.WARNING)
        self.source, self.problems = source, problems
        self.logger = logging.getLogger("can.io")

    def emit(self, record):
        if self.source.unfinished is None:  # else reported as the unfinished last line
            self.problems.append(Problem(self.source.position(), record.getMessage()))

    def __enter__(self):
        self.logger.addHandler(self)
        self._propagate, self.logger.propagate = self.logger.propagate, False
        return self

    def __exit__(self, *exc):
        self.logger.removeHandler(self)
        self.logger.propagate = self._propagate


@contextmanager
def _quiet_clean_up() -> Iterator[None]:
    """Errors in the clean-up of a reader's half-made objects are not reported a second time (asammdf's
    MDF4 fails in ``__del__`` after refusing a damaged file, whose problem is already noted)."""
    previous = sys.unraisablehook

    def hook(unraisable):
        if not str(getattr(unraisable.object, "__module__", "")).startswith("asammdf"):
            previous(unraisable)

    sys.unraisablehook = hook
    try:
        yield
    finally:
        sys.unraisablehook = previous


class LogFile:
    """A recording on disk, read by its content's format up to the first damage.

    Iterating yields the frames as :class:`can.Message`; afterwards :attr:`problems`
    lists where the file was damaged and :meth:`damage` sums them up in one line.
    Raises ConfigError when the file is missing, when its format cannot be told, or when
    content of no known format yields no frame under its suffix's reader.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.is_file():
            raise ConfigError(f"recording not found: {self.path}")
        with self.path.open("rb") as stream:
            raw = stream.read(_HEAD_BYTES)
        self.compressed = raw.startswith(b"\x1f\x8b")
        suffixes = [s.lower() for s in self.path.suffixes]
        if self.compressed:
            try:
                self.head = zlib.decompressobj(wbits=31).decompress(raw, _HEAD_BYTES)
            except zlib.error:
                self.head = b""
            suffixes = suffixes[:-1] if suffixes[-1:] == [".gz"] else suffixes
        else:
            self.head = raw
        readers = _readers()
        suffix = suffixes[-1].lstrip(".") if suffixes else ""
        content_format = format_by_content(self.head)
        self.by_content = content_format is not None
        chosen = content_format or (suffix if suffix in readers else None)
        if chosen is None:
            known = ", ".join(f".{key}" for key in sorted(readers) if key != "candump")
            raise ConfigError(f"{self.path}: cannot tell the format of this recording: its content looks like "
                              f"{describe(self.head)}; hydrahil reads {known} and candump's default output")
        self.format: str = chosen
        self._reader = readers[chosen]
        self.problems: list[Problem] = []
        self.frames = 0
        self._last_line_kept = False

    @property
    def name(self) -> str:
        """The format's name, e.g. ``Vector ASC``."""
        return FORMAT_NAMES.get(self.format, f".{self.format}")

    def _open(self) -> tuple[_Source, object]:
        if self.format not in _TEXT_FORMATS | _BINARY_FORMATS:
            return _FrameCount(), str(self.path)  # python-can opens it itself
        stream = gzip.open(self.path, "rb") if self.compressed else self.path.open("rb")
        source = _Lines(stream) if self.format in _TEXT_FORMATS else _Bytes(stream)
        return source, source

    def _not_this_format(self) -> ConfigError:
        return ConfigError(f"{self.path}: not readable as {self.name}: its content looks like {describe(self.head)}")

    def __iter__(self) -> Iterator[can.Message]:
        self.problems, self.frames, self._last_line_kept = [], 0, False
        source, file = self._open()
        try:
            with _PythonCanWarnings(source, self.problems), _quiet_clean_up():
                yield from self._frames(source, file)
        finally:
            source.close()
        if not self.by_content and self.frames == 0 and source.whole:
            raise self._not_this_format()
        if source.unfinished is not None:
            self.problems.append(Problem(source.position(), "the last line has no line end (file cut short?); " +
                                         ("its frame is whole and was kept" if self._last_line_kept else "not read")))
        if source.cut is not None:
            self.problems.append(source.cut)

    def _trusted(self, msg: can.Message, source: _Source) -> bool:
        """Whether ``msg`` is whole; a frame short of its DLC is noted as a problem."""
        problem = _incomplete(msg)
        if source.unfinished is None:
            if problem is not None:
                self.problems.append(Problem(source.position(), problem))
            return problem is None
        # from the last line, cut somewhere: whole if it is complete up to its data
        # (candump -l data has no length to check it against: only python-can's direction flag follows it)
        if problem is not None or (self.format == "log" and not source.unfinished.rstrip().endswith((" R", " T"))):
            return False
        self._last_line_kept = True
        return True

    def _frames(self, source: _Source, file: Any) -> Iterator[can.Message]:
        refused = None   # raised once the reader's half-made objects are gone with the exception
        try:
            for msg in self._reader(file):
                if not self._trusted(msg, source):
                    continue
                self.frames += 1
                if isinstance(source, _FrameCount):
                    source.frames = self.frames
                yield msg
        except _UNREADABLE as exc:
            if source.unfinished is not None or source.cut is not None:
                return  # the file ends mid-record: reported after the loop
            if isinstance(exc, EOFError):
                self.problems.append(Problem(source.position(), "the compressed data ends early (file cut short?)"))
                return
            if not self.by_content and self.frames == 0:
                raise self._not_this_format() from None
            if isinstance(exc, NotImplementedError) and self.frames == 0:  # e.g. MF4 without asammdf
                raise ConfigError(f"{self.path}: cannot read {self.name}: {exc}") from None
            if self.format == "mf4" and self.frames == 0:   # an .mf4 is written whole, when its run ends
                reason = "not a whole MDF file" if "mmap" in str(exc) else str(exc)   # not asammdf's buffer
                refused = ConfigError(f"{self.path}: cannot read {self.name}: {reason} (cut short, or its run "
                                      "killed before it ended?)")
            else:
                self.problems.append(Problem(source.position(), f"cannot read it as {self.name}: {exc}"))
        if refused is not None:
            gc.collect()   # the half-made reader's clean-up, while _quiet_clean_up holds its error
            raise refused

    def damage(self) -> str | None:
        """One line: the file, where the first damage is and what; None for an undamaged file."""
        if not self.problems:
            return None
        first = self.problems[0]
        more = f"; {len(self.problems) - 1} more problem(s) after it" if len(self.problems) > 1 else ""
        return f"{self.path}: {first.position}: {first.text}{more}; {self.frames} frames read"
