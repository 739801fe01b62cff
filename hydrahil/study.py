"""The price of the deployment path: lockstep runs over CAN against the ideal loop.

Each study point runs the same plant and law in lockstep over a modelled link at one
bit rate, controller cycle and sensor resolution (a matrix variant) of one CAN matrix
(the drive's own by default, or another that meets its contract, e.g. the J1939
matrix), and compares its
ITSE with the ideal sampled-data loop of the same law (scipy, no bus, no
quantisation, one cycle of delay). Points run in parallel through any
``concurrent.futures`` executor. The plant may be an FMU bound by a binding's ``[fmu]``
table (each worker instantiates its own from the file); its ideal loop is still the
valve-cylinder drive's own model.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hydrahil.bus.busload import bus_load
from hydrahil.executors import map_counted
from hydrahil.lockstep_run import AnyRun, run_lockstep
from hydrahil.run_spec import LinkSpec, RunSpec, watchdog_cycles
from hydrahil.trace import LabelledTrace, reference_name

if TYPE_CHECKING:   # the figure's modules load when a figure is drawn
    from matplotlib.figure import Figure

    from hydrahil.plants.fmu import FmuPlant

BITRATES = (125_000, 250_000, 500_000, 1_000_000)
CYCLES_MS = (0.5, 1.0, 2.0, 5.0, 10.0)
RESOLUTIONS = (1.0, 10.0, 100.0)


#: The study's law, reference and run time [s] unless told.
LAW, REFERENCE, DURATION_S = "robust-pi", "step:0.1", 2.0


def study_spec(law: str = LAW, reference: str = REFERENCE, duration_s: float = DURATION_S, seed: int = 0,
               binding: str | None = None, fmu: str | None = None, fmu_solver: str = "rk4") -> RunSpec:
    """What every point of a study shares: the valve-cylinder drive, the law on its own cycle, the
    reference, the run time [s] and the links' seed, on the virtual clock; a binding onto another
    DBC, and an FMU as the plant through its ``[fmu]`` table."""
    from hydrahil.drives import VALVE_CYLINDER

    return RunSpec(model=VALVE_CYLINDER.name, law=law, reference=reference, duration_s=duration_s, trigger="cycle",
                   clock="virtual", link=LinkSpec(seed=seed), binding=binding, fmu=fmu, fmu_solver=fmu_solver)


@dataclass(frozen=True)
class StudyPoint:
    """One configuration: bit rate [bit/s], controller cycle [ms], resolution factor [-].

    ``dbc`` is the CAN matrix (None: the valve-cylinder drive's own), ``base`` what every
    point of the study shares (:func:`study_spec`).
    """

    bitrate: int
    cycle_ms: float
    resolution: float
    dbc: str | None = None
    base: RunSpec = field(default_factory=study_spec)

    @property
    def matrix(self) -> str:
        """File name of the point's CAN matrix (a binding's: its DBC's)."""
        from hydrahil.drives import VALVE_CYLINDER
        if self.dbc:
            return Path(self.dbc).name
        return self.base.codec.path.name if self.base.binding is not None else VALVE_CYLINDER.dbc.name

    @property
    def duration_s(self) -> float:
        """Run time [s] (the base's)."""
        assert self.base.duration_s is not None  # a study's points have one (study_spec)
        return self.base.duration_s

    def ideal_key(self) -> tuple:
        """The arguments of :func:`ideal_itse` for this point: law, cycle [ms], reference, run time [s]."""
        reference = self.base.reference
        assert isinstance(reference, str)  # study_spec's
        return self.base.law_name, self.cycle_ms, reference, self.duration_s


@dataclass(frozen=True)
class StudyResult:
    """Outcome of one point; ``itse_ratio`` = ITSE over CAN / ITSE ideal."""

    point: StudyPoint
    itse_can: float
    itse_ideal: float
    itse_ratio: float
    overshoot_pct: float
    settling_time_s: float
    bus_load: float
    stable: bool
    note: str

    def row(self) -> dict:
        """Flat dict for tables and JSON."""
        point, base = self.point, self.point.base
        return {"bitrate": point.bitrate, "cycle_ms": point.cycle_ms, "resolution": point.resolution,
                "law": base.law_name, "reference": base.reference, "duration_s": point.duration_s,
                "seed": base.link.seed, "dbc": point.dbc, "matrix": point.matrix,
                **{k: v for k, v in asdict(self).items() if k != "point"}}


def ideal_itse(law_name: str, cycle_ms: float, reference: str, duration_s: float) -> float:
    """ITSE of the ideal sampled-data loop (scipy, exact states, one cycle of delay)."""
    from hydrahil.controllers import make_law
    from hydrahil.controllers.references import parse_reference
    from hydrahil.drives import VALVE_CYLINDER
    from hydrahil.plants.valve_cylinder import ValveCylinderParams
    from hydrahil.sim.ideal import simulate_sampled

    law = make_law(law_name, VALVE_CYLINDER, cycle_ms * 1e-3)
    return simulate_sampled(ValveCylinderParams(), law, parse_reference(reference), duration_s).itse


def judge_stability(t: np.ndarray, e: np.ndarray, step: float, plant_state: str) -> tuple[bool, str]:
    """Stable when the plant is finite and the last fifth of the run stays near the reference."""
    if plant_state == "fault":
        return False, "plant state diverged (non-finite)"
    tail = e[t >= 0.8 * t[-1]]
    if tail.size == 0 or not np.all(np.isfinite(tail)):
        return False, "no finite samples at the end"
    rms = float(np.sqrt(np.mean(tail ** 2)))
    if rms > 0.05 * abs(step):
        return False, f"unstable: final RMS error {rms * 1e3:.2f} mm"
    return True, ""


def point_spec(point: StudyPoint) -> RunSpec:
    """The lockstep run of ``point``: controller on its own cycle, watchdog scaled to it, the
    matrix at the point's resolution."""
    spec = replace(point.base, dbc=point.dbc, resolution=point.resolution, cycle_s=point.cycle_ms * 1e-3,
                   link=replace(point.base.link, bitrate=point.bitrate))
    return replace(spec, timeout_cycles=watchdog_cycles(spec))


def run_point(point: StudyPoint, itse_ideal_value: float) -> StudyResult:
    """Lockstep run of one point."""
    spec = point_spec(point)
    run = run_lockstep(spec)
    stable, note = judge_run(run)
    _, offered = bus_load(spec.codec, point.bitrate)
    if offered > 1.0:
        note = f"{note}; offered load {offered:.0%} exceeds the bus ({run.link.tx_overflow} frames refused)"
    tracking = run_tracking(run, horizon_s=point.duration_s)
    itse_can = tracking["itse"]
    release_fmu_plant(run)
    return StudyResult(point, itse_can, itse_ideal_value, itse_can / itse_ideal_value, tracking["overshoot_pct"],
                       tracking["settling_time_s"], run.link.busy_time_s / point.duration_s, stable, note)


def _run_point_with_ideal(point_and_ideal: tuple[StudyPoint, float]) -> StudyResult:
    """:func:`run_point` of one ``(point, ideal ITSE)`` pair (a worker's task)."""
    return run_point(*point_and_ideal)


def fmu_plant(run: AnyRun) -> FmuPlant | None:
    """The FMU plant of a run's plant node (None: no FMU plant)."""
    from hydrahil.plants.fmu import FmuPlant
    plant = getattr(run.plant, "plant", None)
    return plant if isinstance(plant, FmuPlant) else None


def release_fmu_plant(run: AnyRun) -> None:
    """Close a finished run's FMU plant: its instance is freed, or kept for the next run of its saved start."""
    plant = fmu_plant(run)
    if plant is not None:
        plant.close()


def run_tracking(run: AnyRun, horizon_s: float | None = None) -> dict[str, Any]:
    """:func:`~hydrahil.metrics.report.tracking_summary` of a lockstep run's controller, rows
    up to ``horizon_s`` [s] after its reference started."""
    from hydrahil.metrics.report import TrackingNode, tracking_summary

    controller = run.controller
    # a compiled run types its controller's trace and drive as object
    assert isinstance(controller, TrackingNode) and isinstance(controller.trace, LabelledTrace)
    return tracking_summary(controller, horizon_s)


def judge_run(run: AnyRun) -> tuple[bool, str]:
    """:func:`judge_stability` of a run's first tracked axis."""
    trace, spec = run.controller.trace, run.spec
    assert isinstance(trace, LabelledTrace) and isinstance(spec, RunSpec)   # a compiled run types them as object
    position = spec.drive.tracked_signals()[0]
    t, r, x = trace.time, trace[reference_name(position)], trace[position]
    return judge_stability(t, r - x, r[-1] - x[0], plant_state(run))


def plant_state(run: AnyRun) -> str:
    """The state of a lockstep run's plant at its end, in lower case (``running``, ``fault``, ...)."""
    state = run.plant.state
    assert isinstance(state, Enum)   # a compiled run types it as object
    return state.name.lower()


def run_study(points: list[StudyPoint], executor: Executor | None = None,
              progress: Callable[[int, int], None] | None = None) -> list[StudyResult]:
    """Run every point (ideal baselines first, one per law and cycle), in parallel; the results
    in the order of ``points``.

    ``progress(done, total)`` after each point as it completes, whichever worker ends first,
    so a slow first point does not hold back the count of the others.
    """
    own = executor is None
    executor = executor or ProcessPoolExecutor()
    try:
        keys = sorted({p.ideal_key() for p in points})
        ideal = dict(zip(keys, executor.map(ideal_itse, *zip(*keys, strict=False)), strict=False))
        ended: list[int] = []

        def point_done(index: int) -> None:
            ended.append(index)
            if progress is not None:
                progress(len(ended), len(points))

        return map_counted(executor, _run_point_with_ideal, [(p, ideal[p.ideal_key()]) for p in points], point_done)
    finally:
        if own:
            executor.shutdown()


def format_table(results: list[StudyResult]) -> str:
    """The deployment-price table, one line per point."""
    width = max([6] + [len(r.point.matrix) for r in results])
    head = f"{'matrix':<{width}} {'bit/s':>8} {'cycle ms':>8} {'res x':>6} {'ITSE CAN':>11} {'ITSE ideal':>11} " \
           f"{'ratio':>7} {'OS %':>6} {'ts s':>7} {'load':>6}  note"
    lines = [head]
    for r in results:
        p = r.point
        ratio = f"{r.itse_ratio:7.3f}" if math.isfinite(r.itse_ratio) else "    inf"
        lines.append(f"{p.matrix:<{width}} {p.bitrate:>8} {p.cycle_ms:>8g} {p.resolution:>6g} {r.itse_can:11.4e} "
                     f"{r.itse_ideal:11.4e} {ratio} {r.overshoot_pct:6.2f} {r.settling_time_s:7.3f} "
                     f"{r.bus_load:6.1%}  {'UNSTABLE ' + r.note if not r.stable else ''}")
    return "\n".join(lines)


def plot_study(results: list[StudyResult], path: str | Path) -> None:
    """PNG of :func:`study_figure`."""
    from hydrahil.metrics.trace_plot import save_figure
    save_figure(study_figure(results), Path(path))


def study_figure(results: list[StudyResult]) -> Figure:
    """Heat maps of the ITSE ratio over bit rate and cycle, one per matrix and resolution; what every
    panel shows is the figure's title, each panel's own title names only its matrix and resolution."""
    import textwrap

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = sorted({(r.point.matrix, r.point.resolution) for r in results})
    bitrates = sorted({r.point.bitrate for r in results})
    cycles = sorted({r.point.cycle_ms for r in results})
    fig, axes = plt.subplots(1, len(panels), figsize=(4.5 * len(panels), 4.4), squeeze=False, layout="constrained")
    for ax, (matrix, res) in zip(axes[0], panels, strict=False):
        grid = np.full((len(cycles), len(bitrates)), np.nan)
        for r in results:
            if (r.point.matrix, r.point.resolution) == (matrix, res):
                value = r.itse_ratio if r.stable else np.nan
                grid[cycles.index(r.point.cycle_ms), bitrates.index(r.point.bitrate)] = value
        image = ax.imshow(np.log10(grid), origin="lower", cmap="viridis", aspect="auto")
        ax.set_xticks(range(len(bitrates)), [f"{b // 1000}k" for b in bitrates])
        ax.set_yticks(range(len(cycles)), [f"{c:g}" for c in cycles])
        ax.set_xlabel("bit rate")
        ax.set_ylabel("controller cycle [ms]")
        ax.set_title(f"{textwrap.shorten(matrix, 32, placeholder='...')}\nresolution x{res:g}", fontsize=10)
        for (i, j), value in np.ndenumerate(grid):
            unstable = np.isnan(value)   # dark text on a blank or a light (high) cell
            light = unstable or float(image.norm(np.log10(value))) > 0.6
            ax.text(j, i, "unst." if unstable else f"{value:.2f}", ha="center", va="center",
                    color="k" if light else "w", fontsize=8)
        fig.colorbar(image, ax=ax, label="log10 ITSE CAN/ideal")
    fig.suptitle("ITSE over CAN / ITSE of the ideal loop (cells: the ratio; unst.: unstable)", fontsize=11)
    return fig
