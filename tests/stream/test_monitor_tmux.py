"""``hydrahil monitor`` as a person uses it: in a terminal (tmux), beside a running demo, screen captured."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from stream_harness import Receiver

REPO = Path(__file__).resolve().parents[2]
#: What the screen must show once the demo streams: the panels, both nodes running, a bound signal's value.
SHOWN = ("hydrahil monitor", "nodes", "E2E verdicts", "tick lateness", "signals (last values)", "faults active",
         "controller", "plant", "running", "PistonPosition", "PressureA", "ValveCommand")


@pytest.fixture()
def tmux():
    """``tmux`` on a server of this test's own (its socket named by the process), killed afterwards."""
    if shutil.which("tmux") is None:
        if os.environ.get("CI") == "true":
            pytest.fail("tmux is not installed on CI: the monitor's terminal test needs it")
        pytest.skip("tmux is not installed")
    server = f"hydrahil-test-{os.getpid()}"

    def run(*args: str) -> str:
        done = subprocess.run(["tmux", "-L", server, *args], capture_output=True, text=True, timeout=10)
        assert done.returncode == 0, f"tmux {' '.join(args)}: {done.stderr.strip()}"
        return done.stdout
    yield run
    subprocess.run(["tmux", "-L", server, "kill-server"], capture_output=True, timeout=10)


def test_the_monitor_shows_a_running_demos_values(tmux):
    with Receiver() as probe:
        address = probe.address   # a free port on this machine
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    demo = subprocess.Popen([sys.executable, "-m", "hydrahil", "demo", "--duration", "15", "--plot", "none",
                             "--stream", address], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    try:
        # rich takes COLUMNS and LINES (pytest's) over the pane's own size
        command = (f"env -u COLUMNS -u LINES PYTHONPATH={env['PYTHONPATH']} {sys.executable} -m hydrahil monitor "
                   f"--listen {address} --wait 30")
        tmux("new-session", "-d", "-s", "monitor", "-x", "120", "-y", "60", command)
        screen, seen = "", []
        give_up = time.monotonic() + 60
        while time.monotonic() < give_up:
            time.sleep(0.5)
            screen = tmux("capture-pane", "-p", "-t", "monitor")
            if all(text in screen for text in SHOWN):
                seen.append(screen)
                if len(seen) == 3:
                    break
        assert all(text in screen for text in SHOWN), screen
        plant_ticks = [_ticks(s, "plant") for s in seen]
        assert plant_ticks == sorted(plant_ticks) and plant_ticks[0] < plant_ticks[-1], seen   # live: it moves
    finally:
        demo.terminate()
        demo.wait(timeout=30)


def _ticks(screen: str, node: str) -> int:
    """The ticks column of ``node``'s row in the nodes table."""
    for line in screen.splitlines():
        cells = [c.strip() for c in line.replace("┃", "│").split("│")]
        if len(cells) > 5 and cells[1] == node and cells[2] in ("running", "init", "fail-safe", "fault"):
            return int(cells[4])
    raise AssertionError(f"no row of {node} in\n{screen}")
