"""``python -m bench.soak``: its command line (bad input is an ``error:`` line) and its printed line."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from bench import soak

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("argv, message", [
    (["--minutes", "0"], "--minutes: must be > 0"),
    (["--minutes", "nan"], "--minutes: must be > 0"),
    (["--interval", "-1"], "--interval: must be > 0"),
    (["--rt-priority", "100"], "--rt-priority: must be 0"),
    (["--rt-priority", "-1"], "--rt-priority: must be 0"),
    (["-c", "10.0.0.1"], "not a multicast group"),
    (["-c", "example.org"], "not an IP address"),
    (["--json", "/nonexistent-folder/x.json"], "does not exist"),
    (["--duration", "5"], "plant child"),
    (["--plant"], "--plant needs --duration"),
    (["--fifo-only", "--rt-priority", "0"], "--fifo-only needs a SCHED_FIFO priority"),
])
def test_bad_input_is_an_error_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        soak.parse_args(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "error:" in err and message in err and "Traceback" not in err


def test_defaults():
    args = soak.parse_args([])
    assert (args.minutes, args.rt_priority, args.interval, args.json, args.plant) == (10.0, 10, 10.0, None, False)
    assert soak.parse_args(["--rt-priority", "0"]).rt_priority == 0
    assert not args.fifo_only and soak.parse_args(["--fifo-only"]).fifo_only
    plant = soak.parse_args(["--plant", "--duration", "3"])
    assert plant.rt_priority is None and plant.duration == 3.0  # the plant child: FIFO only when given


def test_help_names_the_options():
    proc = subprocess.run([sys.executable, "-m", "bench.soak", "--help"], cwd=REPO, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0
    for option in ("--minutes M", "--rt-priority N", "--interval S", "--json FILE"):
        assert option in proc.stdout
    assert "--plant" not in proc.stdout and "--duration" not in proc.stdout


def test_line_holds_every_figure():
    figures = {"plant_deadlines": 60000, "plant_tick_late_us": {"p50": 4.5, "p99": 88.1, "max": 881.4},
               "plant_overruns": 7, "plant_skipped": 6, "controller_misses": 77, "controller_cycles": 61000,
               "echo_round_trip_us": {"p50": 244.1, "p99": 601.2, "max": 1532.0, "lost": 0},
               "rss_growth_mb_per_min": 0.026, "controller_rss_growth_mb_per_min": 0.0,
               "host_floor": {"deadlines": 60000, "misses": 3, "late_p99_us": 85.8, "steal_ms": 40.0}}
    line = soak.deadline_line("fifo", figures)
    for part in ("60000 deadlines", "p50 4.5 p99 88.1 max 881 us", "overruns 7", "skipped 6",
                 "misses 77 of 61000", "echo p50 244.1 p99 601.2 us, lost 0",
                 "bare sleeper misses 3 of 60000 (p99 85.8 us), steal 40 ms",
                 "RSS growth plant 0.026 controller 0.000 MiB/min"):
        assert part in line, (part, line)
    no_echo = soak.deadline_line("default", {**figures, "echo_round_trip_us": None,
                                             "rss_growth_mb_per_min": math.nan})
    assert "echo p50 nan" in no_echo and "plant nan" in no_echo
