"""``hydrahil plant`` / ``hydrahil controller`` flags from the README: host tuning, ``--bus-kwargs``.

Each node runs as its own process (host tuning changes the process it runs in) on
python-can's ``virtual`` interface, which needs nothing from the machine.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import can

REPO = Path(__file__).resolve().parents[2]


def node(role: str, *args: str, channel: str = "node-cli") -> dict:
    """``python -m hydrahil ROLE -i virtual ARGS --json``; its summary."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, (str(REPO), os.environ.get("PYTHONPATH")))))
    result = subprocess.run([sys.executable, "-m", "hydrahil", role, "-i", "virtual", "-c", channel,
                             "--duration", "0.2", *args, "--json"],
                            cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


def current_timer_slack_ns() -> int:
    return int(Path("/proc/self/timerslack_ns").read_text())


def test_host_defaults_freeze_gc_and_change_nothing_else():
    host = node("plant")["host"]
    assert host["gc"] == "frozen" and host["gc_frozen_objects"] > 0
    assert host["fifo"] == host["affinity"] == host["slack"] == "not requested"
    assert host["cpus"] == host["previous"]["cpus"]


def test_cpu_timer_slack_and_no_gc_freeze_are_applied_and_reported():
    cpu = sorted(os.sched_getaffinity(0))[-1]
    host = node("plant", "--cpu", str(cpu), "--timer-slack-ns", "1234", "--no-gc-freeze")["host"]
    assert host["gc"] == "enabled" and host["gc_frozen_objects"] == 0
    assert host["affinity"] == "applied" and host["cpus"] == [cpu]
    assert host["slack"] == "applied" and host["timer_slack_ns"] == 1234
    assert host["previous"]["timer_slack_ns"] == current_timer_slack_ns()  # the inherited one
    controller = node("controller", "--cpu", str(cpu))["host"]
    assert controller["affinity"] == "applied" and controller["cpus"] == [cpu]


def test_rt_priority_runs_the_loop_under_sched_fifo_where_permitted():
    host = node("plant", "--rt-priority", "1")["host"]
    try:
        os.sched_param(1)
        permitted = os.geteuid() == 0
    except AttributeError:
        permitted = False
    if permitted:
        assert host["fifo"] == "applied"
        assert host["scheduler"] == "SCHED_FIFO" and host["priority"] == 1
    else:  # refused, and said so
        assert host["fifo"].startswith("refused: ") or host["fifo"] == "applied", host
    assert host["previous"]["scheduler"] == "SCHED_OTHER"


def test_bus_kwargs_reach_the_python_can_bus(tmp_path):
    """``receive_own_messages=True`` makes the virtual bus hand the plant its own frames back."""
    plain = tmp_path / "plain.log"
    echoed = tmp_path / "own.log"
    sent = node("plant", "--log", str(plain))["frames_sent"]
    with can.LogReader(str(plain)) as reader:
        assert sum(1 for _ in reader) == sent  # each frame once, as sent
    sent = node("plant", "--log", str(echoed), "--bus-kwargs", "receive_own_messages=True")["frames_sent"]
    with can.LogReader(str(echoed)) as reader:
        frames = list(reader)
    # Each frame logged as sent and again as received (but those of the last tick or so).
    assert 2 * sent - 5 <= len(frames) <= 2 * sent, (sent, len(frames))
