"""``python -m bench`` end to end, every phase shortened to about half a second.

Checks that the results JSON holds every figure, finite and of the right sign, and
that the figures were drawn; no timing thresholds (the host is shared).
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

POSITIVE = ("plant_round_trip_p50_us", "plant_round_trip_p99_us", "echo_p50_us", "echo_p99_us",
            "plant_round_trip_to_echo_p50", "plant_round_trip_to_echo_p99", "cycles", "lockstep_realtime_factor", "compiled_lockstep_realtime_factor", "codec_encode_us",
            "codec_decode_us", "plant_step_us")
NON_NEGATIVE = ("jitter_p99_us", "misses")
MACHINE = ("cpu_model", "nproc", "kernel", "python", "packages")


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    proc = subprocess.run([sys.executable, "-m", "bench", "--quick", "--bus", "virtual", "--out", str(out),
                           "--phase-seconds", "0.5", "--rt-priority", "0"],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "plant round trip p50 / p99" in proc.stdout, proc.stdout
    return out, json.loads((out / "latest.json").read_text())


def test_headline_figures_are_finite(results):
    _, data = results
    for key in POSITIVE:
        assert isinstance(data[key], (int, float)) and math.isfinite(data[key]) and data[key] > 0, (key, data[key])
    for key in NON_NEGATIVE:
        assert isinstance(data[key], (int, float)) and math.isfinite(data[key]) and data[key] >= 0, (key, data[key])
    assert isinstance(data["misses"], int)


def test_context_is_recorded(results):
    _, data = results
    assert data["bus"] == "virtual" and data["mode"] == "quick"
    for key in MACHINE:
        assert data["machine"][key], key
    assert {"python-can", "cantools", "numpy"} <= set(data["machine"]["packages"])
    assert data["host"]["default"]["gc"] == "frozen"
    assert data["host"]["default"]["fifo"] == "not requested"
    assert data["soak"] == {"skipped": "quick mode"}


def test_every_rate_and_the_cost_breakdown(results):
    _, data = results
    runs = data["jitter"]["default"]
    assert set(runs) == {"1000", "2000", "5000"}
    for run in runs.values():
        assert run["cycles"] > 0 and run["misses"] == run["overruns"] + run["skipped"]
        assert math.isfinite(run["realtime_factor"]) and run["realtime_factor"] > 0
    per_message = data["cost"]["codec"]["per_message"]
    assert set(per_message) == {"PlantMotion", "PlantPressure", "PlantSpool", "ValveCommandFrame"}
    assert all(m["encode_us"] > 0 and m["decode_us"] > 0 for m in per_message.values())


def test_files_are_written(results):
    out, data = results
    stamped = [p for p in out.glob("bench-*.json")]
    assert len(stamped) == 1 and json.loads(stamped[0].read_text()) == data
    for name in ("latency.png", "jitter.png"):
        assert (out / name).stat().st_size > 1000, name


def test_lockstep_split_has_every_part(results):
    _out, data = results
    split = data["lockstep"]["split_us_per_ms"]
    for part in ("plant", "law", "codec", "link"):
        assert math.isfinite(split[part]) and split[part] > 0, (part, split)
    assert math.isfinite(split["dispatch"]) and split["total"] > split["plant"]


def test_lockstep_speed_prints_factors_split_and_sweep_side_by_side():
    proc = subprocess.run([sys.executable, "-m", "bench.lockstep_speed", "--duration", "0.2", "--repeat", "1",
                           "--sweep-points", "2", "--sweep-duration", "0.2"],
                          cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    text = proc.stdout
    assert "lockstep" in text and "sampled loop (no bus)" in text and "plant alone" in text
    split = next(line for line in text.splitlines() if line.startswith("lockstep per simulated ms"))
    for part in ("plant", "law", "codec", "link", "dispatch"):
        assert f" {part} " in split
    assert "sweep: 2 grid points x 0.2 s on 2 processes: aggregate" in text
    assert "200x real time leaves 5.0 us per simulated ms" in text
    compiled = next(line for line in text.splitlines() if line.startswith("compiled lockstep loop"))
    assert "against the node engine's" in compiled and compiled.endswith("equal: yes"), compiled
    lines = text.splitlines()
    table = lines.index(next(line for line in lines if line.startswith("node engine per drive")))
    assert "goal 30x" in lines[table]
    from hydrahil.drives import DRIVES

    rows = {line.split()[0]: line for line in lines[table + 2:table + 2 + len(DRIVES)]}
    assert set(rows) == set(DRIVES), rows
    assert all(row.rstrip().endswith(("meets", "misses")) for row in rows.values()), rows


def test_lockstep_speed_says_why_the_compiled_loop_did_not_run():
    proc = subprocess.run([sys.executable, "-m", "bench.lockstep_speed", "--duration", "0.1", "--repeat", "1",
                           "--sweep-points", "0"], cwd=REPO, capture_output=True, text=True, timeout=300,
                          env={**os.environ, "HYDRAHIL_JIT": "0"})
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "compiled lockstep loop: not run (" in proc.stdout and "node engine" in proc.stdout
