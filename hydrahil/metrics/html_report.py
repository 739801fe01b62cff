"""HTML reports of runs: a summary table, plots as embedded PNG, bus statistics, one file.

The page needs no network and no other file: styles are inline, every plot is a
``data:image/png;base64`` image. :func:`summary_table` is also what the pytest plugin
puts into a pytest-html report beside each HIL test.
"""
from __future__ import annotations

import base64
import html
import math
import numbers
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from hydrahil.errors import OutputError

#: The file :func:`write_report` writes into its folder.
REPORT_NAME = "index.html"

_STYLE = """
body { font-family: sans-serif; margin: 2em; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 1.5em; }
table { border-collapse: collapse; margin: 0.5em 0; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.6em; text-align: left; vertical-align: top; }
th { background: #eee; } td.number { text-align: right; font-variant-numeric: tabular-nums; }
img { max-width: 100%; border: 1px solid #ddd; }
.note { color: #666; font-size: 0.9em; }
"""


def _is_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def cell(value: Any) -> str:
    """One value as HTML: numbers to 6 significant digits, a dict as a nested table, NaN/None as ``-``."""
    if isinstance(value, Mapping):
        return summary_table(value)
    if value is None or (_is_number(value) and not math.isfinite(float(value))):
        return "-"
    if _is_number(value) and not isinstance(value, numbers.Integral):
        return f"{float(value):.6g}"
    if isinstance(value, (list, tuple)):
        return html.escape(", ".join(str(v) for v in value)) or "-"
    return html.escape(str(value))


def summary_table(summary: Mapping[str, Any], css_class: str = "summary") -> str:
    """``summary`` (figure name -> value) as a two-column table."""
    rows = "".join(f'<tr><th>{html.escape(str(key))}</th><td class="{"number" if _is_number(value) else ""}">'
                   f"{cell(value)}</td></tr>" for key, value in summary.items())
    return f'<table class="{css_class}">{rows}</table>'


def grid_table(header: Sequence[str], rows: Sequence[Sequence[Any]], css_class: str = "grid") -> str:
    """Rows of values under ``header`` as a table."""
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f'<td class="{"number" if _is_number(v) else ""}">{cell(v)}</td>' for v in row)
                   + "</tr>" for row in rows)
    return f'<table class="{css_class}"><tr>{head}</tr>{body}</table>'


def png_image(png: bytes, alt: str) -> str:
    """An ``<img>`` holding ``png`` itself (base64), with ``alt`` text."""
    data = base64.b64encode(png).decode("ascii")
    return f'<img src="data:image/png;base64,{data}" alt="{html.escape(alt)}">'


def figure_png(fig: Any) -> bytes:
    """A matplotlib figure as PNG bytes; the figure is released."""
    import io

    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    try:
        fig.savefig(buffer, format="png", dpi=100)
    finally:
        plt.close(fig)
    return buffer.getvalue()


def report_page(title: str, summary: Mapping[str, Any], plots: Mapping[str, bytes],
                bus: Mapping[str, str] | None = None) -> str:
    """The whole page: ``summary`` as a table, ``plots`` (caption -> PNG bytes) embedded, and
    ``bus`` (caption -> an HTML table, e.g. of :func:`grid_table`) under "Bus statistics"."""
    made = datetime.now(UTC).strftime("%Y-%m-%d %H:%M:%S UTC")
    parts = [f"<h1>{html.escape(title)}</h1>", f'<p class="note">written {made} by hydrahil</p>',
             '<h2 id="summary">Summary</h2>', summary_table(summary)]
    if plots:
        parts.append('<h2 id="plots">Plots</h2>')
        parts += [f"<figure>{png_image(png, caption)}<figcaption>{html.escape(caption)}</figcaption></figure>"
                  for caption, png in plots.items()]
    if bus:
        parts.append('<h2 id="bus">Bus statistics</h2>')
        for caption, table in bus.items():
            parts += [f"<h3>{html.escape(caption)}</h3>", table]
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>"
            + "\n".join(parts) + "</body></html>\n")


def write_report(folder: str | Path, title: str, summary: Mapping[str, Any], plots: Mapping[str, bytes],
                 bus: Mapping[str, str] | None = None) -> Path:
    """Write :func:`report_page` as ``folder/index.html`` (the folder made if missing); its path.

    An :class:`~hydrahil.errors.OutputError` when the folder or file cannot be written."""
    folder = Path(folder)
    path = folder / REPORT_NAME
    try:
        folder.mkdir(parents=True, exist_ok=True)
        path.write_text(report_page(title, summary, plots, bus), encoding="utf-8")
    except OSError as exc:
        raise OutputError(f"cannot write the report {path}: {exc.strerror or exc}") from None
    return path


def bus_statistics(codec: Any, bitrate: float, nodes: Mapping[str, Any], summary: Mapping[str, Any]) -> dict[str, str]:
    """The bus tables of a run: each cyclic message's worst-case share of ``bitrate`` [bit/s], what
    each node sent, and the summary's bus figures (load, drops, rejections, losses)."""
    from hydrahil.bus.busload import bus_load

    lines, total = bus_load(codec, bitrate)
    messages: list[tuple[Any, ...]] = [(line.name, f"0x{line.frame_id:X}", line.cycle_s * 1e3, line.bits, line.bits_per_second() / bitrate)
                for line in lines]
    messages.append(("all cyclic messages", "", None, None, total))
    sent = [(name, getattr(node, "frames_sent", None), getattr(node, "bits_sent", None),
             getattr(node, "send_errors", None)) for name, node in nodes.items()]
    words = ("bus", "frames_", "rejected", "lost_", "duplicate")
    figures = {key: value for key, value in summary.items() if key.startswith(words) and not isinstance(value, Mapping)}
    return {f"messages (worst-case stuffing, {bitrate / 1e3:g} kbit/s)":
            grid_table(["message", "ID", "cycle [ms]", "bits/frame", "load share"], messages),
            "frames sent per node": grid_table(["node", "frames", "bits (worst case)", "send errors"], sent),
            "bus figures of the run": summary_table(figures)}
