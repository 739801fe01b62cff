"""The raw python-can echo pair of the benches: its ``--rt-priority`` takes effect after its start-up."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SCHED_FIFO = 1  # policy field of /proc/PID/stat


def policy(pid: int) -> int:
    """Scheduling policy of ``pid`` (field 41 of ``/proc/PID/stat``)."""
    stat = Path(f"/proc/{pid}/stat").read_text()
    return int(stat.rsplit(")", 1)[1].split()[38])


def start_peer(*argv) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(REPO / "bench" / "echo_peer.py"), "-i", "virtual", "-c",
                             f"echo-pair-{os.getpid()}", *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=REPO)


@pytest.mark.parametrize("argv, expected", [
    ((), 0),
    pytest.param(("--rt-priority", "1"), SCHED_FIFO,
                 marks=pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0,
                                          reason="SCHED_FIFO needs root")),
])
def test_peer_runs_at_the_policy_asked_once_its_bus_is_open(argv, expected):
    peer = start_peer(*argv)
    try:
        assert peer.stdout.readline().strip() == "ready", peer.stderr.read()
        assert policy(peer.pid) == expected
    finally:
        peer.send_signal(signal.SIGTERM)
        out, err = peer.communicate(timeout=10)
    assert peer.returncode == 0, err
    assert out.startswith("answered 0")
