"""A long lockstep run at 1 kHz with faults at random: memory, exceptions, every reaction.

``python -m bench.soak_faults --minutes 30`` runs plant and controller in lockstep on
a modelled 1 Mbit/s link (transmit queues of 10 frames, the Linux default for CAN
devices) for that many simulated minutes. Faults of every kind with random windows and
options (seeded) follow one another, each after a quiet gap, so that each one's
expected reactions (:mod:`hydrahil.faults.reactions`) are judged alone; one
``non-finite`` fault ends the run, as it latches the plant in FAULT.

Resident memory is sampled every ``--sample-s`` simulated seconds. The link keeps the
start and end of every frame (16 B) and the lockstep driver one lateness entry per
tick and node (8 B); both are part of their results by design, so the growth they
explain is subtracted: what is left must be flat. The plant's latency list is
summarised and emptied at each sample. With ``--trace-memory`` (slower) tracemalloc
attributes the heap growth after warm-up to the line that allocated it, and the growth
outside those records is reported. Prints a table per fault kind and writes JSON.
"""
from __future__ import annotations

import argparse
import json
import linecache
import math
import random
import sys
import time
import traceback
import tracemalloc
from collections import defaultdict
from pathlib import Path

from bench.progress import note
from bench.soak import rss_mb
from hydrahil.metrics.streaming import duration_percentiles_us

#: Sensor signals and a magnitude [DBC unit] for offsets, noise and drifts.
SIGNAL_SCALES = {"PistonPosition": 0.01, "PistonVelocity": 0.05, "PressureA": 20.0, "PressureB": 20.0,
                 "SpoolPosition": 10.0}
RECORD_BYTES_PER_FRAME = 16   # CanLink busy interval: start and end, float64 each
RECORD_BYTES_PER_TICK = 8     # lockstep TickStats.lateness: one list slot per tick and node
RESULTS = Path(__file__).resolve().parent / "results" / "soak_faults.json"
#: Source of the appends that keep per-frame and per-tick records by design.
RECORD_APPENDS = ("self._tx_start.append", "self._tx_end.append", "self.lateness.append", "self.latencies.append")


def _signal(r: random.Random) -> str:
    return r.choice(sorted(SIGNAL_SCALES))


def _sender(r: random.Random) -> str:
    return r.choice(["plant", "controller"])


def random_options(kind: str, r: random.Random) -> dict:
    """Options of one fault of ``kind``, drawn from ``r``."""
    signal = _signal(r)
    scale = SIGNAL_SCALES[signal]
    return {
        "stuck": lambda: {"signal": signal},
        "offset": lambda: {"signal": signal, "value": r.uniform(-1, 1) * scale},
        "drift": lambda: {"signal": signal, "rate": r.uniform(-10, 10) * scale},
        "noise": lambda: {"signal": signal, "sigma": r.uniform(0.05, 1) * scale, "seed": r.randrange(2**16)},
        "saturation": lambda: {"signal": signal, "high": r.uniform(0, 0.5) * scale},
        "dropout": lambda: {"signal": signal},
        "drop": lambda: {"sender": _sender(r), "rate": 1.0 if r.random() < 0.5 else round(r.uniform(0.1, 0.9), 2),
                         "seed": r.randrange(2**16)},
        "delay": lambda: {"sender": _sender(r), "ms": round(r.uniform(0.5, 20.0), 1)},
        "duplicate": lambda: {"sender": _sender(r)},
        "freeze-counter": lambda: {"sender": _sender(r)},
        "bad-crc": lambda: {"sender": _sender(r)},
        "wrong-dlc": lambda: {"sender": _sender(r), **({"dlc": r.randrange(4)} if r.random() < 0.5 else {})},
        "bus-off": lambda: {"sender": _sender(r), "error": r.choice(["bus-off", "enobufs"])},
        "stuck-spool": lambda: {},
        "leakage": lambda: {"Cl": 10 ** r.uniform(-13, -11)},
        "supply-drop": lambda: {"Ps": r.uniform(6e6, 15e6)},
        "load-step": lambda: {"F0": r.uniform(-3000, 3000)},
        "flood": lambda: {"load": 1.0 if r.random() < 0.5 else round(r.uniform(0.1, 0.5), 2)},
    }[kind]()


def random_faults(minutes: float, seed: int) -> list:
    """Faults one after another: windows of 1 ms to 0.3 s (log-uniform), gaps of 0.3 to 1 s."""
    from hydrahil.faults import KINDS, make_fault

    r = random.Random(seed)
    kinds = [k for k in KINDS if k != "non-finite"]
    end = minutes * 60.0 - 1.0
    faults, t = [], 0.5
    while True:
        duration = round(10 ** r.uniform(-3, math.log10(0.3)), 3)
        if t + duration + 0.3 > end:
            break
        kind = r.choice(kinds)
        faults.append(make_fault(kind, round(t, 3), duration, **random_options(kind, r)))
        t += duration + r.uniform(0.3, 1.0)
    faults.append(make_fault("non-finite", round(end, 3), 0.5))
    return faults


def heap_growth_outside_records(before, after) -> dict:
    """Heap growth between two tracemalloc snapshots [KiB]: in the by-design records, and elsewhere."""
    records = other = 0
    for stat in after.compare_to(before, "lineno"):
        frame = stat.traceback[0]
        if linecache.getline(frame.filename, frame.lineno).strip().startswith(RECORD_APPENDS):
            records += stat.size_diff
        else:
            other += stat.size_diff
    return {"records_kib": records / 1024, "other_kib": other / 1024}


def soak(minutes: float, seed: int, sample_s: float, trace_memory: bool = False) -> dict:
    """Run the soak; a summary dict (``exception`` holds a traceback if the run broke)."""
    from hydrahil.lockstep_run import build_lockstep
    from hydrahil.run_spec import LinkSpec, RunSpec

    duration = minutes * 60.0
    spec = RunSpec(reference="sine:0.02:0.5:0.1", record=False, clock="virtual", duration_s=duration,
                   faults=tuple(random_faults(minutes, seed)), link=LinkSpec(1_000_000, seed=seed))
    run = build_lockstep(spec)
    plant, session, link = run.plant, run.faults, run.link
    assert session is not None  # the soak has faults
    nodes = session.nodes()
    samples, round_trip_p99_us, snapshots = [], [], []
    next_sample = [0.0]

    def records_mb() -> float:
        carried = sum(link.sent.values())
        ticks = sum(node.ticks for node in nodes.values())
        return (RECORD_BYTES_PER_FRAME * carried + RECORD_BYTES_PER_TICK * ticks) / 2**20

    def sample(t: float) -> None:
        if t + 1e-9 < next_sample[0]:
            return
        next_sample[0] += sample_s
        if len(plant.latencies):
            round_trip_p99_us.append(duration_percentiles_us(plant.latencies, points=(99,))["p99"])
            plant.latencies = plant.duration_store()  # this window's round trips only
        if trace_memory and not snapshots and t >= 0.1 * duration:
            snapshots.append(tracemalloc.take_snapshot())  # after warm-up
        samples.append({"t_s": t, "wall_s": time.perf_counter() - wall, "rss_mb": rss_mb(),
                        "records_mb": records_mb(), "faults_opened": session.monitor.faults_opened,
                        "reactions_failed": len(session.monitor.failures())})
        note(f"soak {t / 60:6.2f} min: rss {samples[-1]['rss_mb']:.1f} MiB, "
             f"{samples[-1]['faults_opened']} faults, {samples[-1]['reactions_failed']} failed reactions")

    if trace_memory:
        tracemalloc.start()
    wall = time.perf_counter()
    sample(0.0)
    exception = None
    try:
        run.run(progress=sample)
    except BaseException:  # reported, not raised: the soak's verdict includes it
        exception = traceback.format_exc()
    wall = time.perf_counter() - wall
    heap = None
    if trace_memory:
        if snapshots:
            heap = heap_growth_outside_records(snapshots[0], tracemalloc.take_snapshot())
        tracemalloc.stop()
    samples.append({"t_s": duration, "wall_s": wall, "rss_mb": rss_mb(), "records_mb": records_mb(),
                    "faults_opened": session.monitor.faults_opened,
                    "reactions_failed": len(session.monitor.failures())})
    return {"minutes": minutes, "seed": seed, "wall_s": wall, "realtime_factor": duration / wall,
            "faults_scheduled": len(spec.faults), "exception": exception,
            "memory": {**memory_figures(samples), "heap_growth": heap},
            "kinds": per_kind(session.monitor), "invariant_violations": dict(session.monitor.violations),
            "frames": session.frame_accounting(link), "plant_state": plant.state.name,
            "plant_round_trip_p99_us_max": max(round_trip_p99_us, default=float("nan")), "samples": samples}


def memory_figures(samples: list[dict]) -> dict:
    """RSS growth, the part the link's and driver's records explain, and the rest [MiB]."""
    first = next((s for s in samples if s["t_s"] >= 0.1 * samples[-1]["t_s"]), samples[0])  # after warm-up
    last = samples[-1]
    growth = last["rss_mb"] - first["rss_mb"]
    records = last["records_mb"] - first["records_mb"]
    minutes = max((last["t_s"] - first["t_s"]) / 60.0, 1e-9)
    return {"rss_start_mb": samples[0]["rss_mb"], "rss_end_mb": last["rss_mb"], "growth_mb": growth,
            "records_growth_mb": records, "unexplained_growth_mb": growth - records,
            "unexplained_mb_per_min": (growth - records) / minutes}


def per_kind(monitor) -> dict:
    """Per fault kind: faults, reactions judged, failures, and reaction cycles (min, max) per reaction."""
    table = defaultdict(lambda: {"faults": set(), "judged": 0, "failed": 0, "failures": [], "cycles": {}})
    for watch in monitor.watches:
        row = table[watch.kind]
        row["faults"].add(watch.fault)
        if watch.verdict == "void":
            continue
        row["judged"] += 1
        if watch.verdict in ("late", "missed", "violated"):
            row["failed"] += 1
            row["failures"].append(f"{watch.fault}: {watch.reaction} {watch.verdict}")
        if watch.measured is not None and not watch.never:
            low, high = row["cycles"].get(watch.reaction, (math.inf, -math.inf))
            row["cycles"][watch.reaction] = (min(low, watch.measured), max(high, watch.measured))
    return {kind: {**row, "faults": len(row["faults"]), "failures": row["failures"][:5]}
            for kind, row in sorted(table.items())}


def print_report(result: dict) -> None:
    """The soak's figures on stdout."""
    m = result["memory"]
    print(f"soak: {result['minutes']:g} simulated min in {result['wall_s']:.0f} s wall "
          f"({result['realtime_factor']:.2f}x real time), seed {result['seed']}")
    print(f"faults {result['faults_scheduled']}, unhandled exception: {'yes' if result['exception'] else 'none'}, "
          f"invariant violations: {result['invariant_violations'] or 'none'}, final plant state "
          f"{result['plant_state']}")
    print(f"memory: rss {m['rss_start_mb']:.1f} -> {m['rss_end_mb']:.1f} MiB; after warm-up +{m['growth_mb']:.2f}"
          f" MiB, of which link/driver records {m['records_growth_mb']:.2f}; unexplained "
          f"{m['unexplained_growth_mb']:+.2f} MiB ({m['unexplained_mb_per_min']:+.3f} MiB/min)")
    if m["heap_growth"]:
        print(f"heap after warm-up (tracemalloc): records +{m['heap_growth']['records_kib']:.0f} KiB, "
              f"everything else {m['heap_growth']['other_kib']:+.0f} KiB")
    f = result["frames"]
    print(f"frames: sent {f['sent']}, withheld {f['withheld']}, added {f['added']}, to bus {f['to_bus']}, "
          f"carried {f['carried']}, queue overflow {f['queue_overflow']}, balanced {f['balanced']}")
    print(f"{'kind':<15} {'faults':>6} {'judged':>6} {'failed':>6}  reaction cycles (min..max)")
    for kind, row in result["kinds"].items():
        cycles = ", ".join(f"{name} {low:g}..{high:g}" for name, (low, high) in row["cycles"].items()
                           if name != "applied")
        print(f"{kind:<15} {row['faults']:>6} {row['judged']:>6} {row['failed']:>6}  {cycles}")
        for failure in row["failures"]:
            print(f"    FAILED {failure}")
    if result["exception"]:
        print(result["exception"])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.soak_faults", description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=30.0, help="simulated minutes (default: 30)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the faults and the link (default: 0)")
    parser.add_argument("--sample-s", type=float, default=10.0, help="simulated seconds between memory samples")
    parser.add_argument("--json", type=Path, default=RESULTS, help=f"result file (default: {RESULTS})")
    parser.add_argument("--trace-memory", action="store_true",
                        help="attribute heap growth with tracemalloc (several times slower)")
    args = parser.parse_args(argv)
    if not args.minutes > 0.1:
        parser.error("--minutes must be > 0.1")
    result = soak(args.minutes, args.seed, args.sample_s, args.trace_memory)
    print_report(result)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=1, default=float))
    failed = sum(row["failed"] for row in result["kinds"].values())
    return 1 if result["exception"] or failed or result["invariant_violations"] or not result["frames"]["balanced"] \
        else 0


if __name__ == "__main__":
    sys.exit(main())
