"""The terminal dashboard of a running bench, fed by its live stream (:mod:`~hydrahil.monitor.publisher`).

:class:`BenchView` keeps the newest sample of every node and the bus load their
``bits_sent`` counters give; :func:`render` draws it with ``rich`` (the ``monitor``
extra): nodes and their states, bus load, E2E verdicts, tick lateness histogram, the
last values of the bound signals, the faults active.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from hydrahil.monitor.publisher import band_names

if TYPE_CHECKING:
    from rich.console import Group

#: Keys of a node's sample that are counters or figures, not trace columns.
COUNTERS = ("t", "state", "ticks", "frames_sent", "bits_sent", "overruns", "accepted", "rejected",
            "rejected_by", "faults", "injected", "lateness_us", "lateness_bins")
#: Seconds of samples the bus load is averaged over.
LOAD_WINDOW_S = 1.0
#: Bars of the lateness histogram, from none to all of a node's ticks.
BARS = " ▁▂▃▄▅▆▇█"


@dataclass
class BenchView:
    """What the stream told so far.

    Parameters
    ----------
    bitrate : float
        Bit rate the bus load is given against [bit/s].
    """

    bitrate: float = 1e6
    nodes: dict[str, dict] = field(default_factory=dict)
    datagrams: int = 0
    ignored: int = 0
    dropped: int = 0
    _bits: dict[str, list[tuple[float, int]]] = field(default_factory=dict)

    def feed(self, data: bytes) -> None:
        """Take one datagram (a JSON object; anything else is counted as ignored)."""
        try:
            sample = json.loads(data)
            stamp = float(sample["timestamp"])
            names = [k for k, v in sample.items() if k not in ("timestamp", "stream") and isinstance(v, dict)]
        except (ValueError, KeyError, TypeError):
            self.ignored += 1
            return
        self.datagrams += 1
        self.dropped = max(self.dropped, int(sample.get("stream", {}).get("dropped", 0)))
        for name in names:
            values = sample[name]
            self.nodes[name] = values
            history = self._bits.setdefault(name, [])
            history.append((stamp, int(values.get("bits_sent", 0))))
            while len(history) > 2 and history[1][0] < stamp - LOAD_WINDOW_S:
                history.pop(0)

    def bus_load(self) -> float:
        """Share of the bus the nodes' frames took over the last :data:`LOAD_WINDOW_S` [0..1]."""
        rate = 0.0
        for history in self._bits.values():
            if len(history) >= 2 and history[-1][0] > history[0][0]:
                rate += (history[-1][1] - history[0][1]) / (history[-1][0] - history[0][0])
        return rate / self.bitrate

    def ordered(self) -> list[tuple[str, dict]]:
        """(node, newest sample) of every node: the drive's by name, then the rest bus's."""
        return sorted(self.nodes.items(), key=lambda item: (item[0].startswith("rest:"), item[0]))

    def signals(self) -> list[tuple[str, str, float | None]]:
        """(node, signal, newest value) of every trace column the nodes stream."""
        return [(node, name, value) for node, values in self.ordered()
                for name, value in values.items() if name not in COUNTERS]

    def active_faults(self) -> list[tuple[str, str, int]]:
        """(node, fault, value) of every fault flag set and every injected fault's window open now."""
        return [(node, name, value) for node, values in self.ordered()
                for flags in ("faults", "injected") for name, value in (values.get(flags) or {}).items() if value]


def bar(share: float) -> str:
    """A share [0..1] as one of :data:`BARS`, four wide."""
    return BARS[min(len(BARS) - 1, math.ceil(share * (len(BARS) - 1)))] * 4


def _number(value: object, digits: int = 6) -> str:
    return "-" if value is None else f"{value:.{digits}g}" if isinstance(value, float) else str(value)


def render(view: BenchView, source: str) -> Group:
    """The dashboard of ``view`` as one ``rich`` renderable; ``source`` names the stream's address."""
    from rich.console import Group
    from rich.table import Table
    from rich.text import Text

    def row(table: Table, *cells: str) -> None:   # names and values as text, never as rich markup
        table.add_row(*(Text(cell) for cell in cells))

    head = Text(f"hydrahil monitor  {source}  datagrams {view.datagrams}  dropped {view.dropped}"
                f"  bus load {100 * view.bus_load():.1f} % of {view.bitrate / 1e3:g} kbit/s", style="bold")
    nodes = Table(title="nodes", title_justify="left", expand=False)
    for column in ("node", "state", "t [s]", "ticks", "frames", "overruns", "lateness p50 [us]", "p99 [us]"):
        nodes.add_column(Text(column), justify="left" if column in ("node", "state") else "right")
    for name, values in view.ordered():
        lateness = values.get("lateness_us", {})
        row(nodes, name, str(values.get("state", "")), f"{values.get('t', 0.0):.1f}", str(values.get("ticks", "")),
                      str(values.get("frames_sent", "")), str(values.get("overruns", "")),
                      _number(lateness.get("p50"), 4), _number(lateness.get("p99"), 4))
    verdicts = Table(title="E2E verdicts", title_justify="left")
    for column in ("node", "accepted", "rejected", "by verdict"):
        verdicts.add_column(column, justify="left" if column in ("node", "by verdict") else "right")
    for name, values in view.ordered():
        if "accepted" in values:
            by = ", ".join(f"{k} {v}" for k, v in values.get("rejected_by", {}).items() if v) or "none"
            row(verdicts, name, str(values["accepted"]), str(values["rejected"]), by)
    histogram = Table(title="tick lateness (ticks per band, bar: share of the node's ticks)", title_justify="left")
    histogram.add_column("node")
    for band in band_names():
        histogram.add_column(band, justify="right")
    for name, values in view.ordered():
        bins = values.get("lateness_bins")
        if bins:
            counts = [int(bins.get(band, 0)) for band in band_names()]
            row(histogram, name, *(str(c) for c in counts))
            row(histogram, "", *(bar(c / (sum(counts) or 1)) for c in counts))
    signals = Table(title="signals (last values)", title_justify="left")
    for column in ("node", "signal", "value"):
        signals.add_column(column, justify="right" if column == "value" else "left")
    for node, name, value in view.signals():
        row(signals, node, name, _number(value))
    faults = view.active_faults()
    fault_text = Text("faults active: " + (", ".join(f"{node} {name}" for node, name, _ in faults) or "none"),
                      style="bold red" if faults else "")
    return Group(head, nodes, verdicts, histogram, signals, fault_text)
