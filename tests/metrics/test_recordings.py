"""Recordings: every frame on the bus is recorded, decodes with cantools, replays, analyses."""
import json
import subprocess
import sys

import can
import numpy as np
import pytest

from hydrahil.bus.link import CanLink
from hydrahil.commands.analyze import analyze
from hydrahil.commands.common import frame_logger
from hydrahil.drives import VALVE_CYLINDER
from hydrahil.nodes.factory import build_controller_node, build_plant_node, load_matrix
from hydrahil.runtime.lockstep import drive_nodes


def _record(path, duration=0.5, **link_options):
    plant = build_plant_node()
    controller = build_controller_node(reference="step:0.1")
    link = CanLink(1_000_000, seed=1, **link_options)
    with frame_logger(str(path)) as logger:
        drive_nodes({"plant": plant, "controller": controller}, link, duration, logger=logger)
    return plant, controller, link


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_every_sent_frame_is_recorded_and_analysed(tmp_path, suffix):
    path = tmp_path / f"run{suffix}"
    plant, controller, _link = _record(path)
    summary = analyze(path, VALVE_CYLINDER, load_matrix(VALVE_CYLINDER), "step:0.1")
    sent = plant.frames_sent + controller.frames_sent
    # frames still on the wire or in flight at the end are not on the recording yet
    assert sent - 3 <= summary["frames"] <= sent
    assert summary["rejected"] == {"crc": 0, "counter": 0, "length": 0, "wrong_sequence": 0, "sync": 0}
    assert summary["lost"] == 0
    assert summary["duplicate_frames"] == 0 and summary["damage"] is None and summary["format"] == suffix[1:]
    assert summary["controller_reaction_us"]["n"] > 400
    assert 0 < summary["controller_reaction_us"]["p50"] < 1000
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


def _strict(constant):
    raise ValueError(f"not strict JSON: {constant}")


def _rewrite(source, path, copies):
    """``source``'s frames written to ``path``, each as the frames ``copies(msg)`` returns, in time order."""
    frames = sorted((copy for msg in can.LogReader(source) for copy in copies(msg)), key=lambda m: m.timestamp)
    with can.Logger(str(path)) as logger:
        for msg in frames:
            logger.on_message_received(msg)


def _logged_as(msg, channel, is_rx, dt=0.0):
    return can.Message(timestamp=msg.timestamp + dt, arbitration_id=msg.arbitration_id, data=msg.data,
                       is_extended_id=msg.is_extended_id, channel=channel, is_rx=is_rx)


def _without(summary, *keys):
    return {k: v for k, v in summary.items() if k not in ("log", "format", "duplicate_frames", *keys)}


@pytest.mark.parametrize("suffix", [".asc", ".blf", ".log"])
def test_tx_and_rx_copies_of_each_frame_count_once(tmp_path, suffix):
    once = tmp_path / "once.log"
    _record(once, duration=0.2)
    twice = tmp_path / f"twice{suffix}"
    # a logger on two channels of one bus: the sender's TX copy and the receiver's RX copy
    # 40 us apart, the RX copy sometimes stamped first
    _rewrite(once, twice, lambda m: [_logged_as(m, 0, False),
                                     _logged_as(m, 1, True, 40e-6 if m.arbitration_id % 2 else -40e-6)])
    wanted = analyze(once, VALVE_CYLINDER, load_matrix(VALVE_CYLINDER))
    summary = analyze(twice, VALVE_CYLINDER, load_matrix(VALVE_CYLINDER))
    assert sum(summary["rejected"].values()) == 0 and summary["lost"] == 0
    assert summary["duplicate_frames"] == summary["frames"] == wanted["frames"] > 500
    assert _without(summary, "controller_reaction_us", "messages") == _without(wanted, "controller_reaction_us",
                                                                                "messages")
    assert summary["controller_reaction_us"]["n"] == wanted["controller_reaction_us"]["n"]
    assert summary["messages"].keys() == wanted["messages"].keys()


def test_a_record_logged_twice_counts_once_a_frame_sent_twice_does_not(tmp_path):
    once = tmp_path / "once.log"
    _record(once, duration=0.2)
    repeated = tmp_path / "repeated.log"
    _rewrite(once, repeated, lambda m: [m, m])  # the very same record twice
    replayed = tmp_path / "replayed.log"
    command = load_matrix(VALVE_CYLINDER).by_name["ValveCommandFrame"].frame_id
    # a node sending one command frame again 300 us later, logged where the first was
    state = {"done": False}

    def replay(m):
        if m.arbitration_id == command and not state["done"] and m.timestamp > 0.1:
            state["done"] = True
            return [m, _logged_as(m, m.channel, m.is_rx, 300e-6)]
        return [m]

    _rewrite(once, replayed, replay)
    wanted = analyze(once, VALVE_CYLINDER, load_matrix(VALVE_CYLINDER))
    summary = analyze(repeated, VALVE_CYLINDER, load_matrix(VALVE_CYLINDER))
    assert summary["duplicate_frames"] == summary["frames"] == wanted["frames"]
    assert sum(summary["rejected"].values()) == 0
    summary = analyze(replayed, VALVE_CYLINDER, load_matrix(VALVE_CYLINDER))
    assert state["done"]
    assert summary["duplicate_frames"] == 0 and summary["frames"] == wanted["frames"] + 1
    assert sum(summary["rejected"].values()) == 1  # the E2E counter repeats


def test_json_has_null_where_a_figure_is_not_a_number(tmp_path, capsys):
    from hydrahil.commands.common import emit_summary

    emit_summary({"a": float("nan"), "b": [float("inf"), 1.5, 2], "c": {"d": np.float64("nan"), "e": True}},
                 True, "t")
    assert json.loads(capsys.readouterr().out, parse_constant=_strict) == \
        {"a": None, "b": [None, 1.5, 2], "c": {"d": None, "e": True}}
    path = tmp_path / "foreign.log"  # no sensor frame: no controller reaction to measure
    with can.Logger(str(path)) as logger:
        for k in range(5):
            logger.on_message_received(can.Message(timestamp=k * 1e-3, arbitration_id=0x7F0, data=b"\x01"))
    result = subprocess.run([sys.executable, "-m", "hydrahil", "analyze", str(path), "--json"],
                            capture_output=True, text=True, timeout=60)
    summary = json.loads(result.stdout, parse_constant=_strict)
    assert summary["foreign_frames"] == 5 and summary["controller_reaction_us"]["p50"] is None
