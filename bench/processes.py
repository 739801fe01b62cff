"""Child processes of the cross-process phases, all inside one private network namespace."""
from __future__ import annotations

import json
import subprocess
import sys
import time

from bench.namespace import REPO, child_env, helpers
from bench.progress import note
from hydrahil.drives import get_drive
from hydrahil.nodes.factory import load_matrix

STARTUP_S = 60.0      # longest wait for the controller's first frame (it designs its law first) [s]
PATIENT_CYCLES = 200  # node watchdogs: a starved process must not flip them into fail-safe
HYDRAHIL = [sys.executable, "-m", "hydrahil"]


class Processes:
    """Processes started in namespace ``netns``; on exit, those still running are killed by pid."""

    def __init__(self, netns: str):
        self.netns = netns
        self.procs: list[subprocess.Popen] = []

    def start(self, argv: list, **kwargs) -> subprocess.Popen:
        """Start ``argv`` in the namespace, from the repository root (text pipes)."""
        proc = helpers().popen_in(self.netns, argv, cwd=REPO, env=child_env(), **kwargs)
        self.procs.append(proc)
        return proc

    def start_controller(self, channel: str, fifo_priority: int | None = None) -> subprocess.Popen:
        """``hydrahil controller`` on ``udp_multicast``, returned once its frames are heard."""
        status_id = load_matrix(get_drive("valve-cylinder")).by_name["ControllerStatus"].frame_id
        proc = self.start([*HYDRAHIL, "controller", "-i", "udp_multicast", "-c", channel, "--json",
                           "--stale-cycles", str(PATIENT_CYCLES), *host_flags(fifo_priority)])
        t0 = time.monotonic()
        if not helpers().wait_for_frame(self.netns, status_id, timeout=STARTUP_S, channel=channel):
            raise RuntimeError(f"no frame of hydrahil controller after {STARTUP_S} s")
        note(f"controller on the bus after {time.monotonic() - t0:.1f} s")
        return proc

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        for proc in self.procs:
            if proc.poll() is None:
                proc.kill()
            try:
                proc.communicate(timeout=5)
            except (subprocess.TimeoutExpired, ValueError):
                pass


def host_flags(fifo_priority: int | None) -> list[str]:
    """``--rt-priority`` flags for ``fifo_priority`` (None: none) of every process of the benches: the
    nodes (``hydrahil plant``/``controller``), the echo pair and the bare sleeper, each of which
    takes the priority itself once it is set up."""
    return [] if fifo_priority is None else ["--rt-priority", str(fifo_priority)]


def last_json(proc: subprocess.Popen, label: str, timeout: float) -> dict:
    """The JSON object on the last stdout line of ``proc`` once it ended with 0."""
    out, err = proc.communicate(timeout=timeout)
    lines = [line for line in out.splitlines() if line.strip()]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"{label} exited with {proc.returncode}: {err.strip()[-2000:]}")
    return json.loads(lines[-1])
