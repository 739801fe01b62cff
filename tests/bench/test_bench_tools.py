"""``python -m bench.book_claims --quick`` and a short ``bench/soak_faults.py`` run, end to end.

Both run as the README shows them, in a subprocess from the repository root.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from hydrahil.faults import KINDS

REPO = Path(__file__).resolve().parents[2]


def bench(module: str, *args: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", module, *args], cwd=REPO, capture_output=True, text=True,
                          timeout=timeout)
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    return proc


def test_book_claims_quick_prints_and_writes_every_chapter(tmp_path):
    out = tmp_path / "claims.json"
    proc = bench("bench.book_claims", "--quick", "--json", str(out))
    assert proc.returncode == 0, proc.stderr[-3000:]
    for heading in ("Chapter 1", "Chapter 2", "Chapter 3"):
        assert heading in proc.stdout
    claims = json.loads(out.read_text())
    assert claims["meta"]["quick"] is True and claims["meta"]["ch1_points"] == 1
    ch1 = claims["ch1"]
    # The linearised loop over every operating point of the robust-stability check
    # (the 162-point grid x stroke positions x flow-gain factors).
    assert ch1["eq39"]["points"] == ch1["eq35"]["points"] == 864
    assert ch1["eq39"]["hurwitz"] and not ch1["eq35"]["hurwitz"] and ch1["eq35"]["unstable_points"] > 0
    assert ch1["eq39"]["linear_mean"] == pytest.approx(ch1["eq39"]["book"], rel=0.05)  # book: 0.0216
    # Over CAN the printed law sampled at 1 ms is unstable; the sampled design is not.
    assert ch1["eq39"]["sampled_1ms_radius"] > 1.0
    assert ch1["can"]["robust-pi"]["itse"] < ch1["can"]["eq39"]["itse"] / 100
    assert ch1["can"]["robust-pi"]["tail_rms_mm"] < 0.1 and ch1["can"]["robust-pi"]["plant_state"] == "running"
    for run in ("ideal", "can"):                          # flatness law on the smooth setpoints
        assert 0.0 < claims["ch2"][run]["rms_mm"] < 0.1
    for case in ("sine/pid", "sine/fsmc", "chaotic/pid", "chaotic/fsmc"):
        row = claims["ch3"][case]
        assert row["book"] > 0 and all(math.isfinite(row[k]) and row[k] > 0 for k in ("ideal", "can")), (case, row)


def test_soak_faults_short_run_injects_every_kind_and_every_reaction_holds(tmp_path):
    out = tmp_path / "soak.json"
    proc = bench("bench.soak_faults", "--minutes", "0.2", "--sample-s", "2", "--json", str(out))
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    soak = json.loads(out.read_text())
    assert soak["exception"] is None and soak["invariant_violations"] == {}
    assert soak["frames"]["balanced"] and soak["frames"]["sent"] > 10_000
    # 12 s simulated: a dozen kinds at random, then the non-finite fault that ends every soak.
    assert set(soak["kinds"]) <= set(KINDS) and len(soak["kinds"]) >= 10 and "non-finite" in soak["kinds"]
    assert sum(row["faults"] for row in soak["kinds"].values()) == soak["faults_scheduled"]
    for kind, row in soak["kinds"].items():
        assert row["judged"] > 0 and row["failed"] == 0, (kind, row["failures"])
    assert soak["plant_state"] == "FAULT"                 # the final non-finite fault latches it
    assert len(soak["samples"]) >= 6
    assert "unhandled exception: none" in proc.stdout
    # A run that was asked for nothing is refused in one line.
    refused = bench("bench.soak_faults", "--minutes", "0")
    assert refused.returncode == 2 and refused.stderr.strip().splitlines()[-1].endswith("--minutes must be > 0.1")
