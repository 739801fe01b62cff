"""ITSE over CAN / ideal, side by side: the native matrix at 1 Mbit/s, the J1939 matrix at
250 kbit/s and the foreign matrix split into devices on drifting clocks.

``python -m bench.topology_price [--duration S]`` runs each loop in lockstep (event
trigger, the law designed for the matrix's command cycle) and the ideal sampled-data
loop of the same law and cycle (:func:`hydrahil.study.ideal_itse`); ITSE CAN is the
controller's view (as in ``hydrahil study``), ITSE plant the plant's true position
(:func:`hydrahil.metrics.report.plant_itse`). The split topology
runs once clean and twice with 5 % of the position sensor's frames lost (seeded):
pairing by newest reading, and held to the pairing window.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from hydrahil.lockstep_run import build_lockstep
from hydrahil.metrics.report import plant_itse
from hydrahil.metrics.streaming import duration_percentiles_us
from hydrahil.nodes.device_node import LoseFrames
from hydrahil.run_spec import LinkSpec, RunSpec
from hydrahil.study import ideal_itse

SPLIT = Path(__file__).resolve().parents[1] / "tests" / "data" / "foreign_cylinder_split.toml"
REFERENCE = "step:0.1"
LOSS = 0.05


def price(label: str, spec: RunSpec, lose: str | None = None, window: str = "file") -> dict:
    """One lockstep run of ``spec`` and its figures against the ideal loop."""
    run = build_lockstep(spec)
    nodes, controller = run.devices, run.controller
    if window != "file":
        controller.pairing_window_s = None  # pairing by the newest reading
    if lose is not None:
        nodes[lose].stages.append(LoseFrames(LOSS, seed=1))
    run.run()
    cycle_s = controller.period_s
    ideal = ideal_itse(spec.law_name, cycle_s * 1e3, REFERENCE, spec.duration_s)
    itse = controller.tracking.figures()["itse"]
    true = plant_itse(next(iter(nodes.values())), controller)
    spread = duration_percentiles_us(controller.pairing_spread, points=(50,))
    return {"loop": label, "bitrate": spec.link.bitrate, "cycle_ms": cycle_s * 1e3, "itse_can": itse,
            "itse_ideal": ideal, "ratio": itse / ideal, "itse_plant": true, "steps": controller.steps, "spread_p50_us": spread["p50"],
            "spread_max_us": spread["max"], "stale": controller.stale_pairings,
            "held": controller.pairings_held}


def rows(duration_s: float) -> list[dict]:
    """The table's rows."""
    def spec(bitrate, **kw):
        return RunSpec(clock="virtual", duration_s=duration_s, reference=REFERENCE,
                       link=LinkSpec(bitrate), **kw)
    split = spec(1_000_000, binding=str(SPLIT))
    return [price("native matrix", spec(1_000_000)),
            price("J1939 matrix", spec(250_000, model="valve-cylinder-j1939")),
            price("split, drifting clocks", split),
            price(f"split, {LOSS:.0%} position lost, newest", split, lose="position", window="newest"),
            price(f"split, {LOSS:.0%} position lost, window", split, lose="position")]


def format_rows(table: list[dict]) -> str:
    """The rows as a text table."""
    head = (f"{'loop':<34} {'bit/s':>8} {'cycle ms':>8} {'ITSE CAN':>10} {'ITSE ideal':>10} {'CAN/ideal':>9} "
            f"{'ITSE plant':>10} {'steps':>5} {'spread p50 us':>13} {'max us':>6} {'stale':>5} {'held':>4}")
    lines = [head, "-" * len(head)]
    for r in table:
        lines.append(f"{r['loop']:<34} {r['bitrate']:>8} {r['cycle_ms']:>8g} {r['itse_can']:10.4e} "
                     f"{r['itse_ideal']:10.4e} {r['ratio']:9.4f} {r['itse_plant']:10.4e} {r['steps']:>5} "
                     f"{r['spread_p50_us']:13.0f} {r['spread_max_us']:6.0f} {r['stale']:>5} {r['held']:>4}")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3.0, help="simulated seconds per run (default: 3)")
    args = parser.parse_args(argv)
    print(format_rows(rows(args.duration)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
