"""The price of the deployment path: lockstep runs over CAN against the ideal loop.

Each study point runs the same plant and law in lockstep over a modelled link at one
bit rate, controller cycle and sensor resolution (a matrix variant) of one CAN matrix
(the drive's own by default, or another that meets its contract, e.g. the J1939
matrix), and compares its
ITSE with the ideal sampled-data loop of the same law (scipy, no bus, no
quantisation, one cycle of delay). Points run in parallel through any
``concurrent.futures`` executor.
"""
from __future__ import annotations

import math
import time
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hydrahil.bus.busload import bus_load
from hydrahil.errors import ConfigError
from hydrahil.run_spec import LinkSpec, RunSpec
from hydrahil.runtime.lockstep import run_lockstep
from hydrahil.trace import reference_name

if TYPE_CHECKING:
    from hydrahil.bus.link import CanLink
    from hydrahil.devices.canopen_master import CanopenMaster
    from hydrahil.faults import FaultSession
    from hydrahil.nodes.controller_node import ControllerNode
    from hydrahil.nodes.plant_node import PlantNode

BITRATES = (125_000, 250_000, 500_000, 1_000_000)
CYCLES_MS = (0.5, 1.0, 2.0, 5.0, 10.0)
RESOLUTIONS = (1.0, 10.0, 100.0)


@dataclass(frozen=True)
class StudyPoint:
    """One configuration: bit rate [bit/s], controller cycle [ms], resolution factor [-].

    ``dbc`` is the CAN matrix (None: the valve-cylinder drive's own).
    """

    bitrate: int
    cycle_ms: float
    resolution: float
    law: str = "robust-pi"
    reference: str = "step:0.1"
    duration_s: float = 2.0
    seed: int = 0
    dbc: str | None = None

    @property
    def matrix(self) -> str:
        """File name of the point's CAN matrix."""
        from hydrahil.drives import VALVE_CYLINDER
        return Path(self.dbc).name if self.dbc else VALVE_CYLINDER.dbc.name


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
        return {**asdict(self.point), "matrix": self.point.matrix,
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


def judge_stability(t, e, step: float, plant_state: str) -> tuple[bool, str]:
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


@dataclass
class LockstepRun:
    """One lockstep run of a :class:`RunSpec`: its nodes and link after the run.

    ``stats`` are the tick statistics per node, ``faults`` the fault session (None
    without faults), ``wall_s`` the wall time of the run [s].
    """

    spec: RunSpec
    plant: PlantNode
    controller: ControllerNode
    link: CanLink
    stats: dict
    faults: FaultSession | None
    wall_s: float


def watchdog_cycles(spec: RunSpec) -> int:
    """Command cycles of the plant's watchdog for a controller on its own cycle ``spec.cycle_s``.

    Three of the controller's cycles, as a matrix with the command's GenMsgCycleTime set
    to that cycle would allow.
    """
    if spec.cycle_s is None:
        raise ValueError("watchdog_cycles: the spec has no controller cycle (cycle_s)")
    key = (spec.model_name, spec.dbc, spec.binding)
    command_cycle_s = _command_cycles.get(key)
    if command_cycle_s is None:  # a sweep asks for every run; loading the matrix took longer than the run
        command_cycle_s = _command_cycles[key] = max(spec.codec.by_name[n].cycle_s
                                                     for n in spec.drive.command_messages)
    return 3 * max(1, math.ceil(spec.cycle_s / command_cycle_s - 1e-9))


#: The command messages' longest cycle [s] by (model, DBC path, binding path).
_command_cycles: dict[tuple, float] = {}


def run_fast(spec: RunSpec, codec=None):
    """:func:`run_in_lockstep`'s run, by the compiled loop where it models the spec
    (:mod:`hydrahil.sim.compiled`, the same numbers), else by the nodes.

    Returns a :class:`LockstepRun` or a :class:`~hydrahil.sim.compiled.run.CompiledRun`:
    both have the spec, the plant's state and fail-safe entries, the controller's trace,
    the link's counters and bus time, the faults and the wall time.
    """
    if codec is None:  # a matrix variant runs on the nodes; so does what compiled_plan refuses
        from hydrahil.sim.compiled.run import run_compiled

        run = run_compiled(spec)
        if run is not None:
            return run
    return run_in_lockstep(spec, codec)


def run_in_lockstep(spec: RunSpec, codec=None) -> LockstepRun:
    """Build ``spec``'s nodes (on ``codec``, a matrix variant, when given) and run them in lockstep.

    The run ``hydrahil demo --clock virtual`` makes of the same spec: its link, its faults
    (floods from a node of their own), nothing recorded to a log.
    """
    duration = spec.duration_s
    if duration is None:
        raise ConfigError("a lockstep run needs a duration")
    if codec is not None:
        spec = replace(spec)
        spec.__dict__["codec"] = codec  # the cached matrix of the spec's nodes
    plant, controller = spec.nodes()
    link = spec.link.build()
    faults = spec.fault_session(plant, controller, bitrate=link.bitrate)
    wall = time.perf_counter()
    if faults is None:
        stats = run_lockstep({"plant": plant, "controller": controller}, link, duration)
    else:
        stats = faults.run_lockstep(link, duration)
    return LockstepRun(spec, plant, controller, link, stats, faults, time.perf_counter() - wall)


@dataclass
class CanopenRun:
    """One lockstep run of a :class:`RunSpec` with a CANopen :attr:`~RunSpec.device`: the device
    nodes (behind the configuration exchange), the master and the link after the run.

    ``stats`` are the tick statistics per node (the master's under ``controller``),
    ``wall_s`` the wall time of the run [s].
    """

    spec: RunSpec
    devices: dict
    master: CanopenMaster
    link: CanLink
    stats: dict
    wall_s: float


def run_canopen_in_lockstep(spec: RunSpec, logger=None, progress=None) -> CanopenRun:
    """The CANopen devices of ``spec`` and hydrahil's master in lockstep on ``spec.link``.

    The master configures the devices at t = 0 through a
    :class:`~hydrahil.devices.config_exchange.DirectExchange` (SDO answers within the
    request's instant), then SYNC, PDOs and heartbeats travel over the modelled link.
    ``logger`` records the frames of the link (not those of the configuration).
    """
    from hydrahil.devices.config_exchange import DirectExchange

    if spec.duration_s is None:
        raise ConfigError("a lockstep run needs a duration")
    exchange = DirectExchange()
    devices = exchange.attach(spec.canopen_devices())
    master = spec.canopen_master(exchange)
    link = spec.link.build()
    wall = time.perf_counter()
    stats = run_lockstep({**devices, "controller": master}, link, spec.duration_s, logger=logger, progress=progress)
    return CanopenRun(spec, devices, master, link, stats, time.perf_counter() - wall)


def point_spec(point: StudyPoint) -> RunSpec:
    """The lockstep run of ``point``: controller on its own cycle, watchdog scaled to it."""
    from hydrahil.drives import VALVE_CYLINDER

    spec = RunSpec(model=VALVE_CYLINDER.name, dbc=point.dbc, duration_s=point.duration_s, law=point.law,
                   reference=point.reference, trigger="cycle", cycle_s=point.cycle_ms * 1e-3, clock="virtual",
                   link=LinkSpec(point.bitrate, seed=point.seed))
    return replace(spec, timeout_cycles=watchdog_cycles(spec))


def run_point(point: StudyPoint, itse_ideal_value: float) -> StudyResult:
    """Lockstep run of one point."""
    from hydrahil.bus.variants import matrix_variant
    from hydrahil.metrics.report import tracking_summary

    spec = point_spec(point)
    codec = matrix_variant(spec.codec, point.resolution) if point.resolution != 1.0 else None
    run = run_fast(spec, codec)
    stable, note = judge_run(run)
    _, offered = bus_load(run.plant.codec, point.bitrate)
    if offered > 1.0:
        note = f"{note}; offered load {offered:.0%} exceeds the bus ({run.link.tx_overflow} frames refused)"
    tracking = tracking_summary(run.controller, horizon_s=point.duration_s)
    itse_can = tracking["itse"]
    return StudyResult(point, itse_can, itse_ideal_value, itse_can / itse_ideal_value, tracking["overshoot_pct"],
                       tracking["settling_time_s"], run.link.busy_time_s / point.duration_s, stable, note)


def judge_run(run) -> tuple[bool, str]:
    """:func:`judge_stability` of a run's first tracked axis."""
    trace, position = run.controller.trace, run.spec.drive.tracked_signals()[0]
    t, r, x = trace.time, trace[reference_name(position)], trace[position]
    return judge_stability(t, r - x, r[-1] - x[0], run.plant.state.name.lower())


def run_study(points: list[StudyPoint], executor: Executor | None = None, progress=None) -> list[StudyResult]:
    """Run every point (ideal baselines first, one per law and cycle), in parallel."""
    own = executor is None
    executor = executor or ProcessPoolExecutor()
    try:
        keys = sorted({(p.law, p.cycle_ms, p.reference, p.duration_s) for p in points})
        ideal = dict(zip(keys, executor.map(ideal_itse, *zip(*keys))))
        futures = [executor.submit(run_point, p, ideal[(p.law, p.cycle_ms, p.reference, p.duration_s)])
                   for p in points]
        results = []
        for i, future in enumerate(futures, 1):
            results.append(future.result())
            if progress is not None:
                progress(i, len(futures))
        return results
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


def plot_study(results: list[StudyResult], path) -> None:
    """Heat maps of the ITSE ratio over bit rate and cycle, one per matrix and resolution."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = sorted({(r.point.matrix, r.point.resolution) for r in results})
    bitrates = sorted({r.point.bitrate for r in results})
    cycles = sorted({r.point.cycle_ms for r in results})
    fig, axes = plt.subplots(1, len(panels), figsize=(4.5 * len(panels), 4), squeeze=False)
    for ax, (matrix, res) in zip(axes[0], panels):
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
        ax.set_title(f"{matrix}: log10 ITSE CAN/ideal, resolution x{res:g}\n(blank: unstable)")
        for (i, j), value in np.ndenumerate(grid):
            ax.text(j, i, "unst." if np.isnan(value) else f"{value:.2f}", ha="center", va="center",
                    color="w", fontsize=8)
        fig.colorbar(image, ax=ax)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
