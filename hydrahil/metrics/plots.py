"""PNG figures of a run: the detailed valve-cylinder figure, or the tracking figure of any drive."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

from hydrahil.metrics.trace_plot import (
    Curve,
    PlottedController,
    PlottedPlant,
    controller_window,
    plot_tracking,
    reference_offset_s,
    run_panels,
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
    """Position and reference, chamber pressures, spool command and position over time, whole run
    and transient (:func:`~hydrahil.metrics.trace_plot.run_panels`).

    Raises
    ------
    TypeError
        The plant is not a :class:`~hydrahil.plants.valve_cylinder.ValveCylinderPlant`
        (whose rated spool opening scales the spool axis).
    """
    model = plant_node.plant
    if not isinstance(model, ValveCylinderPlant):
        raise TypeError(f"the valve plot needs a valve-cylinder plant, not {type(model).__name__}")
    plant, ctrl = plant_node.trace, controller_node.trace
    t = plant.time
    position = controller_node.trace_signals()[0]
    rated_pct = 100.0 / model.params.xv_max
    reference = []
    if len(ctrl):
        t_ctrl = ctrl.time + reference_offset_s(plant_node, controller_node)
        reference = [Curve(t_ctrl, ctrl[reference_name(position)] * MM_PER_M, "--", f"reference of {position}")]
    rows = [[Curve(t, plant["x"] * MM_PER_M, "-", "x, piston position (plant, true)"), *reference],
            [Curve(t, plant["p1"] * BAR_PER_PA, "-", "p1, chamber A"),
             Curve(t, plant["p2"] * BAR_PER_PA, "-", "p2, chamber B")],
            [Curve(t, plant["xv_cmd"] * rated_pct, "-", "xv_cmd, spool command held by the plant"),
             Curve(t, plant["xv"] * rated_pct, ":", "xv, spool position")]]
    ylabels = ["piston position [mm]", "chamber pressure [bar]", "spool [% of rated opening]"]
    return run_panels(rows, ylabels, controller_window(plant_node, controller_node), run_title(controller_node))
