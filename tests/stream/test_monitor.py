"""``hydrahil monitor``: the dashboard a running bench's stream feeds, as a script and a person use it."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from stream_harness import Receiver
from test_cli_errors import assert_one_line_error, hydrahil

from hydrahil.cli import main
from hydrahil.monitor.dashboard import BenchView


def sample(node: str, stamp: float, bits: int, **values) -> bytes:
    return json.dumps({"timestamp": stamp, node: {"bits_sent": bits, **values},
                       "stream": {"sent": 1, "dropped": 0}}).encode()


def test_the_bus_load_is_the_nodes_bits_over_a_second():
    view = BenchView(bitrate=500_000)
    for k in range(21):   # two nodes, 100 kbit/s and 50 kbit/s, a sample every 50 ms
        view.feed(sample("plant", 100.0 + 0.05 * k, 5_000 * k))
        view.feed(sample("controller", 100.0 + 0.05 * k, 2_500 * k))
    assert view.bus_load() == pytest.approx(150_000 / 500_000)


def test_what_is_no_sample_is_counted_not_shown():
    view = BenchView()
    for junk in (b"not json", b"[1, 2]", b'{"plant": {}}', b'{"timestamp": "x", "plant": {}}'):
        view.feed(junk)
    view.feed(sample("plant", 1.0, 0, PistonPosition=0.1, faults={"FaultCommandTimeout": 1, "FaultEndStop": 0},
                     injected={"noise@0.5s": 0, "drop@1s": 1}))
    assert (view.ignored, view.datagrams) == (4, 1)
    assert view.signals() == [("plant", "PistonPosition", 0.1)]
    assert view.active_faults() == [("plant", "FaultCommandTimeout", 1), ("plant", "drop@1s", 1)]


def test_without_rich_the_monitor_is_one_error_line_naming_the_extra(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "rich", None)   # import rich raises ImportError
    assert main(["monitor", "--once", "--wait", "0.1"]) == 1
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "hydrahil[monitor]" in lines[0], lines


def test_no_stream_and_a_bad_address_are_one_error_line():
    with Receiver() as taken:   # a port nobody streams to: taken here, so the monitor cannot listen either
        assert_one_line_error(hydrahil("monitor", "--listen", taken.address, "--once", "--wait", "0.2"),
                              "cannot listen there", 1)
    assert_one_line_error(hydrahil("monitor", "--listen", "127.0.0.1:19", "--once", "--wait", "0.3"),
                          "no datagram on 127.0.0.1:19 within 0.3 s: start the bench with --stream 127.0.0.1:19", 1)
    assert_one_line_error(hydrahil("monitor", "--listen", "localhost", "--once"), "expected HOST:PORT", 2)


def test_once_on_a_port_of_something_else_is_one_error_line():
    with Receiver() as probe:
        address = probe.address   # a free port on this machine
    host, port = address.rsplit(":", 1)
    sender = subprocess.Popen([sys.executable, "-c", (
        "import socket, time\n"
        "s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n"
        f"for _ in range(60): s.sendto(b'hello', ({host!r}, {port})); time.sleep(0.05)\n")])
    try:
        assert_one_line_error(hydrahil("monitor", "--listen", address, "--once", "--collect", "0.5", "--wait", "10"),
                              f"datagrams on {address} were no samples of a hydrahil --stream", 1)
    finally:
        sender.wait(timeout=30)


def free_port() -> int:
    with Receiver() as receiver:
        return int(receiver.address.rsplit(":", 1)[1])


def test_once_prints_a_running_demos_snapshot():
    address = f"127.0.0.1:{free_port()}"
    demo = subprocess.Popen([sys.executable, "-m", "hydrahil", "demo", "--duration", "8", "--plot", "none",
                             "--stream", address], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        result = subprocess.run([sys.executable, "-m", "hydrahil", "monitor", "--listen", address, "--once",
                                 "--collect", "1.5", "--wait", "30"], capture_output=True, text=True, timeout=60,
                                env={**os.environ, "COLUMNS": "120"})
    finally:
        demo.wait(timeout=60)
    assert result.returncode == 0, result.stderr
    screen = result.stdout
    for shown in ("nodes", "E2E verdicts", "tick lateness", "signals (last values)", "faults active",
                  "bus load", "plant", "controller", "running", "PistonPosition", "ValveCommand", "<100us"):
        assert shown in screen, (shown, screen)
