"""``hydrahil controller --machine`` in real time against the emulated machine on python-can's virtual bus."""
import itertools
import json
import os
import re
import threading

import pytest

from hydrahil import cli
from hydrahil.bus.transport import open_bus
from hydrahil.errors import ConfigError
from hydrahil.machine.controller_run import load_cycle, machine_reference
from hydrahil.machine.emulator import build_machine_emulator
from hydrahil.runtime.realtime import run_realtime

_channels = itertools.count()
CYCLE = "[start]\nlift = 0.1\n[cycle]\nlift = [[0.0, 0.0], [0.5, 80.0], [2.0, 80.0], [2.5, 0.0]]\n"


def test_closed_loop_drives_the_emulated_tractor_on_a_python_can_bus(tmp_path, capsys):
    cycle = tmp_path / "lift.toml"
    cycle.write_text(CYCLE)
    channel = f"hydrahil-machctl-{os.getpid()}-{next(_channels)}"
    emulator = build_machine_emulator("tractor", positions={"lift": 0.1})
    bus = open_bus("virtual", channel)
    stop = threading.Event()
    machine = threading.Thread(target=run_realtime, args=(emulator.group(), bus, None, stop))
    machine.start()
    try:
        code = cli.main(["controller", "--machine", "tractor", "--profile", str(cycle), "-i", "virtual",
                         "-c", channel, "--duration", "3.5", "--json"])
    finally:
        stop.set()
        machine.join()
        bus.shutdown()
    summary = json.loads(capsys.readouterr().out)
    assert code == 0 and summary["claim"] == "claimed" and summary["mode"] == "closed-loop"
    assert summary["commands_sent"] > 50 and emulator.valves[0].commands > 20
    lift, planned = emulator.plant.sensors()["LiftPosition"], machine_reference("tractor", "closed-loop", str(cycle))
    end = planned.position_at("lift", planned.duration_s)
    assert end > 0.2 and abs(lift - end) < 0.01                           # moved up as planned, on the bus' commands
    assert summary["stale_blocks"] == summary["timeouts_seen"] == 0


def test_nobody_on_the_bus_is_an_error(capsys):
    code = cli.main(["controller", "--machine", "excavator", "-i", "virtual", "-c",
                     f"hydrahil-machctl-empty-{os.getpid()}", "--duration", "0.6"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and err[-1] == "error: the machine controller never heard every function's position (POSnn)"


@pytest.mark.parametrize(("text", "message"), [
    ("[cycle]\nwheel = [[0, 0]]\n", "names no function wheel"),
    ("[cycle]\nlift = [[0, 0], [0, 10]]\n", "does not follow"),
    ("[cycle]\nlift = [[0, 120]]\n", "in [-100, 100] %"),
    ("[start]\nlift = 'up'\n[cycle]\nlift = [[0, 0]]\n", "start of lift must be a number"),
    ("[cycle]\n", "gives no function"),
    ("speed = 1\n", "unknown key(s) speed"),
])
def test_bad_cycle_files_are_one_error_each(tmp_path, text, message, capsys):
    path = tmp_path / "cycle.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=re.escape(message)):
        load_cycle(path, "tractor")
    assert cli.main(["controller", "--machine", "tractor", "--profile", str(path), "-i", "virtual", "-c", "x"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:")
