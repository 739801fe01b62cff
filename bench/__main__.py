"""``python -m bench [--quick|--full] [--bus virtual|udp_multicast] [--out DIR]``."""
from __future__ import annotations

import argparse
import contextlib
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

from bench.progress import elapsed, note

DEFAULT_OUT = Path(__file__).resolve().parent / "results"
CHANNEL = "239.74.163.2"
FIFO_PRIORITY = 10
TIMER_SLACK_NS = 1000


@dataclass(frozen=True)
class Plan:
    """Length of each phase."""

    latency_s: float        # plant run of each latency measurement [s]
    echo_count: int         # round trips of each echo baseline
    jitter_s: float         # each plant-alone run, per rate and variant [s]
    lockstep_s: float       # simulated time of each lockstep run [s]
    lockstep_repeat: int
    cost_repeat: int        # timeit repeats
    cost_number: int        # calls per timeit repeat (codec; the plant tick uses half)
    soak_s: float | None    # None: no soak
    soak_interval_s: float

    @classmethod
    def for_mode(cls, mode: str, phase_s: float | None = None) -> Plan:
        """The plan of ``quick`` or ``full`` mode; ``phase_s`` shortens every phase to about that."""
        if mode == "full":
            plan = cls(30.0, 20000, 20.0, 10.0, 3, 15, 2000, 600.0, 10.0)
        else:
            plan = cls(3.0, 2000, 2.0, 2.0, 3, 5, 2000, None, 10.0)
        if phase_s is not None:
            plan = replace(plan, latency_s=phase_s, echo_count=max(50, min(plan.echo_count, int(400 * phase_s))),
                           jitter_s=phase_s, lockstep_s=phase_s, lockstep_repeat=1, cost_repeat=3, cost_number=200,
                           soak_s=None if plan.soak_s is None else 4 * phase_s,
                           soak_interval_s=min(plan.soak_interval_s, phase_s))
        return plan


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m bench", description=(
        "Timing and latency benchmarks of hydrahil: sensor-to-command latency against a raw "
        "python-can echo, plant loop jitter and misses at 1/2/5 kHz, codec and plant cost, "
        "lockstep speed, and (full mode) a 10-minute soak. Writes latest.json, a timestamped "
        "copy and PNG figures."))
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--quick", dest="mode", action="store_const", const="quick",
                      help="a few seconds per phase, no soak, under ~90 s (default)")
    mode.add_argument("--full", dest="mode", action="store_const", const="full",
                      help="longer phases and a 10-minute soak, about 15 minutes")
    parser.set_defaults(mode="quick")
    parser.add_argument("--bus", choices=("virtual", "udp_multicast"), default=None,
                        help="udp_multicast (two processes in a private network namespace; default where "
                             "one can be made) or virtual (one process)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="results folder (default: bench/results)")
    parser.add_argument("--rt-priority", type=int, default=FIFO_PRIORITY, metavar="N",
                        help="SCHED_FIFO priority of the second variant of each phase, 0: none (default: 10)")
    parser.add_argument("--phase-seconds", type=float, default=None, metavar="S",
                        help="shorten every phase to about S seconds (smoke tests)")
    parser.add_argument("--no-plots", dest="plots", action="store_false", help="write no PNG figures")
    return parser.parse_args(argv)


def choose_bus(requested: str | None, notes: list[str]) -> str:
    """The bus to use: udp_multicast where a namespace can be made, else virtual (with a note)."""
    from bench.namespace import unavailable

    if requested == "virtual":
        return "virtual"
    reason = unavailable()
    if reason is None:
        return "udp_multicast"
    if requested == "udp_multicast":
        raise SystemExit(f"error: --bus udp_multicast: {reason}")
    notes.append(f"bus virtual: {reason}")
    return "virtual"


def variants(priority: int, fifo_ok: bool) -> dict:
    """Variant label -> host tuning beyond the CLI defaults (``prepare_realtime`` keywords).

    ``slack`` (timer slack cut to 1 us, default scheduling) only matters to the loop
    alone; the latency phase runs ``default`` and ``fifo``.
    """
    runs = {"default": {}, "slack": {"timer_slack_ns": TIMER_SLACK_NS}}
    if fifo_ok:
        runs["fifo"] = {"fifo_priority": priority}
    return runs


def run_cost(plan: Plan, templates) -> dict:
    from bench.cost import codec_costs, plant_costs
    from bench.lockstep_speed import warm_kernels
    from bench.stages import stage_costs
    from hydrahil.drives import get_drive
    from hydrahil.nodes.factory import load_matrix

    warm_kernels()  # the plant's cost as long runs see it: compiled where numba is
    note("cost: codec per frame, plant per cycle, controller per stage")
    return {"codec": codec_costs(load_matrix(get_drive("valve-cylinder")), plan.cost_repeat, plan.cost_number),
            "plant": plant_costs(plan.cost_repeat, max(1, plan.cost_number // 2)),
            "stages": stage_costs(max(200, plan.cost_number), templates)}


def run_jitter(plan: Plan, runs: dict) -> dict:
    from bench.jitter import RATES_HZ, plant_loop

    results = {}
    for label, tuning in runs.items():
        results[label] = {}
        for rate in RATES_HZ:
            note(f"jitter: plant alone at {rate} Hz, {label}, {plan.jitter_s:g} s")
            results[label][str(rate)] = plant_loop(rate, plan.jitter_s, **tuning)
    return results


def run_latency(plan: Plan, bus: str, netns: str | None, templates, runs: dict, notes: list[str]) -> dict:
    from bench import latency

    if bus != "virtual":
        notes.append("udp_multicast: sensor-to-command latency as percentiles from 'hydrahil plant --json' "
                     "(raw samples stay in the plant process)")
    results = {}
    for label, tuning in runs.items():
        if label == "slack":
            continue
        priority = tuning.get("fifo_priority")
        note(f"latency: {bus}, {label}: echo ({plan.echo_count} round trips), then the nodes")
        if bus == "virtual":
            results[label] = latency.run_virtual(templates, plan.latency_s, plan.echo_count, priority)
        else:
            results[label] = latency.run_udp(netns, CHANNEL, plan.latency_s, plan.echo_count, priority)
    return results


def run_lockstep(plan: Plan, templates) -> dict:
    from bench.lockstep_speed import compiled_factor, lockstep_factor, lockstep_split

    note(f"lockstep: {plan.lockstep_repeat} x {plan.lockstep_s:g} s simulated, then the split per simulated ms, "
         "then the compiled loop")
    return {**lockstep_factor(templates, plan.lockstep_s, plan.lockstep_repeat),
            "split_us_per_ms": lockstep_split(templates, plan.lockstep_s, plan.lockstep_repeat),
            "compiled": compiled_factor(plan.lockstep_s, plan.lockstep_repeat)}


def run_soak(plan: Plan, bus: str, netns: str | None, templates) -> dict:
    from bench import soak

    if plan.soak_s is None:
        return {"skipped": "quick mode"}
    note(f"soak: {plan.soak_s:g} s at 1 kHz on {bus}, sampled every {plan.soak_interval_s:g} s")

    def progress(sample):
        note(f"soak: {sample['t_s']:6.0f} s  RSS {sample['rss_mb']:.1f} MiB  "
             f"plant misses {sample.get('plant_misses')} of {sample.get('plant_cycles')}")

    if bus == "virtual":
        return soak.soak_virtual(templates, plan.soak_s, plan.soak_interval_s, progress)
    return soak.soak_udp(netns, CHANNEL, plan.soak_s, plan.soak_interval_s, progress)


def headline(results: dict) -> dict:
    """The flat figures of the default variant (and of SCHED_FIFO under ``fifo``)."""
    def flat(label):
        lat = results["latency"].get(label)
        jit = results["jitter"].get(label, {}).get("1000")
        if lat is None or jit is None:
            return None
        return {"plant_round_trip_p50_us": lat["plant_round_trip_us"]["p50"], "plant_round_trip_p99_us": lat["plant_round_trip_us"]["p99"],
                "echo_p50_us": lat["echo_us"]["p50"], "echo_p99_us": lat["echo_us"]["p99"],
                "plant_round_trip_to_echo_p50": lat["plant_round_trip_to_echo_p50"], "plant_round_trip_to_echo_p99": lat["plant_round_trip_to_echo_p99"],
                "jitter_p99_us": jit["late_p99_us"], "misses": jit["misses"], "cycles": jit["cycles"],
                "deadlines": jit["deadlines"]}

    figures = flat("default")
    figures["fifo"] = flat("fifo")
    figures.update(lockstep_realtime_factor=results["lockstep"]["realtime_factor"],
                   compiled_lockstep_realtime_factor=results["lockstep"]["compiled"]["compiled"],
                   codec_encode_us=results["cost"]["codec"]["encode_us"],
                   codec_decode_us=results["cost"]["codec"]["decode_us"],
                   plant_step_us=results["cost"]["plant"]["plant_step_us"])
    return figures


def host_summary(results: dict, fifo_verdict: str) -> dict:
    """Which host tunings were in effect, per variant."""
    host = {"fifo_probe": fifo_verdict}
    for label, runs in results["jitter"].items():
        host[label] = next(iter(runs.values()))["host"]
    for label, lat in results["latency"].items():
        host[f"latency_{label}"] = lat["host"]
    return host


def write_plots(results: dict, out: Path) -> list[str]:
    from bench import plots

    written = [plots.plot_latency({f"{results['bus']}, {label}": r for label, r in results["latency"].items()},
                                  out / "latency.png"),
               plots.plot_jitter(results["jitter"], out / "jitter.png")]
    if "series" in results["soak"]:
        written.append(plots.plot_soak(results["soak"], out / "soak.png"))
    return [str(p) for p in written]


def main(argv=None) -> int:
    args = parse_args(argv)
    from bench.machine import fifo_permitted, load_average, machine_info
    from bench.nodes import NodeTemplates
    from bench.report import format_table, write_results

    notes: list[str] = []
    plan = Plan.for_mode(args.mode, args.phase_seconds)
    bus = choose_bus(args.bus, notes)
    fifo_ok, fifo_verdict = fifo_permitted(args.rt_priority)
    if not fifo_ok:
        notes.append(f"SCHED_FIFO variant not run: {fifo_verdict}")
    runs = variants(args.rt_priority, fifo_ok)
    note(f"{args.mode} mode on {bus}; variants: {', '.join(runs)}")
    started = time.time()
    results = {"mode": args.mode, "bus": bus, "started_unix": started,
               "started": time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(started)),
               "machine": machine_info(), "plan": plan.__dict__, "notes": notes}
    templates = NodeTemplates()
    with contextlib.ExitStack() as stack:
        netns = None
        if bus == "udp_multicast":
            from bench.namespace import helpers
            netns = stack.enter_context(helpers().network_namespace("bench"))
            note(f"network namespace {netns} (only lo, multicast routed to it), channel {CHANNEL}")
        results["cost"] = run_cost(plan, templates)
        results["jitter"] = run_jitter(plan, runs)
        results["latency"] = run_latency(plan, bus, netns, templates, runs, notes)
        results["lockstep"] = run_lockstep(plan, templates)
        results["soak"] = run_soak(plan, bus, netns, templates)
    results = {"mode": results["mode"], "bus": results["bus"], **headline(results),
               "host": host_summary(results, fifo_verdict), **results}
    results["machine"]["load_average_end"] = load_average()
    results["wall_s"] = elapsed()
    if args.plots:
        args.out.mkdir(parents=True, exist_ok=True)
        results["plots"] = write_plots(results, args.out)
    latest, stamped = write_results(results, args.out)
    print(format_table(results))
    note(f"wrote {latest} and {stamped.name} in {results['wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
