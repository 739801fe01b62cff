"""Live stream of a running bench: every trace column and node counter, decimated, as UDP JSON.

A tap on each node's ``on_tick`` puts one tuple in a bounded queue when the node's next
sample is due (``1 / rate_hz`` after the last, on the node's clock); a full queue drops
the sample and counts it. The tick does nothing else: a sender thread reads the counters,
builds the JSON and sends it, one object per datagram, to every address. PlotJuggler's UDP
server (protocol JSON, "use field as timestamp if available") plots each datagram's numbers
by path (``/plant/PistonPosition``) against its ``timestamp`` [s, Unix time]; every
datagram ends with a newline, so a reader of plain JSON lines takes it as one line.

One datagram per node sample::

    {"timestamp": 1766650000.123, "plant": {"t": 1.02, "state": "running", "ticks": 1020,
     "frames_sent": 2041, "bits_sent": ..., "overruns": 0, "accepted": 1019, "rejected": 0,
     "rejected_by": {}, "faults": {"FaultCommandTimeout": 0, ...}, "injected": {"noise@0.5s": 1},
     "lateness_us": {"p50": ..., "p99": ..., "max": ..., "n": ...},
     "lateness_bins": {"<10us": ..., ...}, "PistonPosition": 0.05, ...},
     "stream": {"sent": 51, "dropped": 0}}
"""
from __future__ import annotations

import json
import math
import queue
import socket
import threading
import time
from array import array
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hydrahil.errors import ConfigError
from hydrahil.metrics.streaming import DurationHistogram
from hydrahil.runtime.status_line import _total, node_state  # the status line's sum of a live counter dict
from hydrahil.trace import values_of

#: Samples per second and node unless ``--stream-rate`` says otherwise [Hz].
DEFAULT_RATE_HZ = 50.0
#: Samples the queue holds before the tap drops them.
QUEUE_SIZE = 4096
#: Counters read on the tick with each sample (0 where a node has none).
COUNTED = ("ticks", "frames_sent", "bits_sent", "overruns")
#: Upper edges of the lateness bands the dashboard draws [us] (the last band is open).
LATENESS_BANDS_US = (10, 50, 100, 200, 500, 1000, 2000)


def parse_address(text: str, option: str = "--stream") -> tuple[str, int]:
    """``HOST:PORT`` of ``option`` as (IPv4 address, port); :class:`ConfigError` when it names none."""
    host, sep, port_text = text.rpartition(":")
    if not sep or not host or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise ConfigError(f"{option} {text!r}: expected HOST:PORT with a port 1..65535, e.g. 127.0.0.1:9870")
    try:
        found = socket.getaddrinfo(host.strip("[]"), int(port_text), socket.AF_INET, socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise ConfigError(f"{option} {text!r}: no such host ({exc})") from None
    return str(found[0][4][0]), int(port_text)


def band_names() -> tuple[str, ...]:
    """The names of the lateness bands, ``<10us`` ... ``>=2000us``."""
    return (*(f"<{edge}us" for edge in LATENESS_BANDS_US), f">={LATENESS_BANDS_US[-1]}us")


def lateness_bands(histogram: DurationHistogram) -> dict[str, int]:
    """Ticks per lateness band of :data:`LATENESS_BANDS_US`, from ``histogram``."""
    counts = np.frombuffer(histogram.counts, dtype=np.int64)
    edges = [round(us * 1e-6 / histogram.FINE_S) for us in LATENESS_BANDS_US]
    cumulative = [int(counts[:edge].sum()) for edge in edges]
    per_band = [b - a for a, b in zip([0, *cumulative], cumulative, strict=False)]
    return dict(zip(band_names(), [*per_band, histogram.n - cumulative[-1]], strict=True))


def _last_row(trace: object) -> tuple | None:
    """The newest row appended to a :class:`~hydrahil.trace.LabelledTrace` (its ``append`` is its row list's)."""
    rows = getattr(getattr(trace, "append", None), "__self__", None)
    return rows[-1] if rows else None


@dataclass
class NodeTap:
    """What the stream knows of one node: its name, the node, its trace's columns, its lateness."""

    name: str
    node: Any
    columns: tuple[str, ...] = ()
    lateness_source: object = None              # the run's lateness store, once the driver made it
    lateness: DurationHistogram = field(default_factory=DurationHistogram)
    lateness_taken: int = 0                     # samples of an array source already counted

    def take_lateness(self) -> DurationHistogram:
        """The node's tick lateness so far, counted (on the sender thread)."""
        source = self.lateness_source
        if isinstance(source, DurationHistogram):
            return source
        if isinstance(source, array):
            end = len(source)
            for value in source[self.lateness_taken:end]:
                self.lateness.append(value)
            self.lateness_taken = end
        return self.lateness


class LiveStream:
    """Samples of running nodes, sent as JSON datagrams off the tick thread.

    Parameters
    ----------
    addresses : iterable of (host, port)
        Where every datagram goes (UDP).
    rate_hz : float
        Samples per second and node [Hz], on the node's clock.
    queue_size : int
        Samples waiting for the sender before the tap drops them.

    Attributes
    ----------
    sent, dropped, send_errors : int
        Datagrams sent (to every address), samples the full queue dropped, failed sends.
    """

    def __init__(self, addresses: Iterable[tuple[str, int]], rate_hz: float = DEFAULT_RATE_HZ,
                 queue_size: int = QUEUE_SIZE) -> None:
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ConfigError(f"--stream-rate {rate_hz}: expected a rate above 0 Hz")
        self.addresses = list(addresses)
        self.interval_s = 1.0 / rate_hz
        self.queue: queue.Queue = queue.Queue(queue_size)
        self.taps: dict[str, NodeTap] = {}
        self.sent = self.dropped = self.send_errors = 0
        self._socket: socket.socket | None = None
        self._thread: threading.Thread | None = None
        # the nodes' clock is time.perf_counter on the wall clock: the sender maps it to Unix time
        self._unix_offset = time.time() - time.perf_counter()

    def attach(self, nodes: Mapping[str, Any]) -> None:
        """Tap every node of ``nodes`` (name -> node) before the run starts."""
        for name, node in nodes.items():
            self._tap(name, node)

    def _tap(self, name: str, node: Any) -> None:
        trace = getattr(node, "trace", None)
        tap = NodeTap(name, node, tuple(c.name for c in trace.columns) if trace is not None else ())
        self.taps[name] = tap
        make_store = getattr(node, "duration_store", None)
        if make_store is not None:
            def duration_store():   # the driver's store of tick lateness, read by the sender
                tap.lateness_source = make_store()
                return tap.lateness_source
            node.duration_store = duration_store
        row = self._row_maker(node, trace)
        on_tick, put, interval = node.on_tick, self.queue.put_nowait, self.interval_s
        due = [-math.inf]

        def tapped(now: float) -> None:
            on_tick(now)
            if now >= due[0]:   # the next sample on the grid, or a period on after a late one
                due[0] = due[0] + interval if now < due[0] + interval else now + interval
                try:
                    put((tap, now, row(), *(getattr(node, name, 0) for name in COUNTED)))
                except queue.Full:
                    self.dropped += 1
        node.on_tick = tapped
        for member_name, member in getattr(node, "members", {}).items():   # a rest-bus group's nodes
            self._tap(member_name, member)

    @staticmethod
    def _row_maker(node: Any, trace: Any) -> Callable[[], tuple | None]:
        """A function giving the node's newest trace row: the recorded one, or (a plant that keeps no
        trace) one built from its engine as :meth:`~hydrahil.nodes.plant_engine.PlantEngine.record` would."""
        engine = getattr(node, "engine", None)
        if trace is None:
            return lambda: None
        if engine is None or getattr(node, "record", True):
            return lambda: _last_row(trace)
        outputs = values_of(trace.names("output"))

        def built() -> tuple:
            return (math.nan, *engine.plant.state, *engine.held_commands(), *outputs(engine.plant.sensors()))
        return built

    def __enter__(self) -> LiveStream:
        self._socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._thread = threading.Thread(target=self._send_all, name="live-stream", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        if self._thread is not None:
            self.queue.put(None)
            self._thread.join()
        if self._socket is not None:
            self._socket.close()

    def _send_all(self) -> None:
        while True:
            sample = self.queue.get()
            if sample is None:
                return
            self._send(sample)

    def _send(self, sample: tuple) -> None:
        """One sample as a JSON line to every address."""
        try:
            data = (json.dumps(self.datagram(*sample), allow_nan=False, default=str) + "\n").encode()
        except (ValueError, TypeError):   # a value JSON cannot carry: this sample is lost, the stream goes on
            self.send_errors += 1
            return
        for address in self.addresses:
            try:
                assert self._socket is not None
                self._socket.sendto(data, address)
            except OSError:   # nobody listens (ICMP port unreachable), or a datagram too large
                self.send_errors += 1
        self.sent += 1

    def datagram(self, tap: NodeTap, now: float, row: tuple | None, ticks: int, frames_sent: int, bits_sent: int,
                 overruns: int) -> dict:
        """The JSON object of one sample (see the module's docstring)."""
        node = tap.node
        inbox = getattr(node, "inbox", None)
        values: dict[str, object] = {"t": now - getattr(node, "t0", 0.0), "state": node_state(node, "peer"),
                                     "ticks": ticks, "frames_sent": frames_sent, "bits_sent": bits_sent,
                                     "overruns": overruns}
        if inbox is not None:
            rejected = dict(getattr(inbox, "rejected", {}))
            values.update(accepted=_total(getattr(inbox, "passed", None)), rejected=_total(rejected),
                          rejected_by={str(getattr(k, "name", k)).lower(): v for k, v in rejected.items()})
        faults = getattr(node, "faults", None)
        if isinstance(faults, dict):
            values["faults"] = dict(faults)
        injected = {f"{effect.spec.kind}@{effect.spec.start_s:g}s": int(effect.active)
                    for stage in getattr(node, "stages", ()) for effect in getattr(stage, "effects", ())}
        if injected:   # the faults of --fault and --rest-bus-fault on this node: 1 while the window is open
            values["injected"] = injected
        lateness = tap.take_lateness()
        if lateness.n:
            values["lateness_us"] = lateness.percentiles_us((50, 99))
            values["lateness_bins"] = lateness_bands(lateness)
        if row is not None:
            values.update((name, _finite(v)) for name, v in zip(tap.columns, row, strict=False) if name != "t")
        return {"timestamp": now + self._unix_offset, tap.name: values,
                "stream": {"sent": self.sent, "dropped": self.dropped}}


def _finite(value: float) -> float | None:
    """A value JSON can carry: NaN and infinities (a signal not sensed yet) as null."""
    return value if math.isfinite(value) else None
