"""The control socket: a running plant process steered by ``hydrahil ctl``; requests applied at a tick."""
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hydrahil.errors import ConfigError
from hydrahil.run_spec import RunSpec
from hydrahil.stimulus.control import ControlStage, parse_request

REPO = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, (str(REPO), os.environ.get("PYTHONPATH")))))


def hydrahil(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "hydrahil", *args], cwd=REPO, env=ENV, capture_output=True,
                          text=True, timeout=timeout)


def ctl(path, *words):
    result = hydrahil("ctl", str(path), *words)
    assert result.returncode == 0 and "Traceback" not in result.stderr, result.stderr
    return json.loads(result.stdout)


def test_a_running_plant_is_steered_through_its_socket(tmp_path):
    path = tmp_path / "plant.sock"
    plant = subprocess.Popen([sys.executable, "-m", "hydrahil", "plant", "-i", "virtual", "-c", "ctl-test",
                              "--duration", "20", "--control", str(path), "--json"],
                             cwd=REPO, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not path.exists():
            assert plant.poll() is None, plant.communicate()[1]
            assert time.monotonic() < deadline, "no control socket"
            time.sleep(0.05)
        answer = ctl(path, "set-input", "load_force", "-800")
        assert answer["ok"] and answer["parameter"] == "F0" and answer["value"] == -800.0 and answer["t_s"] > 0
        assert ctl(path, "set-param", "Ps", "12e6")["parameter"] == "Ps"
        fault = ctl(path, "fault", "start", "drop", "message=PlantMotion")
        assert fault["fault"] == f"drop:{fault['t_s']:g}:inf:message=PlantMotion"
        refused = hydrahil("ctl", str(path), "set-param", "colour", "1")
        lines = [line for line in refused.stderr.splitlines() if line.strip()]
        assert refused.returncode != 0 and len(lines) == 1 and lines[0].startswith("error:"), refused.stderr
        assert "no parameter 'colour'" in lines[0]
        time.sleep(0.1)   # PlantMotion goes every 1 ms
        so_far = ctl(path, "summary")["summary"]
        assert so_far["faults_active"] == [fault["fault"]]
        assert so_far["frames_withheld_by_control_faults"] >= 50
        assert [c["command"] for c in so_far["control"]] == [
            "set-input load_force -800", "set-param Ps 1.2e+07", f"fault start {fault['fault']}"]
        assert ctl(path, "fault", "clear")["cleared"] == 1
        cleared = ctl(path, "summary")["summary"]
        assert cleared["faults_active"] == []
        time.sleep(0.1)
        assert ctl(path, "summary")["summary"]["frames_withheld_by_control_faults"] == \
            cleared["frames_withheld_by_control_faults"]
        times = [c["t_s"] for c in ctl(path, "summary")["summary"]["control"]]
        assert times == sorted(times)
    finally:
        plant.send_signal(2)
        out, err = plant.communicate(timeout=60)
    assert plant.returncode == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert len(summary["control"]) == 4 and summary["control"][-1]["command"] == "fault clear"
    assert not path.exists()


def test_ctl_without_a_plant_is_one_error_line(tmp_path):
    result = hydrahil("ctl", str(tmp_path / "none.sock"), "summary")
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode != 0 and len(lines) == 1 and "no control socket" in lines[0], result.stderr


def test_requests_wait_for_the_next_tick():
    node = RunSpec(record=False).plant_node()
    stage = ControlStage(node)
    node.start(0.0, lambda msg: None)
    request = parse_request(b'{"command": "set-input", "args": ["supply_pressure", "1.5e7"]}\n')
    stage.inbox.append(request)
    assert not request.done.is_set() and node.plant.params.Ps != 1.5e7
    node.on_tick(0.001)
    assert request.done.is_set() and request.answer == {"ok": True, "t_s": 0.001, "parameter": "Ps", "value": 1.5e7}
    assert node.plant.params.Ps == 1.5e7


@pytest.mark.parametrize(("line", "fragment"), [
    (b"nonsense\n", "not one JSON line"),
    (b'{"command": "jump"}\n', "unknown command 'jump'"),
    (b'{"command": "set-param", "args": ["Ps"]}\n', "set-param takes NAME VALUE"),
    (b'{"command": "set-param", "args": ["Ps", "lots"]}\n', "is not a number"),
    (b'{"command": "fault", "args": ["start", "drop", "sender=controller"]}\n', "not sender=controller"),
    (b'{"command": "fault", "args": ["start", "wobble"]}\n', "unknown fault kind"),
])
def test_bad_requests_are_refused(line, fragment):
    with pytest.raises(ConfigError) as caught:
        parse_request(line)
    assert fragment in str(caught.value)
