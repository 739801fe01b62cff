"""Many lockstep runs at once: parameter sets x faults x bit rates x controller cycles x seeds.

A sweep is a list of :class:`SweepRun` values, each a whole run description, made in
order by :func:`sweep_runs`. Run ``i`` takes its link seed from child ``i`` of numpy's
``SeedSequence(root_seed)``, so its result depends on the run alone, never on how the
sweep is split over workers or chunks. Chunks of runs go to any ``concurrent.futures``
executor (a process pool, or dask's ``Client.get_executor()``); each run is
:func:`hydrahil.lockstep_run.run_lockstep` of its :class:`~hydrahil.run_spec.RunSpec`: the
run ``hydrahil demo --clock virtual`` makes of the same settings, by the compiled loop
where it models the run (same numbers), else by the nodes. An FMU plant starts every run
from one saved initialised state per parameter set where the FMU can get and set its state
(:func:`start_from_saved_state`).
"""
from __future__ import annotations

import csv
import io
import itertools
import math
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, TypedDict, Unpack

import numpy as np

from hydrahil.bus.busload import bus_load
from hydrahil.errors import ConfigError
from hydrahil.executors import map_counted
from hydrahil.lockstep_run import run_lockstep
from hydrahil.run_spec import LinkSpec, RunSpec, spec_default, watchdog_cycles
from hydrahil.study import fmu_plant, judge_run, plant_state, release_fmu_plant, run_tracking

if TYPE_CHECKING:
    from hydrahil.plants.fmu.start import SavedStart

#: Plant parameters the uncertainty grid varies.
GRID_PARAMETERS = ("Ps", "m", "d", "beta", "k")
#: Columns of the table that are not parameters.
COLUMNS = ("run", "seed", "fault", "bitrate", "cycle_ms", "itse", "mse_mm2", "overshoot_pct", "settling_time_s",
           "final_error_m", "stable", "plant_state", "fail_safe_entries", "bus_load", "frames_dropped",
           "frames_refused", "reactions_failed", "note")


#: Run time of a sweep's runs unless told [s].
DURATION_S = 1.0


def sweep_spec(model: str = "valve-cylinder", law: str | None = None, reference: str | None = None,
               duration_s: float = DURATION_S, link: dict | None = None, binding: str | None = None,
               fmu: str | None = None, fmu_solver: str = "rk4") -> RunSpec:
    """What every run of a sweep shares: drive, law, reference, run time [s] and the link's
    options other than its bit rate and seed (:class:`LinkSpec`'s fields: latency, jitter, drop,
    corruption), on the virtual clock; a binding, and an FMU as the plant (each worker process
    instantiates its own from the file)."""
    return RunSpec(model=model, law=law, reference=reference, duration_s=duration_s, clock="virtual",
                   link=LinkSpec(**(link or {})), binding=binding, fmu=fmu, fmu_solver=fmu_solver)


@dataclass(frozen=True)
class SweepRun:
    """One run of a sweep: what it varies, on the sweep's shared :attr:`base`.

    Attributes
    ----------
    index : int
        Position in the sweep (the ``SeedSequence`` child it takes its seed from).
    seed : int
        Seed of the link [0, 2**32).
    params : tuple of (str, float)
        Plant parameter overrides (SI).
    faults : tuple of str
        Fault specs (``KIND:START:DURATION[:...]``, as ``demo --fault``).
    bitrate : int
        Bit rate of the modelled link [bit/s].
    cycle_ms : float or None
        Controller cycle [ms] with the law on its own cycle; None: on each sensor set
        (the demo's default trigger) at the command message's cycle.
    base : RunSpec
        What every run of the sweep shares (:func:`sweep_spec`).
    """

    index: int
    seed: int
    params: tuple = ()
    faults: tuple = ()
    bitrate: int = spec_default("bitrate", LinkSpec)
    cycle_ms: float | None = None
    base: RunSpec = field(default_factory=sweep_spec)

    @property
    def duration_s(self) -> float:
        """Run time [s] (the base's)."""
        assert self.base.duration_s is not None  # a sweep's runs have one (sweep_spec)
        return self.base.duration_s

    def spec(self) -> RunSpec:
        """The run's :class:`RunSpec`: the base with this run's parameters, faults, link and cycle."""
        from hydrahil.faults import parse_fault

        spec = replace(self.base, params=dict(self.params), faults=tuple(parse_fault(text) for text in self.faults),
                       link=replace(self.base.link, bitrate=self.bitrate, seed=self.seed))
        if self.cycle_ms is None:
            return spec
        spec = replace(spec, trigger="cycle", cycle_s=self.cycle_ms * 1e-3)
        return replace(spec, timeout_cycles=watchdog_cycles(spec))


@dataclass(frozen=True)
class SweepResult:
    """Outcome of one run: its table ``row`` and wall time ``wall_s`` [s] (kept out of the row);
    an FMU plant's ``plant_start_s`` [s], the time to initialise its FMU or restore its saved start."""

    row: dict
    wall_s: float
    duration_s: float
    plant_start_s: float | None = None


def run_seeds(root_seed: int, count: int) -> list[int]:
    """Link seeds of runs ``0 .. count-1``: child ``i`` of ``SeedSequence(root_seed)``, as uint32."""
    children = np.random.SeedSequence(root_seed).spawn(count)
    return [int(child.generate_state(1, np.uint32)[0]) for child in children]


def grid_parameter_sets() -> list[dict]:
    """The valve cylinder's 162-point uncertainty grid as parameter overrides."""
    from hydrahil.plants.valve_cylinder import uncertainty_grid

    return [{name: getattr(p, name) for name in GRID_PARAMETERS} for p in uncertainty_grid()]


def parameter_sets(grid: bool, values: dict[str, tuple]) -> list[dict]:
    """Parameter overrides: the grid (or nothing) x every combination of ``values`` (name -> levels)."""
    base = grid_parameter_sets() if grid else [{}]
    clash = sorted(set(values) & set(GRID_PARAMETERS)) if grid else []
    if clash:
        raise ConfigError(f"--param {', '.join(clash)}: the grid varies it already")
    names = list(values)
    return [{**b, **dict(zip(names, combo, strict=False))} for b in base for combo in itertools.product(*values.values())]


class SweepCommon(TypedDict, total=False):
    """What every run of a sweep shares: the keywords of :func:`sweep_spec`."""

    model: str
    law: str | None
    reference: str | None
    duration_s: float
    link: dict | None
    binding: str | None
    fmu: str | None
    fmu_solver: str


def sweep_runs(parameter_sets: list[dict], fault_sets: list[tuple], bitrates: Sequence[int],
               cycles_ms: Sequence[float | None], seeds: int, root_seed: int,
               **common: Unpack[SweepCommon]) -> list[SweepRun]:
    """Every combination, in order: parameter set, fault set, bit rate, cycle, replicate.

    ``common`` is what every run shares: :func:`sweep_spec`'s model, law, reference,
    duration_s, link, binding, fmu and fmu_solver.
    """
    combos = list(itertools.product(parameter_sets, fault_sets, bitrates, cycles_ms, range(seeds)))
    link_seeds = run_seeds(root_seed, len(combos))
    base = sweep_spec(**common)
    return [SweepRun(i, link_seeds[i], tuple(params.items()), tuple(faults), int(bitrate), cycle, base)
            for i, (params, faults, bitrate, cycle, _) in enumerate(combos)]


def run_one(run: SweepRun) -> SweepResult:
    """Run one sweep point; its table row."""
    spec = run.spec()
    done = run_lockstep(spec)
    tracking = run_tracking(done, horizon_s=run.duration_s)
    stable, note = judge_run(done)
    _, offered = bus_load(spec.codec, run.bitrate)
    if offered > 1.0:
        note = f"{note}; offered load {offered:.0%} exceeds the bus".lstrip("; ")
    faults = done.faults.summary(done.link) if done.faults is not None else {}
    row = {"run": run.index, "seed": run.seed, **dict(run.params),
           "fault": ";".join(run.faults) or "none", "bitrate": run.bitrate, "cycle_ms": run.cycle_ms,
           "itse": tracking["itse"], "mse_mm2": tracking["mse_mm2"], "overshoot_pct": tracking["overshoot_pct"],
           "settling_time_s": tracking["settling_time_s"], "final_error_m": tracking["final_error"],
           "stable": stable, "plant_state": plant_state(done),
           "fail_safe_entries": done.plant.fail_safe_entries, "bus_load": done.link.busy_time_s / run.duration_s,
           "frames_dropped": done.link.dropped, "frames_refused": done.link.tx_overflow,
           "reactions_failed": faults.get("reactions_failed", 0), "note": note}
    plant = fmu_plant(done)
    release_fmu_plant(done)
    return SweepResult(row, done.wall_s, run.duration_s, None if plant is None else plant.start_s)


def start_from_saved_state(runs: list[SweepRun], warn: Callable[[str], None]) -> tuple[list[SweepRun], SavedStart | None]:
    """``runs`` whose FMU plants start from one saved initialised state per parameter set, and
    that :class:`~hydrahil.plants.fmu.start.SavedStart` (:func:`saved_start_base`)."""
    if not runs:
        return runs, None
    base, start = saved_start_base(runs[0].base, [run.params for run in runs], warn)
    return ([replace(run, base=base) for run in runs] if start is not None else runs), start


def saved_start_base(base: RunSpec, parameter_sets: Sequence[tuple], warn: Callable[[str], None]
                     ) -> tuple[RunSpec, SavedStart | None]:
    """``base`` whose FMU plant starts from one saved initialised state per parameter set of
    ``parameter_sets`` (each a tuple of (name, value)), each initialised here once, and that
    :class:`~hydrahil.plants.fmu.start.SavedStart`.

    A native plant: ``base`` as it is. An FMU that cannot get and set its state: ``base`` as
    it is (every run initialises its FMU) and one line to ``warn``.
    """
    from hydrahil.plants.fmu.start import SavedStart, start_mode

    if not base.uses_fmu:
        return base, None
    archive = base.fmu_plant_maker.archive
    mode = start_mode(archive)
    if mode is None:
        flag = "canGetAndSetFMUState" if archive.description.fmiVersion == "3.0" else "canGetAndSetFMUstate"
        warn(f"FMU {archive.name}: cannot get and set its state ({flag} is false): "
             "every run instantiates and initialises it")
        return base, None
    start = SavedStart(mode)
    base = replace(base, fmu_start=start)
    for params in dict.fromkeys(parameter_sets):
        replace(base, params={**base.params, **dict(params)})   # its check initialises the FMU once and saves the state
    return base, start


def start_summary(start: SavedStart | None, results: list[SweepResult]) -> dict:
    """How a sweep's FMU plants started: the mode, the median wall time of a fresh
    instantiation and initialisation and of a run's start, and the time saved per run [ms]."""
    from hydrahil.plants.fmu.start import MODE_TEXT

    run_start = [r.plant_start_s for r in results if r.plant_start_s is not None]
    if not run_start:
        return {}
    run_ms = float(np.median(run_start)) * 1e3
    if start is None:
        return {"fmu_start": {"mode": "every run instantiates and initialises the FMU", "run_start_ms": run_ms}}
    fresh_ms = float(np.median(start.fresh_start_s)) * 1e3
    return {"fmu_start": {"mode": MODE_TEXT[start.mode], "fresh_start_ms": fresh_ms, "run_start_ms": run_ms,
                          "saved_per_run_ms": fresh_ms - run_ms}}


def run_chunk(runs: list[SweepRun]) -> list[SweepResult]:
    """Run a chunk of sweep points one after another (one task of the executor)."""
    return [run_one(run) for run in runs]


def chunked(runs: list, size: int) -> list[list]:
    """``runs`` in consecutive chunks of ``size``."""
    return [runs[i:i + size] for i in range(0, len(runs), size)]


def run_sweep(runs: list[SweepRun], executor: Executor, chunk: int = 1,
              progress: Callable[[int, int], None] | None = None) -> list[SweepResult]:
    """Every run through ``executor`` in chunks of ``chunk`` runs, results in run order.

    ``progress(done, total)`` [runs] after each chunk as it ends, whichever ends first.
    """
    parts = chunked(runs, max(1, int(chunk)))
    done = [0]   # runs of the chunks ended so far

    def chunk_done(index: int) -> None:
        done[0] += len(parts[index])
        if progress is not None:
            progress(done[0], len(runs))

    return [result for part in map_counted(executor, run_chunk, parts, chunk_done) for result in part]


@dataclass(frozen=True)
class Throughput:
    """Speed of a sweep: simulated seconds over wall seconds, per run and in aggregate."""

    runs: int
    simulated_s: float
    wall_s: float
    per_run_factor: float

    @property
    def aggregate_factor(self) -> float:
        """Simulated seconds of every run per wall second of the sweep."""
        return self.simulated_s / self.wall_s if self.wall_s > 0 else math.inf

    def summary(self) -> dict:
        return {"runs": self.runs, "simulated_s": self.simulated_s, "wall_s": self.wall_s,
                "per_run_realtime_factor": self.per_run_factor, "aggregate_realtime_factor": self.aggregate_factor}


def throughput(results: list[SweepResult], wall_s: float) -> Throughput:
    """:class:`Throughput` of ``results`` run in ``wall_s`` [s]; the per-run factor is the median."""
    factors = [r.duration_s / r.wall_s for r in results if r.wall_s > 0]
    return Throughput(len(results), sum(r.duration_s for r in results), wall_s,
                      float(np.median(factors)) if factors else math.nan)


def table_columns(rows: list[dict]) -> list[str]:
    """Columns of the table: run and seed, the parameters in order of first use, then the rest."""
    params = [name for row in rows for name in row if name not in COLUMNS]
    return ["run", "seed", *dict.fromkeys(params), *COLUMNS[2:]]


def to_csv(rows: list[dict]) -> str:
    """The table as CSV (empty cells for absent values, ``nan``/``inf`` as Python prints them)."""
    out = io.StringIO()
    writer = csv.DictWriter(out, table_columns(rows), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return out.getvalue()


def table(rows: list[dict]) -> list[dict]:
    """The rows with every column of :func:`table_columns`, in that order (None where a row has none)."""
    columns = table_columns(rows)
    return [{c: row.get(c) for c in columns} for row in rows]


def plot_sweep(rows: list[dict], path: str | Path) -> None:
    """ITSE of every run (log scale) by run index, one colour per bit rate; unstable runs marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4))
    for bitrate in sorted({row["bitrate"] for row in rows}):
        mine = [row for row in rows if row["bitrate"] == bitrate]
        ax.semilogy([row["run"] for row in mine], [row["itse"] for row in mine], "o", ms=3,
                    label=f"{bitrate // 1000} kbit/s")
    unstable = [row for row in rows if not row["stable"] and math.isfinite(row["itse"])]
    if unstable:
        ax.semilogy([row["run"] for row in unstable], [row["itse"] for row in unstable], "x", color="k",
                    label="unstable")
    ax.set_xlabel("run")
    ax.set_ylabel("ITSE [m^2 s^2]")
    ax.set_title(f"sweep: {len(rows)} lockstep runs")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def progress_line(done: int, total: int, elapsed_s: float, unit: str = "runs") -> str:
    """``[####....] 12/162 runs  8 s, ETA 1:40`` after ``elapsed_s`` [s]."""
    width = 30
    filled = width * done // total
    eta = elapsed_s / done * (total - done) if done else math.nan
    eta_text = f"{int(eta // 60)}:{int(eta % 60):02d}" if math.isfinite(eta) else "?"
    return f"[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {unit}  {elapsed_s:.0f} s, ETA {eta_text}"
