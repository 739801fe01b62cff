"""Cost of the machine hydraulics per simulated millisecond: ``python -m bench.machine_physics``.

For each preset through its operator profile (the excavator's digging cycle, 14 s; the
tractor's cycle, 5 s) at 1 ms plant ticks, medians of several runs, CPU time:

- physics: the compiled held-interval kernel alone, commands computed beforehand;
- plant tick: what a bus device's tick costs on :class:`MachinePlant`: ``apply_command``,
  ``advance``, ``sensors()`` and every section's status;
- Python around the physics: the difference of the two;
- substeps per tick (median, largest).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Callable

import numpy as np

from hydrahil.plants.machine.cycle import DIGGING_CYCLE, TRACTOR_CYCLE, commands_at, duration
from hydrahil.plants.machine.model import advance_compiled
from hydrahil.plants.machine.plant import MachinePlant, command_signal
from hydrahil.plants.machine.plot import START
from hydrahil.plants.machine.presets import excavator, tractor

DT = 1e-3
CASES = {
    "excavator": (excavator, DIGGING_CYCLE, START),
    "tractor": (tractor, TRACTOR_CYCLE, {"lift": 0.2, "tilt": 0.2, "top_link": 0.1}),
}


def cpu_us_per_ms(run: Callable[[], None], ticks: int, repeat: int) -> float:
    """Median CPU time of ``run`` over ``repeat`` runs, per tick [us]."""
    times = []
    for _ in range(repeat):
        start = time.process_time()
        run()
        times.append(time.process_time() - start)
    return statistics.median(times) / ticks * 1e6


def measure(name: str, repeat: int, seconds: float | None) -> dict[str, float]:
    """Physics, plant-tick and Python-around costs [us per simulated ms] and substeps of preset ``name``."""
    make, profile, positions = CASES[name]
    params = make()
    ticks = round((seconds or duration(profile)) / DT)
    percents = [commands_at(profile, (k + 1) * DT) for k in range(ticks)]
    fractions = [np.array([p.get(f, 0.0) / 100.0 for f in params.names]) for p in percents]
    signals = [{command_signal(f): value for f, value in p.items()} for p in percents]
    start = np.array(MachinePlant(params, positions).state)
    values = params.values
    substeps: list[int] = []

    def physics() -> None:
        substeps.clear()
        x = start
        for u in fractions:
            x, _, _, steps, _ = advance_compiled(x, u, values, DT)
            substeps.append(steps)

    def plant_ticks() -> None:
        plant = MachinePlant(params, positions)
        for command in signals:
            plant.apply_command(command)
            plant.advance(DT)
            plant.sensors()
            for section in params.names:
                plant.section_status(section)

    physics()   # compiled or loaded from numba's cache before the clock runs
    plant_ticks()
    physics_us = cpu_us_per_ms(physics, ticks, repeat)
    tick_us = cpu_us_per_ms(plant_ticks, ticks, repeat)
    return {"physics": physics_us, "tick": tick_us, "python": tick_us - physics_us,
            "substeps_median": float(np.median(substeps)), "substeps_max": float(max(substeps))}


def main(argv: list[str] | None = None) -> int:
    """Print the figures of both presets; 0."""
    parser = argparse.ArgumentParser(prog="python -m bench.machine_physics", description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="runs per figure, the median printed (default 5)")
    parser.add_argument("--seconds", type=float, default=None, help="simulated time per run [s] (default: the profile)")
    args = parser.parse_args(argv)
    if args.repeat < 1 or (args.seconds is not None and args.seconds <= 0):
        print("error: --repeat must be >= 1 and --seconds > 0", file=sys.stderr)
        return 2
    print(f"{'preset':<10} {'physics':>9} {'plant tick':>11} {'Python':>8}  substeps/tick  [CPU us per simulated ms]")
    for name in CASES:
        r = measure(name, args.repeat, args.seconds)
        print(f"{name:<10} {r['physics']:9.1f} {r['tick']:11.1f} {r['python']:8.1f}  "
              f"median {r['substeps_median']:.0f}, max {r['substeps_max']:.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
