"""Figures whose axes fit what they show: the whole run beside a zoom on its transient, study
panels whose titles neither overlap nor leave the figure."""
import matplotlib.pyplot as plt
import numpy as np
import pytest

from hydrahil.bus.link import CanLink
from hydrahil.metrics.plots import run_figure
from hydrahil.metrics.trace_plot import START_UP_SHARE, transient_window
from hydrahil.nodes.factory import build_controller_node, build_plant_node
from hydrahil.runtime.lockstep import drive_nodes


def test_the_window_of_a_first_order_step_ends_once_it_settled():
    t = np.linspace(0.0, 10.0, 10_001)
    tau = 0.05   # [s]: inside 2 % of the step from tau * ln(50) = 0.196 s
    begin, end = transient_window(t, np.exp(-t / tau))
    assert begin == 0.0 and 0.196 < end < 0.3


def test_an_error_that_never_settles_zooms_on_the_start_up():
    t = np.linspace(0.0, 10.0, 10_001)
    assert transient_window(t, np.sin(2 * np.pi * t)) == (0.0, START_UP_SHARE * 10.0)
    assert transient_window(t, np.zeros_like(t)) == (0.0, START_UP_SHARE * 10.0)


def test_the_valve_figure_zooms_on_the_step_beside_the_whole_run():
    plant, controller = build_plant_node(), build_controller_node()
    drive_nodes({"plant": plant, "controller": controller}, CanLink(1_000_000, seed=0), 3.0)
    fig = run_figure(plant, controller)
    try:
        whole, zoomed = fig.axes[:3], fig.axes[3:]
        assert len(zoomed) == 3
        assert whole[0].get_xlim()[1] >= 3.0 - 1e-3            # the whole run
        low, high = zoomed[0].get_xlim()
        assert high - low < 0.3 < 3.0 / 2                      # the step's 0.2 s, not 3 s
        t = controller.trace.time
        x = controller.trace["PistonPosition"]
        settled = t[np.flatnonzero(np.abs(x - 0.1) > 0.002)[-1]]  # last time outside 2 % of the step
        assert low == plant.trace.time[0] and settled < high   # from the plant's start to past the settling
        y_low, y_high = zoomed[0].get_ylim()
        assert y_low <= 0.0 and 100.0 <= y_high < 110.0        # the step fills the zoomed panel [mm]
    finally:
        plt.close(fig)


def overlaps(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


@pytest.mark.parametrize("matrices, resolutions", [(["valve_cylinder.dbc", "valve_cylinder_j1939.dbc"], [1.0]),
                                                   (["valve_cylinder.dbc"], [1.0, 10.0, 100.0])])
def test_study_panel_titles_neither_overlap_nor_leave_the_figure(matrices, resolutions, tmp_path):
    from hydrahil import study

    results = [study.StudyResult(study.StudyPoint(bitrate, cycle, res, dbc=matrix), 1e-5, 1e-5, ratio,
                                 1.0, 0.2, 0.1, ratio < 5, "")
               for matrix in matrices for res in resolutions for bitrate in study.BITRATES
               for cycle, ratio in zip(study.CYCLES_MS, (1.01, 1.1, 1.5, 3.0, 9.0), strict=True)]
    fig = study.study_figure(results)
    try:
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        figure_box = fig.bbox
        texts = [ax.title for ax in fig.axes if ax.get_title()] + ([fig._suptitle] if fig._suptitle else [])
        assert len([ax for ax in fig.axes if ax.get_title()]) == len(matrices) * len(resolutions)
        boxes = [text.get_window_extent(renderer) for text in texts]
        for box in boxes:
            assert figure_box.x0 <= box.x0 and box.x1 <= figure_box.x1 and box.y1 <= figure_box.y1, box
        for i, a in enumerate(boxes):
            for b in boxes[i + 1:]:
                assert not overlaps(a, b), (a, b)
        for ax in fig.axes:
            if ax.get_title():   # a title stays inside its own panel's width
                panel = ax.get_window_extent(renderer)
                title = ax.title.get_window_extent(renderer)
                assert panel.x0 - 1 <= title.x0 and title.x1 <= panel.x1 + 1, (panel, title)
    finally:
        plt.close(fig)
    study.plot_study(results, tmp_path / "study.png")
