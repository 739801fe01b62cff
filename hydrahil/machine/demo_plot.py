"""The figure of a machine run: the digging-cycle figure of the emulated plant
(:func:`~hydrahil.plants.machine.plot.cycle_figure`) with the bus load over it."""
from __future__ import annotations

from pathlib import Path

from hydrahil.machine.demo import MachineDemo
from hydrahil.metrics.trace_plot import save_figure
from hydrahil.plants.machine.plot import cycle_figure


def plot_machine_run(demo: MachineDemo, path: Path, title: str) -> Path:
    """Write positions, section flows, pump pressure and flow, and the bus load [% per 100 ms] of
    ``demo`` (a finished run) as a PNG to ``path``."""

    fig = cycle_figure(demo.schedule.machine_run(), demo.emulator.plant.params.values, title)
    load_t, load = demo.record.load()
    flow_axis = fig.axes[3]
    bus_axis = flow_axis.twinx()
    bus_axis.step(load_t, load * 100.0, where="post", color="tab:red", linewidth=0.8, label="bus load")
    bus_axis.set_ylabel("bus load [%] (250 kbit/s, 100 ms windows)")
    bus_axis.set_ylim(0.0, 100.0)
    bus_axis.legend(loc="upper left", fontsize=8)
    return save_figure(fig, path)
