"""Results of a bench run: the JSON files and the table printed at the end."""
from __future__ import annotations

import json
import math
import shutil
import time
from pathlib import Path

from bench.lockstep_speed import PARTS as LOCKSTEP_PARTS
from bench.stages import format_stages

LATEST = "latest.json"


def _clean(value):
    """``value`` without raw samples, non-finite floats as None (strict JSON)."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items() if k != "samples"}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_results(results: dict, out: Path) -> tuple[Path, Path]:
    """Write ``latest.json`` and a timestamped copy in ``out``; their paths."""
    out.mkdir(parents=True, exist_ok=True)
    stamp = time.strftime("%Y%m%dT%H%M%S", time.localtime(results.get("started_unix", time.time())))
    stamped = out / f"bench-{stamp}-{results['mode']}-{results['bus']}.json"
    stamped.write_text(json.dumps(_clean(results), indent=1, allow_nan=False) + "\n")
    latest = out / LATEST
    shutil.copyfile(stamped, latest)
    return latest, stamped


def _num(value, digits: int = 1) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    if isinstance(value, int):
        return str(value)
    if abs(value) >= 100:
        return f"{value:.0f}"
    return f"{value:.{digits}f}"


def _pair(a, b, digits: int = 1) -> str:
    return f"{_num(a, digits)} / {_num(b, digits)}"


def _latency_rows(latency: dict) -> list[tuple[str, dict]]:
    def cells(key):
        return {v: key(r) for v, r in latency.items()}
    return [
        ("plant round trip p50 / p99 [us]", cells(lambda r: _pair(r["plant_round_trip_us"]["p50"], r["plant_round_trip_us"]["p99"]))),
        ("echo floor p50 / p99 [us]", cells(lambda r: _pair(r["echo_us"]["p50"], r["echo_us"]["p99"]))),
        ("plant round trip / echo at p50 / p99", cells(lambda r: _pair(r["plant_round_trip_to_echo_p50"], r["plant_round_trip_to_echo_p99"], 2))),
        ("plant misses in round-trip run", cells(lambda r: f"{r['plant']['misses']} of {r['plant']['deadlines']}")),
    ]


def _jitter_rows(jitter: dict) -> list[tuple[str, dict]]:
    rows = []
    rates = next(iter(jitter.values())).keys() if jitter else []
    for rate in rates:
        def cells(key, _rate=rate):
            return {v: key(runs[_rate]) for v, runs in jitter.items() if _rate in runs}
        hz = f"{int(rate) // 1000} kHz"
        rows += [
            (f"{hz} lateness p50 / p99 / max [us]",
             cells(lambda r: f"{_num(r['late_p50_us'])} / {_num(r['late_p99_us'])} / {_num(r['late_max_us'])}")),
            (f"{hz} misses (of deadlines)", cells(lambda r: f"{r['misses']} of {r['deadlines']}")),
            (f"{hz} node CPU per cycle [us], RT factor",
             cells(lambda r: f"{_num(r['work_cpu_per_cycle_us'])}, {_num(r['realtime_factor'], 2)}x")),
        ]
    return rows


def format_table(results: dict) -> str:
    """The figures of a run as a plain-text table (variants as columns)."""
    variants = list(results["jitter"]) + [v for v in results["latency"] if v not in results["jitter"]]
    rows = _latency_rows(results["latency"]) + _jitter_rows(results["jitter"])
    codec, plant = results["cost"]["codec"], results["cost"]["plant"]
    single = {
        "codec encode / decode per frame [us]": _pair(codec["encode_us"], codec["decode_us"], 2),
        "  cantools baseline encode / decode [us]": _pair(codec["cantools_encode_us"], codec["cantools_decode_us"], 2),
        "plant tick / advance per 1 ms cycle [us]": _pair(plant["plant_step_us"], plant["plant_advance_us"]),
        "lockstep factor (1 kHz, 1 Mbit/s link)": f"{_num(results['lockstep_realtime_factor'], 2)}x",
        "compiled lockstep factor (sweeps, studies)": (
            f"{_num(results['compiled_lockstep_realtime_factor'], 1)}x"
            if results.get("compiled_lockstep_realtime_factor") is not None else "not run"),
    }
    split = results.get("lockstep", {}).get("split_us_per_ms")
    if split:
        single["lockstep per simulated ms [us]"] = "  ".join(f"{part} {_num(split[part], 1)}" for part in LOCKSTEP_PARTS)
    soak = results["soak"]
    if "skipped" in soak:
        single["soak"] = f"skipped ({soak['skipped']})"
    else:
        single["soak plant misses (of deadlines)"] = f"{soak['plant_misses']} of {soak['plant_deadlines']}"
        single["soak RSS growth [MiB/min]"] = _num(soak["rss_growth_mb_per_min"], 2)
    width = max(len(r[0]) for r in rows + [(k, None) for k in single])
    col = max([22] + [len(str(c)) + 2 for _, cells in rows for c in cells.values()])
    lines = [f"hydrahil bench, {results['mode']} mode, bus {results['bus']}, "
             f"{results['machine']['cpu_model']} x{results['machine']['nproc']}, "
             f"load {results['machine'].get('load_average_start')}"]
    lines.append(f"{'':<{width}}  " + "".join(f"{v:>{col}}" for v in variants))
    for name, cells in rows:
        lines.append(f"{name:<{width}}  " + "".join(f"{cells.get(v, '-'):>{col}}" for v in variants))
    for name, value in single.items():
        lines.append(f"{name:<{width}}  {value:>{col}}")
    if "stages" in results["cost"]:
        lines.append(format_stages(results["cost"]["stages"]))
    for note in results.get("notes", []):
        lines.append(f"note: {note}")
    return "\n".join(lines)
