"""A babbling node on the matrix's own IDs: how far it moves the piston.

``python -m bench.babbler [--seeds 10] [--duration 2] [--rate 2500]`` runs the valve
cylinder's plant and controller in lockstep on a modelled 1 Mbit/s link (step to
50 mm), once alone and once per seed beside the DBC-only babbler
(``tests/dbc_only/babbler.py``: random payloads of the DBC length on the matrix's IDs),
and prints per seed the largest deviation of the piston from its setpoint after
settling [mm] and the frames the E2E checks let through. Deterministic: the same
figures on every machine.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import cantools

from hydrahil.bus.link import CanLink
from hydrahil.bus.node import TickedNode
from hydrahil.drives import VALVE_CYLINDER
from hydrahil.nodes.factory import build_controller_node, build_plant_node
from hydrahil.runtime.lockstep import drive_nodes

DBC_ONLY = Path(__file__).resolve().parents[1] / "tests" / "dbc_only"
SETPOINT = 0.05   # [m]
SETTLED_S = 0.5   # deviations count from here on [s]


def babbler_class() -> type:
    """The DBC-only babbler as a lockstep node of hydrahil's drivers."""
    if str(DBC_ONLY) not in sys.path:
        sys.path.insert(0, str(DBC_ONLY))
    from babbler import Babbler

    return type("LockstepBabbler", (Babbler, TickedNode), {})


class PositionProbe(TickedNode):
    """A lockstep node that samples the emulated piston position [m] every 1 ms."""

    period_s = 1e-3

    def __init__(self, plant):
        self.plant, self.samples = plant, []

    def start(self, now, send, clock=None):
        pass

    def on_frame(self, msg, now):
        pass

    def on_tick(self, now):
        self.samples.append((now, self.plant.plant.state[0]))

    def stop(self, now):
        pass


@dataclass(frozen=True)
class BabbleRun:
    """One lockstep run: the piston's largest deviation after settling and what passed E2E."""

    seed: int | None      # None: no babbler
    deviation_m: float    # max |x - setpoint| after SETTLED_S [m]
    plant_rejected: int   # frames the plant's inbox rejected
    controller_rejected: int
    fail_safe_entries: int
    stale_entries: int
    sent: int             # babbler frames


def run_with(third=None, duration_s: float = 2.0, logger=None):
    """Plant, controller (step to SETPOINT) and ``third`` (a lockstep node or None) for
    ``duration_s`` [s]; ``(max deviation after settling [m], plant node, controller node)``."""
    plant = build_plant_node(record=False)
    controller = build_controller_node(reference=f"step:{SETPOINT}", record=False)
    probe = PositionProbe(plant)
    nodes = {"plant": plant, "controller": controller, "probe": probe}
    if third is not None:
        nodes["third"] = third
    drive_nodes(nodes, CanLink(1_000_000, seed=1), duration_s, logger=logger)
    deviation = max(abs(x - SETPOINT) for t, x in probe.samples if t > SETTLED_S)
    return deviation, plant, controller


def run_babbler(seed: int | None, duration_s: float = 2.0, rate_hz: float = 2500.0) -> BabbleRun:
    """Plant, controller and (unless ``seed`` is None) a babbler at ``rate_hz`` [1/s] in lockstep."""
    babbler = None
    if seed is not None:
        babbler = babbler_class()(cantools.database.load_file(str(VALVE_CYLINDER.dbc)), rate_hz, seed)
    deviation, plant, controller = run_with(babbler, duration_s)
    return BabbleRun(seed, deviation, sum(plant.inbox.rejected.values()), sum(controller.inbox.rejected.values()),
                     plant.fail_safe_entries, controller.stale_entries, 0 if babbler is None else babbler.sent)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.babbler", description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10, help="babbler seeds 0..N-1")
    parser.add_argument("--duration", type=float, default=2.0, help="simulated time of each run [s]")
    parser.add_argument("--rate", type=float, default=2500.0, help="babbler frames per second")
    args = parser.parse_args(argv)
    quiet = run_babbler(None, args.duration)
    print(f"{'seed':>6} {'max deviation mm':>17} {'plant rejected':>15} {'controller rejected':>20} {'sent':>6}")
    print(f"{'none':>6} {quiet.deviation_m * 1e3:17.4f} {quiet.plant_rejected:15d} {quiet.controller_rejected:20d} {0:6d}")
    worst = 0.0
    for seed in range(args.seeds):
        run = run_babbler(seed, args.duration, args.rate)
        worst = max(worst, run.deviation_m)
        print(f"{seed:>6} {run.deviation_m * 1e3:17.4f} {run.plant_rejected:15d} {run.controller_rejected:20d} "
              f"{run.sent:6d}", flush=True)
    print(f"worst of {args.seeds} seeds: {worst * 1e3:.4f} mm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
