"""``hydrahil tune``: robust-stability check and gain searches (SCA, PSO)."""
from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from hydrahil.commands import SUMMARIES, common
from hydrahil.commands.executor_options import add_executor_arguments, executor
from hydrahil.errors import ConfigError
from hydrahil.run_spec import RANGES

if TYPE_CHECKING:   # the searches load with their subcommand
    from hydrahil.controllers.base import GainSpace
    from hydrahil.gain_search import LawGainObjective, PrintedGainObjective
    from hydrahil.tuning.population import SearchResult

DESCRIPTION = """Robust-stability check of the chapter-1 printed law over the uncertainty
grid (tune check), and the gain searches of the book: the sine-cosine algorithm of
chapter 1 (tune sca) and the particle swarm of chapter 3 (tune pso), seeded, with the
candidates evaluated in parallel on the ideal loop (default) or in lockstep over CAN.
Each search prints the tuned gains next to the printed ones, with both costs."""


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("tune", help=SUMMARIES["tune"],
                                   description=DESCRIPTION)
    actions = parser.add_subparsers(dest="action", metavar="ACTION", required=True)

    check = actions.add_parser(
        "check", help="printed law: Hurwitz (or sampled radius) over the grid",
        description="Robust-stability check of the chapter-1 printed law (robust-pi-printed) with a printed "
                    "gain set over the valve cylinder's 162-point uncertainty grid: the largest real part "
                    "of the closed loop's eigenvalues in continuous time, or with --dt the largest "
                    "spectral radius of the loop sampled at that period with one cycle of delay. Prints "
                    "the verdict, the worst grid point and how many points are unstable.")
    check.add_argument("--law", default="robust-pi-printed", choices=("robust-pi-printed",),
                       help="law checked (default: %(default)s)")
    check.add_argument("--gains", default="eq39", metavar="SET",
                       help="printed gain set of the law (default: %(default)s)")
    check.add_argument("--dt", type=common.in_range("cycle_s"), default=None, metavar="SECONDS",
                       help=f"check the law sampled at this period with one cycle of delay, "
                            f"{RANGES['cycle_s'].text()} (default: continuous time)")
    check.add_argument("--json", action="store_true", help="print the verdict as one JSON object")
    check.set_defaults(run=run_check)

    sca = actions.add_parser(
        "sca", help="sine-cosine algorithm (chapter 1)",
        description="Search the gains of a law with the sine-cosine algorithm of chapter 1 (default: "
                    "robust-pi-printed's K1, K2 on the valve cylinder's grid, ITSE), seeded, the "
                    "candidates evaluated in parallel. Prints the tuned gains next to the printed ones "
                    "with both costs, and a warning naming every gain that ended on a search bound.")
    _search_arguments(sca, "robust-pi-printed", "valve-cylinder", "itse", agents=10, iterations=29)
    sca.set_defaults(run=run_search, algorithm="sca")

    pso = actions.add_parser(
        "pso", help="particle swarm optimisation (chapter 3)",
        description="Search the gains of a law with the particle swarm of chapter 3 (default: the fuzzy "
                    "sliding-mode law on the identified plant, summed absolute error), seeded, the "
                    "candidates evaluated in parallel on the ideal loop or in lockstep over CAN. Prints "
                    "the tuned gains next to the printed ones with both costs, and a warning naming "
                    "every gain that ended on a search bound.")
    _search_arguments(pso, "fsmc", "identified", "sum-abs", agents=20, iterations=50)
    pso.set_defaults(run=run_search, algorithm="pso")


def _search_arguments(parser: argparse.ArgumentParser, law: str, model: str, cost: str, agents: int, iterations: int) -> None:
    from hydrahil.drives import DRIVES
    from hydrahil.gain_search import EVALUATIONS, TRAJECTORIES
    from hydrahil.tuning.costs import AGGREGATES, COSTS

    parser.add_argument("--model", default=model, choices=tuple(DRIVES),
                        help="drive (default: %(default)s)")
    parser.add_argument("--law", default=law, help="law whose gains are searched (default: %(default)s)")
    parser.add_argument("--agents", "--swarm", dest="agents", type=common.in_range("count"), default=agents,
                        metavar="N", help=f"population size, {RANGES['count'].text()} (default: %(default)s)")
    parser.add_argument("--iterations", type=common.in_range("count"), default=iterations, metavar="N",
                        help=f"iterations, {RANGES['count'].text()} (default: %(default)s)")
    parser.add_argument("--seed", type=common.in_range("seed"), default=0,
                        help=f"seed of the search, {RANGES['seed'].text()} (default: 0)")
    parser.add_argument("--cost", default=cost, choices=sorted(COSTS), help="cost (default: %(default)s)")
    parser.add_argument("--aggregate", default="mean", choices=sorted(AGGREGATES),
                        help="combination over the grid points (robust-pi-printed; default: mean)")
    parser.add_argument("--points", default="grid", choices=("grid", "nominal"),
                        help="plants of robust-pi-printed: 162-point grid or nominal (default: grid)")
    parser.add_argument("--evaluate", default=None, choices=EVALUATIONS,
                        help="linear (robust-pi-printed only), ideal or lockstep over CAN at 1 Mbit/s "
                             "(default: linear for robust-pi-printed, else ideal)")
    parser.add_argument("--trajectory", default="chaotic",
                        help=f"reference of a law's run: {', '.join(TRAJECTORIES)} or any reference form "
                             "(default: chaotic)")
    parser.add_argument("--duration", type=common.in_range("study_duration_s"), default=1.0, metavar="S",
                        help=f"length of a law's run, {RANGES['study_duration_s'].text()} (default: 1 s)")
    add_executor_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print the result as one JSON object")


def check_verdict(gains: str, dt: float | None) -> dict:
    """Robust-stability verdict of the printed law over the operating points."""
    from hydrahil.controllers.robust_pi import PRINTED_GAINS
    from hydrahil.tuning.robustness import continuous_robustness, printed_sampled_gains, sampled_robustness

    k1, k2 = PRINTED_GAINS[gains]
    verdict = {"law": "robust-pi-printed", "gains": gains, "K1": list(k1), "K2": k2}
    if dt is None:
        check = continuous_robustness(k1, k2)
        verdict.update(mode="continuous", stable=check.stable, worst_point=check.worst_point,
                       worst_real_part=check.worst_real_part, points=len(check.points),
                       unstable_points=int(np.sum(check.real_parts >= 0.0)))
    else:
        sampled = sampled_robustness(printed_sampled_gains(k1, k2, dt), delay_cycles=1)
        verdict.update(mode="sampled", dt_s=dt, delay_cycles=1, stable=sampled.stable,
                       worst_point=sampled.worst_point, worst_radius=sampled.worst_radius,
                       points=len(sampled.points), unstable_points=int(np.sum(sampled.radii >= 1.0)))
    return verdict


def run_check(args: argparse.Namespace) -> int:
    from hydrahil.controllers.robust_pi import RobustPIPrinted

    if args.gains not in RobustPIPrinted.printed_gain_sets:
        raise ConfigError(f"gains {args.gains!r} are not a printed gain set of law {args.law} "
                          f"(choose from: {', '.join(RobustPIPrinted.printed_gain_sets)})")
    common.emit_summary(check_verdict(args.gains, args.dt), args.json, "tune check")
    return 0


def search_problem(args: argparse.Namespace) -> tuple[PrintedGainObjective | LawGainObjective, GainSpace]:
    """``(objective, space)`` for the flags."""
    from hydrahil.gain_search import LawGainObjective, PrintedGainObjective, gain_space, searchable_laws

    space = gain_space(args.model, args.law)
    if space is None:
        known = ", ".join(f"--model {m} --law {law}" for m, law in searchable_laws())
        raise ConfigError(f"no gain search for --model {args.model} --law {args.law}; choose {known}")
    if args.law == "robust-pi-printed":
        objective = PrintedGainObjective(cost=args.cost, aggregate=args.aggregate,
                                         evaluation=args.evaluate or "linear", points=args.points)
        return objective, space
    if args.evaluate == "linear":
        raise ConfigError("--evaluate linear is for robust-pi-printed only")
    return LawGainObjective(args.model, args.law, space.names, args.trajectory, args.duration,
                            args.cost, args.evaluate or "ideal"), space


def _progress(name: str) -> Callable[[int, int, float], None]:
    """``progress(iteration, iterations, best_cost)``: one line per iteration on stderr, with the ETA."""
    from hydrahil.sweep import progress_line

    start = time.perf_counter()

    def report(iteration: int, iterations: int, best: float) -> None:
        line = progress_line(iteration, iterations, time.perf_counter() - start, "iterations")
        print(f"{name} {line}  best {best:.6g}", file=sys.stderr, flush=True)
    return report


def run_search(args: argparse.Namespace) -> int:
    from hydrahil.tuning.pso import particle_swarm
    from hydrahil.tuning.sca import sine_cosine

    objective, space = search_problem(args)
    start = next(iter(space.printed.values()))
    wall = time.perf_counter()
    with executor(args) as pool:   # a process pool forks at its first task: the loop is loaded before
        if getattr(objective, "evaluation", None) == "lockstep":
            from hydrahil.run_spec import RunSpec
            common.load_compiled_loop([RunSpec(model=args.model, law=args.law, duration_s=1.0, clock="virtual")],
                                      f"tune {args.algorithm}")
        print(f"{args.algorithm}: {args.agents} candidates x {args.iterations} iterations, evaluated "
              f"{getattr(objective, 'evaluation', 'ideal')}; a line per iteration", file=sys.stderr, flush=True)
        search = sine_cosine if args.algorithm == "sca" else particle_swarm
        size = {"agents": args.agents} if args.algorithm == "sca" else {"swarm": args.agents}
        result = search(objective, space.low, space.high, iterations=args.iterations, seed=args.seed,
                        start=start, executor=pool, progress=_progress(args.algorithm), **size)
        printed_costs = dict(zip(space.printed, pool.map(objective, [np.array(v) for v in space.printed.values()]), strict=False))
    from hydrahil.gain_search import bound_warning

    summary = search_summary(args, objective, space, result, printed_costs, time.perf_counter() - wall)
    common.emit_summary(summary, args.json, f"tune {args.algorithm}")
    warning = bound_warning(space, result.best)
    if warning is not None:
        print(f"warning: {warning}", file=sys.stderr)
    return 0


def search_summary(args: argparse.Namespace, objective: PrintedGainObjective | LawGainObjective, space: GainSpace,
                   result: SearchResult, printed_costs: dict[str, float], wall_s: float) -> dict:
    """Tuned gains next to the printed ones, with their costs."""
    def named(values):
        if args.law == "robust-pi-printed":
            k1, k2 = objective.gains(values)
            return dict(zip(space.names, (*k1, k2), strict=False))
        return dict(zip(space.names, (float(v) for v in values), strict=False))

    return {"algorithm": args.algorithm, "model": args.model, "law": args.law, "seed": args.seed,
            "population": args.agents, "iterations": args.iterations, "cost": args.cost,
            "evaluation": getattr(objective, "evaluation", None),
            "trajectory": None if args.law == "robust-pi-printed" else args.trajectory,
            "gains_tuned": named(result.best), "cost_tuned": result.best_cost,
            **{f"gains_{name}": named(v) for name, v in space.printed.items()},
            **{f"cost_{name}": float(c) for name, c in printed_costs.items()},
            "history": result.history, "evaluations": result.evaluations, "wall_s": wall_s}
