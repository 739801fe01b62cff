"""Simulated seconds per wall second of the closed loop in lockstep on a 1 Mbit/s modelled link.

``python -m bench.lockstep_speed [--duration S] [--repeat N] [--sweep-points N]`` prints,
from one run of this process: the real-time factor of one lockstep run, of the bus-free
sampled loop of the same plant and law, and of the plant alone on the same commands;
the factor of the same run through the compiled lockstep loop
(:mod:`hydrahil.sim.compiled`, the engine of sweeps and studies) beside the node
engine's on the same spec, with whether their traces and link counters are equal; the
split of a lockstep run's wall time per simulated ms (medians over the repeats) into
driver, link, nodes, codec, law, plant and trace; the node engine's factor on every drive of
the book (:data:`hydrahil.drives.DRIVES`, each with its default law and matrix on the
1 Mbit/s link) against :data:`DRIVE_GOAL_FACTOR`; and the aggregate factor of a sweep
over part of the 162-point grid on 2 worker processes.

The split comes from a second run of each repeat with the parts' entry points wrapped
in timers, each part's time exclusive of the wrapped calls it makes (the timers' own
cost, what the timed run took beyond the plain one, is taken off per wrapped call, split
between callee and caller as on a no-op): plant is the plant's ``advance``,
``sensors`` and ``apply_command``; law its ``step`` and the reference; codec every
``encode`` and the inboxes' ``accept`` (E2E check and decode); trace the rows and
tracking records; link its ``submit`` and ``deliver_through`` (received ``can.Message``
objects included, the nodes' frame handlers it calls excluded); nodes the nodes'
``on_tick`` and ``on_frame`` beyond those (sent ``can.Message`` objects, bookkeeping);
driver what the unwrapped run costs beyond every part (the lockstep loop and the send
closures). ``dispatch`` is driver, nodes and trace together.
"""
from __future__ import annotations

import argparse
import copy
import statistics
import time
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import can

from hydrahil.bus.link import CanLink
from hydrahil.runtime.lockstep import drive_nodes

BITRATE = 1_000_000
#: Parts of a lockstep run's cost, in the order printed; ``dispatch`` is driver, nodes and trace.
PARTS = ("plant", "law", "codec", "link", "dispatch")
#: The finer split of the node engine's cost per simulated ms, in the order printed.
SPLIT_PARTS = ("driver", "link", "nodes", "codec", "law", "plant", "trace")
#: The goal of issue-level speed: simulated seconds per wall second of one lockstep run.
GOAL_FACTOR = 200.0
#: The node engine's goal: simulated seconds per wall second of one lockstep run on the nodes.
NODE_GOAL_FACTOR = 50.0
#: The node engine's goal on every drive of the book (default law and matrix, 1 Mbit/s link).
DRIVE_GOAL_FACTOR = 30.0


def warm_kernels() -> dict:
    """Resolve the valve cylinder's compiled kernel before anything is timed (not after the Python
    calls a kernel makes first); whether it is compiled and its load time [s]."""
    from hydrahil.plants.valve_cylinder import ADVANCE_HELD

    compiled = ADVANCE_HELD.compiled
    return {"compiled": compiled, "load_s": ADVANCE_HELD.compile_s}


def lockstep_factor(templates, duration: float, repeat: int = 3) -> dict:
    """Run plant and controller (1 kHz, CLI defaults) ``repeat`` times for ``duration`` simulated seconds.

    Returns ``realtime_factor`` (``duration`` over the median wall time), the same over
    the median CPU time of this process (less sensitive to other jobs on the host) and
    the wall and CPU times [s]. The plant's kernels are loaded before the first run.
    """
    kernel = warm_kernels()
    walls, cpus, cycles = [], [], 0
    for _ in range(repeat):
        plant, controller = templates.pair()
        link = CanLink(BITRATE)
        t0, c0 = time.perf_counter(), time.process_time()
        stats = drive_nodes({"plant": plant, "controller": controller}, link, duration)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        cycles = stats["plant"].ticks
    wall = statistics.median(walls)
    return {"realtime_factor": duration / wall, "cpu_realtime_factor": duration / statistics.median(cpus),
            "simulated_s": duration, "wall_s": walls, "cpu_s": cpus, "kernel": kernel,
            "plant_cycles": cycles, "bitrate": BITRATE, "wall_us_per_cycle": wall / max(cycles, 1) * 1e6}


class _Timers:
    """Exclusive wall time and call count per part of callables wrapped by :meth:`wrap`.

    A wrapped call's time less the time of the wrapped calls it makes is its part's: a
    node's ``on_tick`` is ``nodes`` without the codec, law, plant, trace and link calls
    inside it. ``children[part]`` counts the wrapped calls made from inside ``part``.
    """

    def __init__(self):
        self.seconds: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self.children: dict[str, int] = defaultdict(int)
        self._stack: list[list] = []  # per open call: [time of wrapped calls inside it, their number]

    def wrap(self, part: str, fn):
        clock, seconds, calls, children, stack = (time.perf_counter, self.seconds, self.calls, self.children,
                                                  self._stack)

        def timed(*args):
            inner = [0.0, 0]
            stack.append(inner)
            start = clock()
            try:
                return fn(*args)
            finally:
                elapsed = clock() - start
                stack.pop()
                seconds[part] += elapsed - inner[0]
                calls[part] += 1
                children[part] += inner[1]
                if stack:
                    stack[-1][0] += elapsed
                    stack[-1][1] += 1
        return timed


def _timer_bias_s(number: int = 20000) -> tuple[float, float]:
    """What a wrapped no-op adds [s per call]: inside its own timer, and to the part that calls it."""
    timers = _Timers()
    noop = timers.wrap("noop", lambda *args: None)

    def calls_noop(n):
        for _ in range(n):
            noop(1, 2)

    def calls_nothing(n):
        for _ in range(n):
            pass

    outer = timers.wrap("outer", calls_noop)
    bare = timers.wrap("bare", calls_nothing)
    outer(number)
    bare(number)
    inside = timers.seconds["noop"] / number
    return inside, max(0.0, (timers.seconds["outer"] - timers.seconds["bare"]) / number)


def _instrument(plant_node, controller_node, link, timers: _Timers) -> None:
    """Wrap the entry points of each part on these instances (the classes stay untouched).

    The lockstep driver (``run_lockstep``'s loop and the send closures) is not wrapped:
    it is what the plain run costs beyond every wrapped part.
    """
    plant = plant_node.plant
    for name in ("advance", "sensors", "apply_command"):
        setattr(plant, name, timers.wrap("plant", getattr(plant, name)))
    controller_node.law.step = timers.wrap("law", controller_node.law.step)
    controller_node.reference = timers.wrap("law", controller_node.reference)
    for node in (plant_node, controller_node):
        for codec in node.tx:
            codec.encode = timers.wrap("codec", codec.encode)
        node.inbox.accept = timers.wrap("codec", node.inbox.accept)
        node.on_tick = timers.wrap("nodes", node.on_tick)
        node.on_frame = timers.wrap("nodes", node.on_frame)
    plant_node.trace.append = timers.wrap("trace", plant_node.trace.append)
    plant_node.held_commands = timers.wrap("trace", plant_node.held_commands)
    plant_node._output_values = timers.wrap("trace", plant_node._output_values)
    controller_node.record_step = timers.wrap("trace", controller_node.record_step)
    link.submit = timers.wrap("link", link.submit)
    link.deliver_through = timers.wrap("link", link.deliver_through)


def _message_cost_s(number: int = 20000) -> float:
    """Cost of one received ``can.Message`` as the link builds it [s]."""
    start = time.perf_counter()
    for _ in range(number):
        can.Message(timestamp=0.0, arbitration_id=0x100, is_extended_id=False, is_remote_frame=False,
                    channel=None, dlc=8, data=b"\0" * 8, is_fd=False, is_rx=True, bitrate_switch=False,
                    error_state_indicator=False)
    return (time.perf_counter() - start) / number


def lockstep_split(templates, duration: float, repeat: int = 3) -> dict:
    """Wall time of one lockstep run per simulated ms by part [us], medians over ``repeat``.

    Each repeat runs the loop plainly (``total``) and once more with the parts timed
    (:data:`PARTS`; ``dispatch`` is driver, nodes and trace together, what the run
    costs beyond plant, law, codec and link).
    """
    warm_kernels()
    inside, outside = _timer_bias_s()
    inside_share = inside / (inside + outside) if inside + outside > 0 else 0.5
    per_ms = 1e6 / (duration * 1e3)
    runs = []
    for _ in range(repeat):
        plant, controller = templates.pair()
        t0 = time.perf_counter()
        drive_nodes({"plant": plant, "controller": controller}, CanLink(BITRATE), duration)
        total = time.perf_counter() - t0
        plant, controller = templates.pair()
        link, timers = CanLink(BITRATE), _Timers()
        _instrument(plant, controller, link, timers)
        t0 = time.perf_counter()
        drive_nodes({"plant": plant, "controller": controller}, link, duration)
        timed = time.perf_counter() - t0
        # the timers' cost per wrapped call, from this run: part of it inside the call's own
        # timer, the rest in its caller's (split as on a no-op)
        calls = sum(timers.calls.values())
        per_call = max(0.0, timed - total) / calls if calls else 0.0
        parts = {part: max(0.0, timers.seconds[part] - per_call * (inside_share * timers.calls[part]
                                                                   + (1 - inside_share) * timers.children[part]))
                 for part in SPLIT_PARTS if part != "driver"}
        parts["driver"] = max(0.0, total - sum(parts.values()))
        parts["dispatch"] = parts["driver"] + parts["nodes"] + parts["trace"]
        frames = plant.frames_sent + controller.frames_sent
        runs.append({"total": total * per_ms, **{k: v * per_ms for k, v in parts.items()},
                     "messages_per_ms": 2 * frames / (duration * 1e3)})
    split = {key: statistics.median(run[key] for run in runs) for key in runs[0]}
    split["message_us_each"] = _message_cost_s() * 1e6
    split["repeat"] = repeat
    return split


def compiled_factor(duration: float, repeat: int = 3) -> dict:
    """Real-time factors of one lockstep run of the CLI-default spec on the 1 Mbit/s link through the
    compiled loop and through the nodes, medians over ``repeat``, and whether the two agree.

    ``compiled`` is None with ``reason`` when the compiled loop does not run the spec
    (numba missing, ``HYDRAHIL_JIT=0``); ``load_s`` is its first run (compiling or
    loading the cached machine code) [s].
    """
    from bench.nodes import MODEL, REFERENCE
    from hydrahil.lockstep_run import run_lockstep
    from hydrahil.run_spec import LinkSpec, RunSpec
    from hydrahil.sim.compiled.plan import compiled_plan
    from hydrahil.sim.compiled.run import run_compiled

    spec = RunSpec(model=MODEL, reference=REFERENCE, duration_s=duration, clock="virtual", link=LinkSpec(BITRATE))
    warm_kernels()
    t0 = time.perf_counter()
    plan = compiled_plan(spec)
    first = None if isinstance(plan, str) else run_compiled(spec)
    load = time.perf_counter() - t0
    node_walls, compiled_walls = [], []
    for _ in range(repeat):
        # a fresh spec per run: the cached matrix of one spec keeps its E2E counters from run to run
        nodes = run_lockstep(replace(spec), compiled=False)
        node_walls.append(nodes.wall_s)
        if first is not None:
            compiled_walls.append(run_compiled(spec).wall_s)
    result = {"node_factor": duration / statistics.median(node_walls), "simulated_s": duration}
    if first is None:
        reason = plan if isinstance(plan, str) else "the compiled loop is not available (numba missing or HYDRAHIL_JIT=0)"
        return {**result, "compiled": None, "reason": reason}
    import numpy as np

    equal = (np.array_equal(nodes.controller.trace.to_numpy(), first.controller.trace.to_numpy())
             and (nodes.link.dropped, nodes.link.corrupted, nodes.link.tx_overflow, nodes.link.busy_time_s)
             == (first.link.dropped, first.link.corrupted, first.link.tx_overflow, first.link.busy_time_s))
    return {**result, "compiled": duration / statistics.median(compiled_walls), "load_s": load, "equal": equal,
            "compiled_wall_s": compiled_walls}


def drive_factors(duration: float, repeat: int = 3) -> dict[str, dict]:
    """The node engine's real-time factor on every drive of the book, medians over ``repeat``.

    Each drive runs its default law and matrix on the 1 Mbit/s link
    (``run_lockstep(spec, compiled=False)``) for ``duration`` simulated seconds, its
    plant's kernels resolved before the first run (as a long run has them). Per drive
    name: ``factor``, ``us_per_ms`` (wall time per simulated ms [us]) and ``wall_s``.
    """
    from hydrahil.drives import DRIVES
    from hydrahil.jit import resolve_kernels
    from hydrahil.lockstep_run import run_lockstep
    from hydrahil.run_spec import LinkSpec, RunSpec

    result = {}
    for name in DRIVES:
        spec = RunSpec(model=name, duration_s=duration, clock="virtual", link=LinkSpec(BITRATE))
        spec.drive.make_plant(params={}, x0=0.0)  # defines the plant's kernels
        resolve_kernels()
        # a fresh spec per run: the cached matrix of one spec keeps its E2E counters from run to run
        walls = [run_lockstep(replace(spec), compiled=False).wall_s for _ in range(repeat)]
        wall = statistics.median(walls)
        result[name] = {"factor": duration / wall, "us_per_ms": wall / duration * 1e3, "wall_s": walls}
    return result


def format_drive_table(drives: dict[str, dict], goal: float = DRIVE_GOAL_FACTOR) -> list[str]:
    """:func:`drive_factors` as a table: one line per drive, its factor against ``goal``."""
    width = max(len(name) for name in drives)
    lines = [f"node engine per drive (default law and matrix, {BITRATE // 1000} kbit/s link), goal {goal:g}x:",
             f"  {'drive':<{width}}  {'factor':>7}  {'us/ms':>7}  {'of goal':>7}"]
    for name, figures in drives.items():
        factor = figures["factor"]
        lines.append(f"  {name:<{width}}  {factor:6.1f}x  {figures['us_per_ms']:7.1f}  {factor / goal:6.2f}x  "
                     + ("meets" if factor >= goal else "misses"))
    return lines


def sampled_and_plant_factors(templates, duration: float, repeat: int = 3) -> dict:
    """Real-time factors of the bus-free sampled loop (the nodes' timing, exact signals) and of
    the plant alone on the commands that loop computed, medians over ``repeat``."""
    from hydrahil.sim.drive_loop import run_sampled_loop

    spec = templates.spec
    law, reference = templates.controller().law, templates.controller().reference
    loop_walls, plant_walls = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        run = run_sampled_loop(spec.drive.make_plant(params={}, x0=0.0), copy.deepcopy(law), reference, duration,
                               delay_cycles=1, advance_first=True)
        loop_walls.append(time.perf_counter() - t0)
        commands = [dict(zip(run.command, values, strict=False)) for values in zip(*run.command.values(), strict=False)]
        plant = spec.drive.make_plant(params={}, x0=0.0)
        cycle = law.cycle_s
        t0 = time.perf_counter()
        plant.fail_safe()
        plant.advance(cycle)
        for k in range(len(commands)):
            if k:  # one cycle of delay, as in the loop
                plant.apply_command(commands[k - 1])
            plant.advance(cycle)
        plant_walls.append(time.perf_counter() - t0)
    return {"sampled_loop_factor": duration / statistics.median(loop_walls),
            "plant_alone_factor": duration / statistics.median(plant_walls)}


def sweep_factor(points: int, duration: float, workers: int = 2) -> dict:
    """Aggregate factor of a sweep over the first ``points`` of the 162-point grid, ``workers`` processes.

    Wall time from submitting the first run to the last result, worker start-up included.
    """
    from hydrahil.sweep import grid_parameter_sets, run_sweep, sweep_runs, throughput

    runs = sweep_runs(grid_parameter_sets()[:points], [()], [BITRATE], [None], 1, root_seed=0,
                      duration_s=duration)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(workers) as pool:
        results = run_sweep(runs, pool, chunk=max(1, points // (2 * workers)))
    speed = throughput(results, time.perf_counter() - t0)
    return {**speed.summary(), "workers": workers, "points": points}


def speed_report(templates, duration: float = 2.0, repeat: int = 3, sweep_points: int = 8,
                 sweep_duration: float = 10.0) -> dict:
    """Everything :func:`main` prints, measured one after another in this process."""
    result = {"lockstep": lockstep_factor(templates, duration, repeat)}
    result.update(sampled_and_plant_factors(templates, duration, repeat))
    result["split_us_per_ms"] = lockstep_split(templates, duration, repeat)
    result["compiled"] = compiled_factor(duration, repeat)
    result["drives"] = drive_factors(duration, repeat)
    result["sweep"] = sweep_factor(sweep_points, sweep_duration) if sweep_points else None
    return result


def goal_note(split: dict, goal: float = GOAL_FACTOR, parts=PARTS) -> str:
    """What each part would need for ``goal`` x real time (its share of the budget per simulated ms)."""
    budget = 1e3 / goal
    shares = ", ".join(f"{part} {split[part]:.1f} us ({split[part] / budget:.1f}x the whole budget)"
                       for part in parts)
    return (f"{goal:g}x real time leaves {budget:.1f} us per simulated ms for everything; "
            f"the node engine takes {split['total']:.1f} us: {shares}")


def format_speed(result: dict) -> str:
    """The report as lines of text."""
    lock, split = result["lockstep"], result["split_us_per_ms"]
    kernel = lock["kernel"]
    path = (f"compiled (numba, loaded in {kernel['load_s']:.2f} s)" if kernel["compiled"]
            else "Python (numba missing or HYDRAHIL_JIT=0)")
    lines = [f"plant kernels: {path}",
             f"real-time factor, side by side: lockstep {lock['realtime_factor']:.1f}x  "
             f"sampled loop (no bus) {result['sampled_loop_factor']:.1f}x  "
             f"plant alone {result['plant_alone_factor']:.1f}x",
             f"lockstep per simulated ms [us] (median of {split['repeat']}): total {split['total']:.1f}  "
             + "  ".join(f"{part} {split[part]:.1f}" for part in PARTS),
             "node engine per simulated ms [us]: "
             + "  ".join(f"{part} {split[part]:.1f}" for part in SPLIT_PARTS)
             + " (dispatch = driver + nodes + trace)",
             f"  can.Message objects: {split['messages_per_ms']:.1f} per ms at {split['message_us_each']:.2f} us "
             "each (in nodes and link)"]
    c = result.get("compiled")
    if c is not None and c["compiled"] is None:
        lines.append(f"compiled lockstep loop: not run ({c['reason']}); node engine {c['node_factor']:.1f}x")
    elif c is not None:
        lines.append(f"compiled lockstep loop (sweeps, studies): {c['compiled']:.1f}x real time against the node "
                     f"engine's {c['node_factor']:.1f}x on the same spec ({c['compiled'] / c['node_factor']:.0f}x "
                     f"faster; first run {c['load_s']:.2f} s); trace and link counters equal: "
                     f"{'yes' if c['equal'] else 'NO'}")
    if result.get("drives"):
        lines += format_drive_table(result["drives"])
    if result.get("sweep"):
        s = result["sweep"]
        lines.append(f"sweep: {s['runs']} grid points x {s['simulated_s'] / s['runs']:g} s on {s['workers']} "
                     f"processes: aggregate {s['aggregate_realtime_factor']:.1f}x, per run "
                     f"{s['per_run_realtime_factor']:.1f}x ({s['wall_s']:.1f} s wall)")
    lines.append(goal_note(split, NODE_GOAL_FACTOR, SPLIT_PARTS))
    node_factor = 1e3 / split["total"]
    lines.append(f"the node engine {'meets' if node_factor >= NODE_GOAL_FACTOR else 'misses'} it: "
                 f"{split['total']:.1f} us per simulated ms, {node_factor / NODE_GOAL_FACTOR:.2f}x the goal")
    lines.append(goal_note(split))
    if c is not None and c["compiled"] is not None:
        verdict = "meets" if c["compiled"] >= GOAL_FACTOR else "misses"
        lines.append(f"the compiled loop {verdict} it: {1e3 / c['compiled']:.1f} us per simulated ms, "
                     f"{c['compiled'] / GOAL_FACTOR:.2f}x the goal")
    return "\n".join(lines)


def main(argv=None) -> int:
    from bench.nodes import NodeTemplates

    parser = argparse.ArgumentParser(prog="python -m bench.lockstep_speed", description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run (default 2)")
    parser.add_argument("--repeat", type=int, default=3, help="repeats; medians are printed (default 3)")
    parser.add_argument("--sweep-points", type=int, default=8, help="grid points of the sweep, 0: none (default 8)")
    parser.add_argument("--sweep-duration", type=float, default=10.0,
                        help="simulated seconds per sweep run (default 10, as the grid study)")
    args = parser.parse_args(argv)
    print(format_speed(speed_report(NodeTemplates(), args.duration, args.repeat, args.sweep_points,
                                    args.sweep_duration)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
