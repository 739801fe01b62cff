"""The nodes' status line: its words, its pace in a log, --quiet and --json."""
from __future__ import annotations

import io
import json
import time
from enum import Enum
from types import SimpleNamespace

from hydrahil.cli import main
from hydrahil.runtime import status_line
from hydrahil.runtime.status_line import StatusLine, status_text


class State(Enum):
    INIT = 0
    RUNNING = 1
    FAIL_SAFE = 2


def fake_node(state: State = State.INIT) -> SimpleNamespace:
    inbox = SimpleNamespace(passed={"ok": 40, "initial": 2}, rejected={"crc": 3})
    return SimpleNamespace(state=state, ticks=120, frames_sent=240, inbox=inbox)


def test_the_line_says_what_the_node_waits_for_then_its_state_and_counts():
    node = fake_node()
    assert "waiting for commands" in status_text("plant", node, "commands", 1.0)
    node.state = State.FAIL_SAFE
    line = status_text("plant", node, "commands", 2.5)
    assert line == "plant:    2.5 s  fail-safe  ticks 120  frames sent 240  accepted 42  rejected 3"


def test_a_canopen_device_shows_its_nmt_state_and_its_frames():
    device = SimpleNamespace(nmt_state="PRE-OPERATIONAL", counts={"frames_sent": 0})
    assert status_text("plant", device, "the master", 1.0) == "plant:    1.0 s  waiting for the master  frames sent 0"
    device.nmt_state = "OPERATIONAL"
    assert "operational  frames sent 0" in status_text("plant", device, "the master", 1.0)


def test_in_a_log_a_line_per_state_change_not_per_redraw(monkeypatch):
    monkeypatch.setattr(status_line, "REDRAW_S", 0.01)
    node, out = fake_node(), io.StringIO()
    with StatusLine("plant", node, "commands", stream=out):
        time.sleep(0.1)                  # ten redraws, one state
        node.state = State.RUNNING
        time.sleep(0.1)
    lines = out.getvalue().splitlines()
    assert [line.split()[3] for line in lines] == ["waiting", "running", "running"], lines
    assert lines[-1].endswith("(stopped)") and "\r" not in out.getvalue()


def test_quiet_writes_nothing():
    out = io.StringIO()
    with StatusLine("plant", fake_node(), "commands", stream=out, enabled=False) as status:
        status.say("started")
        time.sleep(0.05)
    assert out.getvalue() == ""


def test_a_plant_alone_says_it_started_and_waits_for_commands_and_json_stays_alone_on_stdout(capsys):
    assert main(["plant", "-i", "virtual", "-c", "status-json", "--duration", "0.8", "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["role"] == "plant"
    lines = err.splitlines()
    assert lines[0] == "plant: started on Virtual bus channel status-json, for 0.8 s", lines
    assert "waiting for commands" in lines[1] and lines[-1].endswith("(stopped)"), lines


def test_plant_quiet_has_no_status_line(capsys):
    assert main(["plant", "-i", "virtual", "-c", "status-quiet", "--duration", "0.8", "--quiet", "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["role"] == "plant" and err == ""


def test_a_canopen_master_without_devices_says_what_it_waits_for(capsys):
    assert main(["controller", "--device", "cia408", "-i", "virtual", "-c", "status-no-devices",
                 "--duration", "1"]) == 1
    lines = capsys.readouterr().err.splitlines()
    assert lines[1] == ("controller: configuring the cia408 devices at node IDs 16, 17 over SDO: waiting for their "
                        "answers (they run in 'hydrahil plant --device cia408' on the same bus)"), lines
    assert lines[-1].startswith("error: no boot-up from CANopen node 16, 17 within 10 s"), lines
