"""PNG of any drive's run: tracked axes against their references, and the held inputs.

Every axis is labelled with the signal's name and unit, read from the labelled traces
(:mod:`hydrahil.trace`). Each row is drawn twice: over the whole run on the left, and on
the right zoomed on the transient (:func:`transient_window`), so a step that settles in
0.3 s of a 10 s run reads as a response, not as a vertical line.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple, Protocol

import numpy as np

from hydrahil.errors import OutputError
from hydrahil.metrics.report import Named
from hydrahil.trace import LabelledTrace, reference_name

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: Band around zero, as a fraction of the largest tracking error, the transient ends in [-].
SETTLED_BAND = 0.02
#: Share of the run the error must then stay in the band for [-].
SETTLED_FOR = 0.1
#: Share of the run the zoom shows when the error never settles (the start-up) [-].
START_UP_SHARE = 0.1


class PlottedPlant(Protocol):
    """What the figures read of a plant node (or of a CANopen device's plant engine): its
    trace (time since its start) and its start [s]."""

    @property
    def trace(self) -> LabelledTrace: ...
    @property
    def t0(self) -> float: ...


class PlottedController(Protocol):
    """What the figures read of a controller node: its trace (time since the reference
    started), the reference's start on the node's clock [s] (None: not started), and the
    names of its drive and law."""

    @property
    def trace(self) -> LabelledTrace: ...
    @property
    def t_ref0(self) -> float | None: ...
    @property
    def drive(self) -> Named: ...
    @property
    def law(self) -> Named: ...


def reference_offset_s(plant_node: PlottedPlant, controller_node: PlottedController) -> float:
    """Plant-trace time at which the controller's reference started [s]."""
    return (controller_node.t_ref0 or plant_node.t0) - plant_node.t0


class Curve(NamedTuple):
    """One line of a panel: times [s], values, matplotlib format and legend label."""

    t: np.ndarray
    y: np.ndarray
    style: str
    label: str


def transient_window(t: np.ndarray, error: np.ndarray) -> tuple[float, float]:
    """Times [s] from the first tracking error above :data:`SETTLED_BAND` of the largest to the
    moment it stays inside that band for :data:`SETTLED_FOR` of the run, with a margin of a fifth
    of that span each side; the first :data:`START_UP_SHARE` of the run when it never settles so."""
    t, error = np.asarray(t, dtype=float), np.abs(np.asarray(error, dtype=float))
    run = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    start_up = (float(t[0]), float(t[0]) + START_UP_SHARE * run) if len(t) else (0.0, 1.0)
    finite = np.isfinite(error)
    if run <= 0 or not finite.any() or np.nanmax(error[finite]) <= 0:
        return start_up
    outside = error > SETTLED_BAND * np.max(error[finite])
    first = int(np.argmax(outside))
    hold = max(1, int(np.searchsorted(t, t[0] + SETTLED_FOR * run)))
    # indices (from ``first``) after which the error stays in the band for ``hold`` samples
    outside_in_hold = np.convolve(outside[first:].astype(int), np.ones(hold, dtype=int), mode="valid")
    inside_after = np.flatnonzero(outside_in_hold == 0)
    if inside_after.size == 0:
        return start_up
    begin, end = float(t[first]), float(t[first + inside_after[0]])
    margin = 0.2 * max(end - begin, 5 * run / max(len(t) - 1, 1))
    begin, end = max(float(t[0]), begin - margin), min(float(t[-1]), end + margin)
    return begin, end


def zoom(ax: Axes, curves: Sequence[Curve], window: tuple[float, float]) -> None:
    """Limit ``ax`` to ``window`` [s] and to the range the ``curves`` take inside it."""
    ax.set_xlim(*window)
    shown = [c.y[(c.t >= window[0]) & (c.t <= window[1])] for c in curves]
    values = np.concatenate([v[np.isfinite(v)] for v in shown]) if shown else np.array([])
    if values.size:
        low, high = float(values.min()), float(values.max())
        pad = 0.05 * (high - low) or 0.05 * max(abs(high), 1e-12)
        ax.set_ylim(low - pad, high + pad)


def run_panels(rows: Sequence[Sequence[Curve]], ylabels: Sequence[str], window: tuple[float, float],
               title: str, xlabel: str = "time since plant start [s]") -> Figure:
    """A figure of one row per entry of ``rows``: the whole run on the left (``window`` shaded, the
    legends), the same curves zoomed on ``window`` [s] on the right. The whole-run axes come first
    in ``figure.axes``, top to bottom, then the zoomed ones."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(13, 2.5 + 2.2 * len(rows)), layout="constrained")
    grid = fig.add_gridspec(len(rows), 2, width_ratios=(2, 1))
    whole: list[Axes] = []
    for i in range(len(rows)):
        whole.append(fig.add_subplot(grid[i, 0], sharex=whole[0] if whole else None))
    zoomed: list[Axes] = []
    for i in range(len(rows)):
        zoomed.append(fig.add_subplot(grid[i, 1], sharex=zoomed[0] if zoomed else None))
    for curves, ylabel, left, right in zip(rows, ylabels, whole, zoomed, strict=True):
        for ax in (left, right):
            for curve in curves:
                ax.plot(curve.t, curve.y, curve.style, label=curve.label)
            ax.grid(True, alpha=0.3)
        left.set_ylabel(ylabel)
        left.axvspan(*window, color="0.85", zorder=0)
        left.legend(loc="best", fontsize=8)
        zoom(right, curves, window)
    whole[0].set_title("whole run (zoomed span shaded)", fontsize=10)
    zoomed[0].set_title(f"transient, {window[0]:.3g}..{window[1]:.3g} s", fontsize=10)
    whole[-1].set_xlabel(xlabel)
    zoomed[-1].set_xlabel(xlabel)
    fig.suptitle(title)
    return fig


def controller_window(plant_node: PlottedPlant, controller_node: PlottedController) -> tuple[float, float]:
    """:func:`transient_window` of the controller's tracking errors (every tracked axis), on the
    plant trace's time [s]; the plant's start-up when the controller recorded nothing."""
    ctrl = controller_node.trace
    if not len(ctrl):
        return transient_window(plant_node.trace.time, np.zeros(len(plant_node.trace)))
    t = ctrl.time + reference_offset_s(plant_node, controller_node)
    windows = [transient_window(t, ctrl[reference_name(name)] - ctrl[name]) for name in ctrl.tracked()]
    begin, end = min(w[0] for w in windows), max(w[1] for w in windows)
    plant_start = float(plant_node.trace.time[0]) if len(plant_node.trace) else begin
    return (plant_start if begin <= t[0] else begin), end   # from the plant's start when the error was there at once


def plot_tracking(plant_node: PlottedPlant, controller_node: PlottedController, path: Path) -> Path:
    """PNG of :func:`tracking_figure`."""
    return save_figure(tracking_figure(plant_node, controller_node), path)


def tracking_figure(plant_node: PlottedPlant, controller_node: PlottedController) -> Figure:
    """Each tracked axis (true at the plant, received at the controller, reference) and the held
    inputs, whole run and transient (:func:`run_panels`)."""
    ctrl, plant = controller_node.trace, plant_node.trace
    names = ctrl.tracked()
    t_ctrl = ctrl.time + reference_offset_s(plant_node, controller_node)
    rows = []
    for name in names:
        true = [Curve(plant.time, plant[name], "-", f"{name} (plant, true)")] if name in plant else []
        rows.append([*true, Curve(t_ctrl, ctrl[name], ":", f"{name} (received)"),
                     Curve(t_ctrl, ctrl[reference_name(name)], "--", "reference")])
    inputs = plant.names("input")
    rows.append([Curve(plant.time, plant[name], "-", f"{plant.label(name)} held by the plant") for name in inputs])
    units = {plant.unit(name) for name in inputs}
    ylabels = [*(ctrl.label(name) for name in names), f"held input [{units.pop()}]" if len(units) == 1 else "held input"]
    return run_panels(rows, ylabels, controller_window(plant_node, controller_node), run_title(controller_node))


def run_title(controller_node: PlottedController) -> str:
    """``drive / law over CAN``: the controller's (a CANopen device's plant engine has no drive)."""
    return f"{controller_node.drive.name} / {controller_node.law.name} over CAN"


def save_figure(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as a PNG to ``path`` and release it (an :class:`~hydrahil.errors.OutputError`
    when the file cannot be written)."""
    import matplotlib.pyplot as plt

    try:
        fig.savefig(path, dpi=100)
    except OSError as exc:
        raise OutputError(f"cannot write the figure {path}: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)
    return path
