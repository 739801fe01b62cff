"""What a command is doing, on stderr: a running node's status line, a slow step's notice.

A thread of its own reads the node's counters a few times a second; the tick path
never writes. On a terminal the line is redrawn in place (``\\r``); when stderr is a
file or a pipe, a plain line is written when the state changes and every
:data:`LOG_EVERY_S` seconds, so a log reads as a short history, never as thousands of
updates. :func:`said_if_slow` names a step (a first compile) that keeps a command silent
for more than :data:`SILENCE_S` seconds.
"""
from __future__ import annotations

import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TextIO

#: Seconds between two updates of the line on a terminal.
REDRAW_S = 0.5
#: Seconds between two plain lines in a log (a state change writes one at once).
LOG_EVERY_S = 10.0


def _total(counts: object) -> int:
    """Sum of a counter dict another thread may be filling (0 while it grows a key)."""
    try:
        return sum(dict(counts).values()) if isinstance(counts, dict) else 0
    except RuntimeError:  # the dict changed size while it was copied
        return 0


#: States in which a node has not yet heard its peer: a native node's INIT, a CANopen master
#: configuring its devices, a CANopen device before the master's NMT start.
WAITING_STATES = ("init", "configuring", "initialising", "pre-operational")


def node_state(node: object, waiting_for: str) -> str:
    """What the node does, in words: ``waiting for <waiting_for>`` until it has heard its peer
    (:data:`WAITING_STATES`), else its state (or a CANopen device's NMT state) in lower case."""
    state = getattr(node, "state", None)
    if state is None:   # an IntEnum state may be 0: compared with None, never taken as false
        state = getattr(node, "nmt_state", "running")
    name = str(getattr(state, "name", state)).lower().replace("_", "-")
    return f"waiting for {waiting_for}" if name in WAITING_STATES else name


def status_text(role: str, node: object, waiting_for: str, elapsed_s: float) -> str:
    """One status line: role, elapsed time [s], state, then what the node counts of ticks, frames
    sent and accepted, and rejects."""
    inbox = getattr(node, "inbox", None)
    counts = getattr(node, "counts", {})   # a CANopen device keeps its counts in one dict
    figures = {"ticks": getattr(node, "ticks", None),
               "frames sent": getattr(node, "frames_sent", counts.get("frames_sent")),
               "accepted": _total(getattr(inbox, "passed", None)) if inbox is not None else None,
               "rejected": _total(getattr(inbox, "rejected", None)) if inbox is not None else None}
    shown = "  ".join(f"{name} {value}" for name, value in figures.items() if value is not None)
    return f"{role}: {elapsed_s:6.1f} s  {node_state(node, waiting_for)}  {shown}"


class StatusLine:
    """The status of ``node`` on ``stream`` while a ``with`` block runs it.

    Parameters
    ----------
    role : str
        How the line names the node (``plant``, ``controller``).
    node : object
        The running node; read (``state``, ``ticks``, ``frames_sent``, ``inbox``), never written.
    waiting_for : str
        What the node waits for before its peer answers (``commands``, ``sensors``).
    stream : text file, optional
        Where the lines go (default: stderr).
    enabled : bool
        False (``--quiet``): nothing is written.
    """

    def __init__(self, role: str, node: object, waiting_for: str, stream: TextIO | None = None,
                 enabled: bool = True) -> None:
        self.role, self.node, self.waiting_for = role, node, waiting_for
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.terminal = self.stream.isatty()
        self._done = threading.Event()
        self._thread: threading.Thread | None = None
        self._start = time.monotonic()

    def say(self, text: str) -> None:
        """One plain line (a start or a wait the node cannot show in its counters)."""
        if self.enabled:
            print(f"{self.role}: {text}", file=self.stream, flush=True)

    def __enter__(self) -> StatusLine:
        self._start = time.monotonic()
        if self.enabled:
            self._thread = threading.Thread(target=self._run, name=f"{self.role}-status", daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self._done.set()
        if self._thread is not None:
            self._thread.join()
            self._write(status_text(self.role, self.node, self.waiting_for, self._elapsed()) + "  (stopped)",
                        final=True)

    def _elapsed(self) -> float:
        return time.monotonic() - self._start

    def _run(self) -> None:
        last_state, last_line = None, -LOG_EVERY_S
        while not self._done.wait(REDRAW_S):
            state, elapsed = node_state(self.node, self.waiting_for), self._elapsed()
            if self.terminal or state != last_state or elapsed - last_line >= LOG_EVERY_S:
                self._write(status_text(self.role, self.node, self.waiting_for, elapsed))
                last_state, last_line = state, elapsed

    def _write(self, text: str, final: bool = False) -> None:
        if self.terminal:
            print(f"\r\x1b[K{text}", end="\n" if final else "", file=self.stream, flush=True)
        else:
            print(text, file=self.stream, flush=True)


#: A step that lasts longer than this [s] says what it does (a first compile, a wait).
SILENCE_S = 2.0


@contextmanager
def said_if_slow(doing: str, note: str = "", stream: TextIO | None = None,
                 after_s: float | None = None) -> Iterator[None]:
    """Write ``doing`` (and ``note`` in brackets) on ``stream`` (default: stderr) once the ``with``
    block has run ``after_s`` seconds (default :data:`SILENCE_S`), and how long it took when it
    ends; nothing when it is quick.

    For work whose length is known only by doing it: numba loads a cached kernel in well under a
    second but compiles one anew for tens of seconds.
    """
    out = stream or sys.stderr
    started = time.monotonic()
    said = threading.Event()

    def say() -> None:
        said.set()
        print(f"{doing} ({note})" if note else doing, file=out, flush=True)

    timer = threading.Timer(SILENCE_S if after_s is None else after_s, say)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
        timer.join()
        if said.is_set():
            print(f"{doing}: done in {time.monotonic() - started:.1f} s", file=out, flush=True)
