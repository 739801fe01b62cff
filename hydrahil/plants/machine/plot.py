"""Figure of a digging cycle: positions, section flows and the pump's pressure and flow.

``python -m hydrahil.plants.machine.plot [PNG]`` writes it (default ``machine-cycle.png``).
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hydrahil.errors import OutputError
from hydrahil.plants.machine import layout as L
from hydrahil.plants.machine.cycle import DIGGING_CYCLE
from hydrahil.plants.machine.linkage import joint_angles
from hydrahil.plants.machine.presets import excavator
from hydrahil.plants.machine.run import MachineRun, run_profile

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: Where the excavator starts the cycle [m]: boom half up, arm and bucket partly out.
START = {"boom": 0.5, "arm": 0.3, "bucket": 0.3}


def cycle_figure(run: MachineRun, values: np.ndarray, title: str) -> Figure:
    """Four panels over time: joint angles [deg] (the swing's too), section flows [l/min],
    pump pressure and LS pressure [bar] with saturation shaded, pump flow [l/min]."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(11, 11), sharex=True, layout="constrained")
    t = run.t
    linked = all(name in run.names for name in ("boom", "arm", "bucket"))
    if linked:
        angles = np.array([joint_angles(b, a, k, values) for b, a, k in
                           zip(run.position("boom"), run.position("arm"), run.position("bucket"), strict=True)])
        for j, name in enumerate(("boom", "arm", "bucket")):
            axes[0].plot(t, np.degrees(angles[:, j]), label=f"{name} angle")
    for name in run.names:
        if not linked or name not in ("boom", "arm", "bucket"):
            axes[0].plot(t, np.degrees(run.position(name)) if name == "swing" else run.position(name), label=name)
        axes[1].plot(t, run.supply_flow(name) * 6e4, label=name)
    axes[0].set_ylabel("angle [deg]" if linked else "position")
    axes[1].set_ylabel("section flow [l/min]")
    axes[2].plot(t, run.pump_pressure * 1e-5, label="pump pressure")
    axes[2].plot(t, run.flows[:, L.LS_PRESSURE] * 1e-5, "--", label="LS pressure (highest load)")
    axes[2].set_ylabel("pressure [bar]")
    axes[3].plot(t, run.flows[:, L.PUMP_FLOW] * 6e4, label="pump flow")
    axes[3].plot(t, sum(run.supply_flow(name) for name in run.names) * 6e4, ":", label="sum of section flows")
    axes[3].set_ylabel("flow [l/min]")
    axes[3].set_xlabel("time [s]")
    for ax in axes:
        ax.fill_between(t, 0, 1, where=run.saturated, transform=ax.get_xaxis_transform(), color="0.9",
                        label="pump at full flow")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(title)
    return fig


def plot_cycle(path: Path) -> Path:
    """Run the excavator preset through :data:`~hydrahil.plants.machine.cycle.DIGGING_CYCLE` and write
    :func:`cycle_figure` as a PNG to ``path``."""
    import matplotlib.pyplot as plt

    params = excavator()
    run = run_profile(params, DIGGING_CYCLE, START)
    fig = cycle_figure(run, params.values, f"excavator digging cycle: pump at full flow "
                       f"{run.saturated.mean() * 100:.0f} % of the time")
    try:
        fig.savefig(path, dpi=100)
    except OSError as exc:
        raise OutputError(f"cannot write the figure {path}: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """Write the figure to the path given (default ``machine-cycle.png``); one ``error:`` line when it cannot."""
    args = sys.argv[1:] if argv is None else argv
    try:
        path = plot_cycle(Path(args[0] if args else "machine-cycle.png"))
    except OutputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
