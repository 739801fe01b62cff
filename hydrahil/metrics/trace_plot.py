"""PNG of any drive's run: tracked axes against their references, and the held inputs.

Every axis is labelled with the signal's name and unit, read from the labelled traces
(:mod:`hydrahil.trace`).
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Protocol

from hydrahil.metrics.report import Named
from hydrahil.trace import LabelledTrace, reference_name

if TYPE_CHECKING:
    from matplotlib.figure import Figure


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


def plot_tracking(plant_node: PlottedPlant, controller_node: PlottedController, path: Path) -> Path:
    """PNG of :func:`tracking_figure`."""
    return save_figure(tracking_figure(plant_node, controller_node), path)


def tracking_figure(plant_node: PlottedPlant, controller_node: PlottedController) -> Figure:
    """Each tracked axis (true at the plant, received at the controller, reference) and the held inputs."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ctrl, plant = controller_node.trace, plant_node.trace
    names = ctrl.tracked()
    t_ctrl = ctrl.time + reference_offset_s(plant_node, controller_node)
    fig, axes = plt.subplots(len(names) + 1, 1, sharex=True, figsize=(9, 3 + 2.5 * len(names)))
    for ax, name in zip(axes[:-1], names, strict=True):
        if name in plant:
            ax.plot(plant.time, plant[name], label=f"{name} (plant, true)")
        ax.plot(t_ctrl, ctrl[name], ":", label=f"{name} (received)")
        ax.plot(t_ctrl, ctrl[reference_name(name)], "--", label="reference")
        ax.set_ylabel(ctrl.label(name))
    inputs = plant.names("input")
    for name in inputs:
        axes[-1].plot(plant.time, plant[name], label=f"{plant.label(name)} held by the plant")
    units = {plant.unit(name) for name in inputs}
    axes[-1].set_ylabel(f"held input [{units.pop()}]" if len(units) == 1 else "held input")
    axes[-1].set_xlabel("time since plant start [s]")
    finish_figure(fig, run_title(controller_node))
    return fig


def run_title(controller_node: PlottedController) -> str:
    """``drive / law over CAN``: the controller's (a CANopen device's plant engine has no drive)."""
    return f"{controller_node.drive.name} / {controller_node.law.name} over CAN"


def finish_figure(fig: Figure, title: str) -> None:
    """Grid and legend on every axis, the title, a tight layout."""
    for ax in fig.axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()


def save_figure(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as a PNG to ``path`` and release it."""
    import matplotlib.pyplot as plt

    try:
        fig.savefig(path, dpi=100)
    finally:
        plt.close(fig)
    return path
