"""``hydrahil sweep``: many lockstep runs in parallel, one table."""
from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

from hydrahil import sweep
from hydrahil.commands import SUMMARIES, common
from hydrahil.commands.executor_options import add_executor_arguments, executor
from hydrahil.errors import ConfigError
from hydrahil.run_spec import RANGES, LinkSpec, spec_default

DESCRIPTION = """Lockstep runs of a drive over a modelled CAN link for every combination of
plant parameter set (the valve cylinder's 162-point uncertainty grid and --param levels),
fault set, bit rate, controller cycle and seed replicate, in parallel on a process pool or
a dask cluster. Run i takes its link seed from child i of numpy's SeedSequence(--seed), so
every run's result is that of the same run alone (its seed is in the table: demo --clock
virtual --seed SEED repeats it), however the sweep is split. Writes the table as CSV
(and JSON with --json) and a PNG of the ITSE of every run; prints the speed. An FMU plant
that can get and set its state starts every run from one saved initialised state per
parameter set (the summary's fmu_start says how, and the time it saves per run)."""
#: The aggregate speed asked of a sweep of the 162-point grid x 10 s on two cores.
AGGREGATE_GOAL = 2000.0
#: Simulated seconds of that sweep.
GOAL_SIMULATED_S = 162 * 10.0


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    from hydrahil.drives import DRIVES

    parser = subparsers.add_parser("sweep", help=SUMMARIES["sweep"], description=DESCRIPTION)
    parser.add_argument("--model", default="valve-cylinder", choices=sorted(DRIVES),
                        help="emulated drive (default: %(default)s)")
    parser.add_argument("--binding", default=None, metavar="FILE.toml",
                        help="map the model's signals onto the messages of any DBC (as demo --binding)")
    common.add_fmu_arguments(parser)
    parser.add_argument("--law", default=None, help="control law (default: the model's)")
    parser.add_argument("--reference", default=None, help="reference (default: the model's)")
    parser.add_argument("--duration", type=common.in_range("study_duration_s"), default=sweep.DURATION_S,
                        metavar="S", help=f"simulated seconds per run, {RANGES['study_duration_s'].text()} "
                                          "(default: %(default)g)")
    parser.add_argument("--grid", action="store_true",
                        help=f"the valve cylinder's 162-point uncertainty grid over {', '.join(sweep.GRID_PARAMETERS)}")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=V1,V2,...",
                        help="levels of a plant parameter (SI); repeat for more parameters")
    parser.add_argument("--fault", action="append", default=[], metavar="SPEC[;SPEC...]|none",
                        help="one fault set of the sweep (faults as demo --fault, ';' between faults of "
                             "one set, 'none' for a run without faults); repeat for more sets "
                             "(default: no faults)")
    parser.add_argument("--bitrates", type=common.number_list("bitrate"), default=(spec_default("bitrate", LinkSpec),),
                        metavar="LIST", help=f"bit rates, each {RANGES['bitrate'].text()} (default: "
                                             f"{spec_default('bitrate', LinkSpec)})")
    parser.add_argument("--cycles-ms", type=common.number_list("cycle_s", 1e-3, "ms"), default=(None,),
                        metavar="LIST", help=f"controller cycles with the law on its own cycle, each "
                                             f"{RANGES['cycle_s'].text(1e-3, 'ms')} (default: on each "
                                             "sensor set, as the demo)")
    parser.add_argument("--seeds", type=common.in_range("count"), default=1, metavar="N",
                        help=f"replicates of every combination, each with its own seed, {RANGES['count'].text()} "
                             "(default: 1)")
    parser.add_argument("--seed", type=common.in_range("seed"), default=0,
                        help=f"root of the SeedSequence of the runs' seeds, {RANGES['seed'].text()} (default: 0)")
    group = parser.add_argument_group("modelled link")
    common.add_link_model_arguments(group)
    add_executor_arguments(parser)
    parser.add_argument("--chunk", type=common.in_range("count"), default=None, metavar="N",
                        help=f"runs per task of the executor, {RANGES['count'].text()} "
                             "(default: about 4 tasks per worker)")
    parser.add_argument("--csv", type=common.output_file, default="hydrahil-sweep.csv", metavar="FILE",
                        help="table of the runs (default: %(default)s; 'none' to skip)")
    parser.add_argument("--plot", type=common.output_file, default="hydrahil-sweep.png", metavar="FILE",
                        help="PNG of every run's ITSE (default: %(default)s; 'none' to skip)")
    parser.add_argument("--json", action="store_true", help="print the table and the speed as one JSON object")
    parser.set_defaults(run=run)


def parameter_levels(items: list[str]) -> dict[str, tuple]:
    """``NAME=V1,V2,...`` items as name -> levels (SI), each level checked."""
    levels: dict[str, tuple] = {}
    for item in items:
        name, sep, values = item.partition("=")
        name = name.strip()
        if not sep or not name or not values.strip():
            raise ConfigError(f"--param wants NAME=V1,V2,..., got {item!r}")
        if name in levels:
            raise ConfigError(f"--param {name} is given twice")
        texts = [v for v in values.split(",") if v.strip()]
        levels[name] = tuple(common.parse_params([f"{name}={v}"])[name] for v in texts)
    return levels


def fault_sets(items: list[str]) -> list[tuple]:
    """The fault sets of ``--fault`` items, each spec checked (no item: one set without faults)."""
    from hydrahil.faults import parse_fault

    sets = []
    for item in items or ["none"]:
        texts = () if item.strip().lower() == "none" else tuple(t.strip() for t in item.split(";") if t.strip())
        for text in texts:
            parse_fault(text)
        sets.append(texts)
    return sets


def check_runs(runs: list[sweep.SweepRun]) -> None:
    """Refuse, before any worker starts, what a run would refuse: ranges, laws, parameter names."""
    seen = set()
    for run in runs:
        key = (run.params, run.faults, run.cycle_ms)
        if key in seen:
            continue
        seen.add(key)
        spec = run.spec()
        spec.check_trace(spec.cycle_s or 1e-3)
        spec.drive.make_plant(params=dict(spec.params))


def run(args: argparse.Namespace) -> int:
    if args.grid and args.model != "valve-cylinder":
        raise ConfigError("--grid is the valve cylinder's uncertainty grid; use it with --model valve-cylinder")
    runs = sweep.sweep_runs(sweep.parameter_sets(args.grid, parameter_levels(args.param)), fault_sets(args.fault),
                            args.bitrates, args.cycles_ms, args.seeds, args.seed, model=args.model, law=args.law,
                            reference=args.reference, duration_s=args.duration,
                            link=common.link_model_options(args), binding=args.binding, fmu=args.fmu,
                            fmu_solver=args.fmu_solver)
    check_runs(runs)
    runs, start = sweep.start_from_saved_state(runs, lambda line: print(f"warning: {line}", file=sys.stderr))
    with executor(args) as pool:   # a process pool forks at its first task: the loop is loaded before
        compiled = common.load_compiled_loop([run.spec() for run in runs], "sweep")
        chunk = args.chunk or max(1, len(runs) // (4 * (args.workers or _cpus())))
        started = time.perf_counter()
        results = sweep.run_sweep(runs, pool, chunk, progress=progress_reporter(started))
        wall = time.perf_counter() - started
    rows = sweep.table([r.row for r in results])
    speed = sweep.throughput(results, wall)
    written = {}
    if args.csv.lower() != "none":
        Path(args.csv).write_text(sweep.to_csv(rows))
        written["csv"] = args.csv
    if args.plot.lower() != "none":
        sweep.plot_sweep(rows, args.plot)
        written["plot"] = args.plot
    summary = {**speed.summary(), "workers": args.workers or (_cpus() if args.executor != "dask" else None),
               "executor": args.executor, "chunk": chunk, "compiled_loop_runs": compiled,
               "unstable": sum(not row["stable"] for row in rows), **sweep.start_summary(start, results), **written,
               "goal_note": goal_note(speed)}
    if args.json:
        print(common.summary_json({**summary, "table": rows}))
    else:
        common.emit_summary(summary, False, "sweep")
    return 0


def goal_note(speed: sweep.Throughput) -> str:
    """The measured speed against the aggregate goal, and the per-run speed that would reach it."""
    parallel = speed.aggregate_factor / speed.per_run_factor if speed.per_run_factor > 0 else float("nan")
    grid_s = GOAL_SIMULATED_S / speed.aggregate_factor
    return (f"aggregate {speed.aggregate_factor:.1f}x real time ({speed.per_run_factor:.1f}x per run, "
            f"{parallel:.2f} runs at a time): the 162-point grid x 10 s takes {grid_s / 60:.1f} min; "
            f"{AGGREGATE_GOAL:.0f}x aggregate ({GOAL_SIMULATED_S / AGGREGATE_GOAL:.2f} s) needs "
            f"{AGGREGATE_GOAL / max(parallel, 1e-9):.0f}x per run at this parallelism")


def _cpus() -> int:
    import os
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def progress_reporter(started: float, unit: str = "runs") -> Callable[[int, int], None]:
    """``progress(done, total)`` printing :func:`hydrahil.sweep.progress_line` on stderr: updated in
    place on a terminal, else a line per tenth of the work. ``started`` is a ``perf_counter`` time [s]."""
    tty = sys.stderr.isatty()
    shown = [0]

    def report(done: int, total: int) -> None:
        if not tty and done < total and (done - shown[0]) * 10 < total:
            return  # a line per tenth of the sweep off a terminal
        shown[0] = done
        line = sweep.progress_line(done, total, time.perf_counter() - started, unit)
        print(f"\r{line}" if tty else line, end="\n" if (not tty or done == total) else "", file=sys.stderr,
              flush=True)
    return report
