"""``python -m bench.excavator [--seconds S] [--json FILE]``: where the lockstep time of the emulated
excavator goes.

The emulated machine (:func:`hydrahil.machine.emulator.build_machine_emulator`: hydraulics
at 1 ms, four valve sections, pump controller, four position sensors, pressure sensors)
runs in lockstep on a modelled 250 kbit/s link beside a scripted section commander (a
digging-like cycle of the four sections). Every node's ``on_tick`` and ``on_frame`` is
timed; what is left of the wall time is the driver and the link (arbitration, frame
timing, delivery). Figures are CPU microseconds per simulated millisecond, one run.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

from bench.machine import machine_info
from hydrahil.bus.link import CanLink
from hydrahil.machine.emulator import build_machine_emulator
from hydrahil.machine.emulator_commander import SectionCommander
from hydrahil.runtime.lockstep import drive_nodes

#: (from [s], section, signed flow [%]) of one 4 s cycle: dig, lift and swing, dump, swing back.
CYCLE = ((0.0, 1, 80.0), (0.0, 2, 60.0), (0.0, 0, -20.0), (1.0, 0, 70.0), (1.0, 1, 0.0), (1.0, 2, 0.0),
         (1.0, 3, 50.0), (2.0, 0, 0.0), (2.0, 3, 0.0), (2.0, 2, -80.0), (2.0, 1, -60.0), (3.0, 3, -50.0),
         (3.0, 2, 0.0), (3.0, 1, 0.0), (3.0, 0, -40.0))
CYCLE_S = 4.0
START = {"boom": 0.6, "arm": 0.5, "bucket": 0.4}


def script(seconds: float) -> list[tuple[float, int, float]]:
    """The cycle repeated over ``seconds``, from 0.1 s on."""
    steps = []
    start = 0.1
    while start < seconds:
        steps += [(start + t, section, percent) for t, section, percent in CYCLE]
        start += CYCLE_S
    return steps


class Timed:
    """Adds the time spent in a node's ``on_tick`` and ``on_frame`` to ``spent[part]``."""

    def __init__(self, node, part: str, spent: dict[str, float]):
        self.node, self.part, self.spent = node, part, spent
        node.on_tick = self._timed(node.on_tick)
        node.on_frame = self._timed(node.on_frame)

    def _timed(self, call: Callable) -> Callable:
        clock, spent, part = time.perf_counter, self.spent, self.part

        def timed(*args):
            t0 = clock()
            call(*args)
            spent[part] += clock() - t0
        return timed


def part_of(name: str) -> str:
    """The part a node of the emulator belongs to."""
    if name == "hydraulics":
        return "hydraulics"
    return "valves" if name.startswith("valve") else "sensors and pump"


def measure(seconds: float, seed: int = 0) -> dict:
    """One lockstep run of ``seconds`` simulated: microseconds per simulated ms per part, frames, real-time factor."""
    emulator = build_machine_emulator("excavator", seed=seed, positions=START)
    commander = SectionCommander(script(seconds), keep=False)
    spent = {"hydraulics": 0.0, "valves": 0.0, "sensors and pump": 0.0, "commander": 0.0}
    for name, node in emulator.nodes.items():
        Timed(node, part_of(name), spent)
    Timed(commander, "commander", spent)
    link = CanLink(250_000)
    t0 = time.perf_counter()
    drive_nodes({**emulator.nodes, "controller": commander}, link, seconds)
    wall = time.perf_counter() - t0
    per_ms = 1e6 / (seconds * 1e3)
    parts = {part: s * per_ms for part, s in spent.items()}
    parts["driver and link"] = (wall - sum(spent.values())) * per_ms
    frames = sum(link.sent.values())
    return {"simulated_s": seconds, "wall_s": wall, "real_time_factor": seconds / wall,
            "us_per_simulated_ms": parts, "total_us_per_simulated_ms": wall * per_ms,
            "frames": frames, "frames_per_s": frames / seconds, "bus_busy": link.busy_time_s / seconds,
            "boom_position_m": emulator.plant.sensors()["BoomPosition"]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.excavator", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated time [s] (default 10)")
    parser.add_argument("--json", type=Path, help="also write the figures to this file")
    args = parser.parse_args(argv)
    if not args.seconds > 0:
        print("error: --seconds must be > 0", file=sys.stderr)
        return 2
    build_machine_emulator("excavator").plant.advance(1e-3)   # compiled kernels loaded before timing
    result = measure(args.seconds)
    print(f"excavator emulator, lockstep at 250 kbit/s: {result['simulated_s']:.1f} s simulated in "
          f"{result['wall_s']:.2f} s wall ({result['real_time_factor']:.1f}x real time), "
          f"{result['frames_per_s']:.0f} frames/s, bus busy {100 * result['bus_busy']:.1f} %")
    for part, us in result["us_per_simulated_ms"].items():
        print(f"  {part:<18} {us:7.1f} us per simulated ms")
    print(f"  {'total':<18} {result['total_us_per_simulated_ms']:7.1f} us per simulated ms")
    if args.json:
        args.json.write_text(json.dumps({"lockstep": result, "machine": machine_info()}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
