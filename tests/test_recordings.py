"""Recordings: every frame on the bus is recorded, decodes with cantools, replays, analyses."""
import json
import subprocess
import sys

import pytest

from hydrahil.bus.link import CanLink
from hydrahil.commands.analyze import analyze
from hydrahil.commands.common import frame_logger
from hydrahil.drives import VALVE_CYLINDER
from hydrahil.nodes.factory import build_controller_node, build_plant_node, load_matrix
from hydrahil.runtime.lockstep import run_lockstep


def _record(path, duration=0.5, **link_options):
    plant = build_plant_node()
    controller = build_controller_node(reference="step:0.1")
    link = CanLink(1_000_000, seed=1, **link_options)
    with frame_logger(str(path)) as logger:
        run_lockstep({"plant": plant, "controller": controller}, link, duration, logger=logger)
    return plant, controller, link


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_every_sent_frame_is_recorded_and_analysed(tmp_path, suffix):
    path = tmp_path / f"run{suffix}"
    plant, controller, link = _record(path)
    summary = analyze(path, VALVE_CYLINDER, load_matrix(VALVE_CYLINDER), "step:0.1")
    sent = plant.frames_sent + controller.frames_sent
    # frames still on the wire or in flight at the end are not on the recording yet
    assert sent - 3 <= summary["frames"] <= sent
    assert summary["rejected"] == {"crc": 0, "counter": 0, "length": 0, "wrong_sequence": 0, "sync": 0} and summary["lost"] == 0
    assert summary["latency_us"]["n"] > 400
    assert 0 < summary["latency_us"]["p50"] < 1000
    assert summary["messages"]["PlantMotion"]["cycle_us"]["p50"] == pytest.approx(1000, abs=5)
    assert summary["itse"] > 0


def test_corrupted_frames_show_up_as_e2e_errors(tmp_path):
    path = tmp_path / "corrupt.log"
    _, _, link = _record(path, corrupt=0.05)
    summary = analyze(path, VALVE_CYLINDER, load_matrix(VALVE_CYLINDER))
    assert link.corrupted > 0
    assert summary["rejected"]["crc"] == link.corrupted


def test_recording_decodes_with_cantools_and_replays_with_can_player(tmp_path):
    path = tmp_path / "run.log"
    _record(path, duration=0.05)
    decoded = subprocess.run([sys.executable, "-m", "cantools", "decode", str(VALVE_CYLINDER.dbc)],
                             stdin=path.open(), capture_output=True, text=True, timeout=60)
    assert decoded.returncode == 0
    assert "PistonPosition:" in decoded.stdout and "ValveCommand:" in decoded.stdout
    replay = subprocess.run([sys.executable, "-m", "can.player", "-i", "virtual", "--ignore-timestamps",
                             str(path)], capture_output=True, text=True, timeout=60)
    assert replay.returncode == 0, replay.stderr


def test_analyze_command_prints_json(tmp_path):
    path = tmp_path / "run.log"
    _record(path, duration=0.1)
    result = subprocess.run([sys.executable, "-m", "hydrahil", "analyze", str(path), "--json"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0
    assert json.loads(result.stdout)["frames"] > 250
