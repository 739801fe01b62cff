"""``python -m bench.cyclic_probe``: the bare cyclic sleeper that gives a soak its host floor."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bench import cyclic_probe

REPO = Path(__file__).resolve().parents[2]
PERIOD_S = 2e-3


def test_every_deadline_is_woken_for_or_counted_as_skipped():
    figures = cyclic_probe.probe(0.2, PERIOD_S)
    assert figures["deadlines"] == 100
    assert figures["misses"] == figures["overruns"] + figures["skipped"]
    assert 0.0 <= figures["late_p50_us"] <= figures["late_p99_us"] <= figures["late_max_us"]


def test_a_stall_is_counted_as_skipped_periods_and_one_late_wake_up(monkeypatch):
    sleep, calls = time.sleep, [0]

    def stalled_once(seconds):
        calls[0] += 1
        sleep(seconds + (3.7 * PERIOD_S if calls[0] == 10 else 0.0))

    monkeypatch.setattr(cyclic_probe.time, "sleep", stalled_once)
    figures = cyclic_probe.probe(0.2, PERIOD_S)
    assert figures["deadlines"] == 100                      # the lost periods are counted, not dropped
    assert figures["skipped"] >= 3 and figures["overruns"] >= 1
    assert figures["late_max_us"] > PERIOD_S / 2 * 1e6


@pytest.mark.parametrize("argv, message", [
    (["--seconds", "0"], "--seconds: must be > 0"),
    (["--seconds", "nan"], "--seconds: must be > 0"),
    (["--period-ms", "0"], "--period-ms: must be 0.1..1000"),
])
def test_bad_input_is_an_error_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        cyclic_probe.parse_args(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "error:" in err and message in err and "Traceback" not in err


def test_command_prints_one_json_object():
    proc = subprocess.run([sys.executable, "-m", "bench.cyclic_probe", "--seconds", "0.1", "--period-ms", "5"],
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    figures = json.loads(proc.stdout)
    assert figures["deadlines"] == 20 and figures["period_s"] == 0.005


def _probe(*argv):
    return subprocess.run([sys.executable, "-m", "bench.cyclic_probe", "--seconds", "0.1", "--period-ms", "5", *argv],
                          cwd=REPO, capture_output=True, text=True, timeout=60)


def test_default_scheduling_unless_a_priority_is_given():
    proc = _probe()
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["real_time"] is False


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0, reason="SCHED_FIFO needs root")
def test_rt_priority_switches_the_probe_to_sched_fifo():
    proc = _probe("--rt-priority", "1")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["real_time"] is True


def test_a_refused_priority_is_one_error_line_and_no_figures():
    proc = _probe("--rt-priority", "1000")
    assert proc.returncode == 2
    assert proc.stderr.startswith("error: SCHED_FIFO at 1000:") and "Traceback" not in proc.stderr
    assert proc.stdout == ""
