"""A 200-message rest bus at its cycle times beside the plant, in real time.

``python -m bench.restbus [--messages 200] [--duration 5] [--rounds 2] [--json]`` writes a
DBC of ``--messages`` 8-byte messages over 8 sending nodes, cycles 10 to 1000 ms (a
vehicle matrix's mix, :data:`CYCLES_MS`), four 16-bit signals each with a ``GenSigStartValue``, and runs
the valve cylinder's plant and controller on the in-process virtual bus (one thread
each) for ``--duration`` seconds, alone and beside the rest bus's nodes, alternating
``--rounds`` times so that both see the same host. Prints the plant's tick lateness
p50/p99 [us] of each (and their ratio), the rest bus's frames, and the bus load of
the frames sent (worst-case stuffing) at 1 Mbit/s.
"""
from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from hydrahil.bus.node import DurationStore
from hydrahil.nodes.factory import build_controller_node, build_plant_node
from hydrahil.restbus.build import RestBus, build_rest_bus
from hydrahil.restbus.setup import run_nodes_of
from hydrahil.runtime.inprocess import run_nodes

#: Message cycles [ms], one entry per message of every 20: mostly 100 and 200 ms, a few fast
#: ones (2960 frames/s for 200 messages, 47 % of 1 Mbit/s at worst-case stuffing).
CYCLES_MS = (10, 20, 50, 50, *(100,) * 8, *(200,) * 4, 500, 500, 1000, 1000)
SENDERS = tuple(f"NODE{k}" for k in range(8))
BITRATES = (1_000_000,)


def rest_bus_dbc(messages: int) -> str:
    """DBC text of ``messages`` cyclic messages (extended IDs from 0x18FF0000, clear of the plant's)."""
    lines = ['VERSION ""', "", "NS_ :", "", "BS_:", "", f"BU_: {' '.join(SENDERS)} ECU", ""]
    attributes = []
    for k in range(messages):
        frame_id = 0x18FF0000 + k
        name = f"Rest{k:03d}"
        lines.append(f"BO_ {frame_id | 0x80000000} {name}: 8 {SENDERS[k % len(SENDERS)]}")
        for s in range(4):
            lines.append(f' SG_ {name}_S{s} : {16 * s}|16@1+ (0.1,-100) [-100|6453.5] "" ECU')
            attributes.append(f'BA_ "GenSigStartValue" SG_ {frame_id | 0x80000000} {name}_S{s} {1000 + k + s};')
        attributes.append(f'BA_ "GenMsgCycleTime" BO_ {frame_id | 0x80000000} {CYCLES_MS[k % len(CYCLES_MS)]};')
        lines.append("")
    lines += ['BA_DEF_ BO_ "GenMsgCycleTime" INT 0 65535;', 'BA_DEF_ SG_ "GenSigStartValue" INT 0 65535;',
              'BA_DEF_ BO_ "GenMsgSendType" ENUM "Cyclic","NoMsgSendType";',
              'BA_DEF_DEF_ "GenMsgCycleTime" 0;', 'BA_DEF_DEF_ "GenSigStartValue" 0;',
              'BA_DEF_DEF_ "GenMsgSendType" "Cyclic";', *attributes, ""]
    return "\n".join(lines)


def _lateness_us(store: DurationStore) -> dict:
    return store.percentiles_us((50, 99)) if hasattr(store, "percentiles_us") else \
        {f"p{p}": float(np.percentile(np.asarray(store) * 1e6, p)) for p in (50, 99)}


def one_run(duration_s: float, rest: RestBus | None, one_thread: bool = True) -> dict:
    """Plant and controller (and ``rest``'s nodes: in one thread, or one each) for ``duration_s`` [s]:
    the plant's lateness and the bits sent."""
    plant, controller = build_plant_node(record=False), build_controller_node(record=False)
    nodes = {"controller": controller, "plant": plant, **({} if rest is None else run_nodes_of(rest, one_thread))}
    stats = run_nodes(nodes, duration_s, logged="plant")
    bits = sum(node.bits_sent for node in nodes.values())
    rest_bits = 0 if rest is None else sum(node.bits_sent for node in rest.nodes.values())
    return {"lateness_us": _lateness_us(stats["plant"].lateness), "plant_ticks": stats["plant"].ticks,
            "plant_skipped": stats["plant"].skipped, "bits_per_s": bits / duration_s,
            "rest_bits_per_s": rest_bits / duration_s,
            "rest_frames": 0 if rest is None else sum(node.frames_sent for node in rest.nodes.values())}


def measure(messages: int, duration_s: float, rounds: int) -> dict:
    """Alternating runs alone and beside a rest bus of ``messages`` messages; the figures of each."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "rest_bus_bench.dbc"
        path.write_text(rest_bus_dbc(messages))
        runs: dict[str, list] = {"alone": [], "beside": []}
        for _ in range(rounds):
            runs["alone"].append(one_run(duration_s, None))
            rest = build_rest_bus(path)
            runs["beside"].append(one_run(duration_s, rest))
    result: dict = {"messages": messages, "nodes": len(rest.nodes), "duration_s": duration_s, "rounds": rounds}
    for name, made in runs.items():
        result[name] = {
            "plant_late_p50_us": float(np.median([r["lateness_us"]["p50"] for r in made])),
            "plant_late_p99_us": float(np.median([r["lateness_us"]["p99"] for r in made])),
            "plant_skipped": sum(r["plant_skipped"] for r in made),
            "bus_load": {f"{b // 1000} kbit/s": float(np.mean([r["bits_per_s"] for r in made])) / b for b in BITRATES},
        }
    result["rest_frames_per_s"] = float(np.mean([r["rest_frames"] for r in runs["beside"]])) / duration_s
    result["rest_bus_load_1mbit"] = float(np.mean([r["rest_bits_per_s"] for r in runs["beside"]])) / BITRATES[0]
    result["p50_ratio"] = result["beside"]["plant_late_p50_us"] / result["alone"]["plant_late_p50_us"]
    result["p99_ratio"] = result["beside"]["plant_late_p99_us"] / result["alone"]["plant_late_p99_us"]
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.restbus", description=__doc__.split("\n\n")[0])
    parser.add_argument("--messages", type=int, default=200)
    parser.add_argument("--duration", type=float, default=5.0, help="each run [s] (default: %(default)s)")
    parser.add_argument("--rounds", type=int, default=2, help="runs alone and beside, alternating")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    result = measure(args.messages, args.duration, args.rounds)
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    print(f"rest bus: {result['messages']} messages on {result['nodes']} nodes, "
          f"{result['rest_frames_per_s']:.0f} frames/s, {result['rest_bus_load_1mbit'] * 100:.1f} % of 1 Mbit/s; "
          f"{args.rounds} x {args.duration:g} s each way")
    for name in ("alone", "beside"):
        run = result[name]
        loads = ", ".join(f"{load * 100:.1f} % of {rate}" for rate, load in run["bus_load"].items())
        print(f"  plant {name:<6}  tick late p50 {run['plant_late_p50_us']:7.1f} us  p99 {run['plant_late_p99_us']:7.1f} us"
              f"  skipped {run['plant_skipped']}  bus load {loads}")
    print(f"  ratio beside/alone: p50 {result['p50_ratio']:.2f}, p99 {result['p99_ratio']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
