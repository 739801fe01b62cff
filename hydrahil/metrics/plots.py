"""PNG figures of a run: the detailed valve-cylinder figure, or the tracking figure of any drive."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

from hydrahil.metrics.trace_plot import (
    PlottedController,
    PlottedPlant,
    finish_figure,
    plot_tracking,
    reference_offset_s,
    run_title,
    save_figure,
)
from hydrahil.plants.valve_cylinder import ValveCylinderPlant
from hydrahil.trace import reference_name

if TYPE_CHECKING:
    from matplotlib.figure import Figure

MM_PER_M = 1e3
BAR_PER_PA = 1e-5
#: State layout the detailed valve plot (:func:`plot_run`) is drawn for.
VALVE_STATES = ("x", "v", "p1", "p2", "xv")


class PlantModel(Protocol):
    """A plant node's model: the names of its states."""

    @property
    def state_names(self) -> Sequence[str]: ...


class PlottedPlantNode(PlottedPlant, Protocol):
    """What :func:`plot_any_run` reads of a plant node: :class:`PlottedPlant` and its model."""

    @property
    def plant(self) -> PlantModel: ...


class PlottedControllerNode(PlottedController, Protocol):
    """What :func:`run_figure` reads of a controller node: :class:`PlottedController` and
    the signals it records, one per axis (the position first)."""

    def trace_signals(self) -> tuple[str, ...]: ...


def plot_any_run(plant_node: PlottedPlantNode, controller_node: PlottedControllerNode, path: Path) -> Path:
    """The valve plot (:func:`plot_run`) for the valve layout, else the tracking plot of any drive."""
    if tuple(plant_node.plant.state_names) == VALVE_STATES:
        return plot_run(plant_node, controller_node, path)
    return plot_tracking(plant_node, controller_node, path)


def plot_run(plant_node: PlottedPlantNode, controller_node: PlottedControllerNode, path: Path) -> Path:
    """PNG of :func:`run_figure`."""
    return save_figure(run_figure(plant_node, controller_node), path)


def run_figure(plant_node: PlottedPlantNode, controller_node: PlottedControllerNode) -> Figure:
    """Position and reference, chamber pressures, spool command and position over time.

    Raises
    ------
    TypeError
        The plant is not a :class:`~hydrahil.plants.valve_cylinder.ValveCylinderPlant`
        (whose rated spool opening scales the spool axis).
    """
    model = plant_node.plant
    if not isinstance(model, ValveCylinderPlant):
        raise TypeError(f"the valve plot needs a valve-cylinder plant, not {type(model).__name__}")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plant, ctrl = plant_node.trace, controller_node.trace
    t = plant.time
    position = controller_node.trace_signals()[0]
    rated_pct = 100.0 / model.params.xv_max
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(9, 8))
    axes[0].plot(t, plant["x"] * MM_PER_M, label="x, piston position (plant, true)")
    if len(ctrl):
        t_ctrl = ctrl.time + reference_offset_s(plant_node, controller_node)
        axes[0].plot(t_ctrl, ctrl[reference_name(position)] * MM_PER_M, "--", label=f"reference of {position}")
    axes[0].set_ylabel("piston position [mm]")
    axes[1].plot(t, plant["p1"] * BAR_PER_PA, label="p1, chamber A")
    axes[1].plot(t, plant["p2"] * BAR_PER_PA, label="p2, chamber B")
    axes[1].set_ylabel("chamber pressure [bar]")
    axes[2].plot(t, plant["xv_cmd"] * rated_pct, label="xv_cmd, spool command held by the plant")
    axes[2].plot(t, plant["xv"] * rated_pct, ":", label="xv, spool position")
    axes[2].set_ylabel("spool [% of rated opening]")
    axes[2].set_xlabel("time since plant start [s]")
    finish_figure(fig, run_title(controller_node))
    return fig
