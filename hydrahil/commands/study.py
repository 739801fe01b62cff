"""``hydrahil study``: what bit rate, controller cycle and resolution cost the loop."""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace

from hydrahil import study, sweep
from hydrahil.commands import SUMMARIES, common
from hydrahil.commands.executor_options import add_executor_arguments, executor
from hydrahil.commands.sweep import progress_reporter
from hydrahil.errors import ConfigError
from hydrahil.run_spec import RANGES, LinkSpec, spec_default


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "study", help=SUMMARIES["study"],
        description="Lockstep runs of the valve-cylinder loop over a modelled CAN link for every "
                    "combination of bit rate, controller cycle and signal resolution (a factor on "
                    "every physical signal's DBC resolution), each compared with the ideal sampled "
                    "loop of the same law: ITSE over CAN / ITSE ideal, overshoot, settling time, "
                    "bus load; unstable points are marked. With --binding the loop runs on that "
                    "DBC, with --fmu (or the binding's [fmu] table) an FMU is the plant, each worker "
                    "instantiating its own and starting every point from one saved state where the "
                    "FMU can save one; the ideal loop stays the valve-cylinder drive's own model.")
    parser.add_argument("--bitrates", type=common.number_list("bitrate"), default=study.BITRATES, metavar="LIST",
                        help=f"bit rates, each {RANGES['bitrate'].text()} (default: 125000,250000,500000,1000000)")
    parser.add_argument("--cycles-ms", type=common.number_list("cycle_s", 1e-3, "ms"), default=study.CYCLES_MS,
                        metavar="LIST", help=f"controller cycles, each {RANGES['cycle_s'].text(1e-3, 'ms')} "
                                             "(default: 0.5,1,2,5,10)")
    parser.add_argument("--resolutions", type=common.number_list("resolution"), default=study.RESOLUTIONS,
                        metavar="LIST", help=f"resolution factors, 1 = the DBC's, each "
                                             f"{RANGES['resolution'].text()} (default: 1,10,100)")
    parser.add_argument("--dbc", action="append", default=None, metavar="FILE",
                        help="CAN matrix meeting the valve-cylinder contract, e.g. "
                             "dbc/valve_cylinder_j1939.dbc; repeat to compare matrices "
                             "(default: the drive's own)")
    parser.add_argument("--binding", default=None, metavar="FILE.toml",
                        help="map the valve cylinder's signals onto the messages of any DBC (as demo --binding)")
    common.add_fmu_arguments(parser)
    parser.add_argument("--law", default=study.LAW, help="control law (default: %(default)s)")
    parser.add_argument("--reference", default=study.REFERENCE, help="reference (default: %(default)s)")
    parser.add_argument("--duration", type=common.in_range("study_duration_s"), default=study.DURATION_S, metavar="S",
                        help=f"simulated seconds per point, {RANGES['study_duration_s'].text()} "
                             "(default: %(default)s)")
    parser.add_argument("--seed", type=common.in_range("seed"), default=spec_default("seed", LinkSpec),
                        help=f"seed of the links, {RANGES['seed'].text()} (default: %(default)s)")
    parser.add_argument("--plot", type=common.output_file, default="hydrahil-study.png", metavar="FILE",
                        help="PNG heat maps (default: %(default)s; 'none' to skip)")
    parser.add_argument("--json", action="store_true", help="print the results as one JSON object")
    add_executor_arguments(parser)
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from hydrahil.controllers.references import parse_reference
    from hydrahil.drives import VALVE_CYLINDER
    from hydrahil.nodes.factory import load_matrix

    parse_reference(args.reference)
    if args.binding is not None:
        refuse_native_only(args)
    base = study.study_spec(args.law, args.reference, args.duration, args.seed, args.binding, args.fmu,
                            args.fmu_solver)
    for cycle_ms in args.cycles_ms:  # refuse what a point would refuse before starting workers
        replace(base, cycle_s=cycle_ms * 1e-3).check_trace(cycle_ms * 1e-3)
    matrices = args.dbc or [None]
    for dbc in matrices:  # a matrix that breaks the contract is refused before starting workers
        if dbc is not None:
            load_matrix(VALVE_CYLINDER, dbc)
    base, start = sweep.saved_start_base(base, [()], lambda line: print(f"warning: {line}", file=sys.stderr))
    points = [study.StudyPoint(int(b), c, r, dbc, base)
              for dbc in matrices for r in args.resolutions for c in args.cycles_ms for b in args.bitrates]
    with executor(args) as pool:   # a process pool forks at its first task: the loop is loaded before
        common.load_compiled_loop([study.point_spec(p) for p in points], "study")
        results = study.run_study(points, executor=pool, progress=progress_reporter(time.perf_counter(), "points"))
    if args.plot.lower() != "none":
        study.plot_study(results, args.plot)
    if args.json:
        print(common.summary_json({"points": [r.row() for r in results]}))
    else:
        print(study.format_table(results))
        unstable = [r for r in results if not r.stable]
        print(f"{len(results)} points, {len(unstable)} unstable" + (f"; plot: {args.plot}" if args.plot != "none" else ""))
        if base.uses_fmu:
            from hydrahil.plants.fmu.start import MODE_TEXT
            print(f"FMU plant {base.fmu_plant_maker.archive.name}: "
                  f"{MODE_TEXT[start.mode] if start is not None else 'every point initialises it'}; "
                  "ITSE ideal is the valve-cylinder drive's own model")
    return 0


def refuse_native_only(args: argparse.Namespace) -> None:
    """A study through a binding varies neither the CAN matrix nor its resolution: the binding names
    its DBC and its signals' scaling (matrix variants are of the drive's own matrix)."""
    if args.dbc:
        raise ConfigError("--dbc chooses one of the drive's own matrices; with --binding the binding names its DBC")
    if any(r != 1.0 for r in args.resolutions):
        raise ConfigError("--resolutions varies the drive's own matrix; with --binding (and an FMU plant) the "
                          "bound DBC's resolution is the only one: give --resolutions 1")
