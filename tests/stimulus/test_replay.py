"""Replay: a recording's frames at their times, counters and CRCs renewed, remapped and filtered."""
import json
import subprocess
import sys

import can
import cantools
import pytest
from restbus_harness import DBC
from test_damaged_recordings import python_can_logs  # noqa: F401 (a fixture)

from hydrahil.bus.link import CanLink
from hydrahil.errors import ConfigError
from hydrahil.metrics.log_files import LogFile
from hydrahil.runtime.lockstep import drive_nodes
from hydrahil.stimulus.replay import ReplayOptions, build_replay

import dbc_e2e  # isort: skip  (tests/dbc_only, put on the path by restbus_harness)

DATABASE = cantools.database.load_file(str(DBC))
BRAKE = DATABASE.get_message_by_name("BrakeE2E")
LIGHT = DATABASE.get_message_by_name("DisplayLight")


class Collected:
    def __init__(self):
        self.frames = []

    def on_message_received(self, msg):
        self.frames.append((msg.timestamp, msg.arbitration_id, bytes(msg.data)))


@pytest.fixture()
def machine_recording(tmp_path):
    """20 ms of BrakeE2E as a machine with another data ID sent it (its CRCs wrong here, its counter
    stuck), a DisplayLight frame, and frames of ID 0x100 (here the plant's PlantMotion), at 10 ms."""
    path = tmp_path / "machine.log"
    stale = bytes(BRAKE.encode({"BrakeCrc": 0x5A, "BrakeCounter": 3, "BrakePressure": 20.0}, strict=False))
    with can.Logger(str(path)) as log:
        for k in range(20):
            t = 1000.0 + 0.01 * k
            log.on_message_received(can.Message(timestamp=t, arbitration_id=BRAKE.frame_id, is_extended_id=False,
                                                data=stale))
            log.on_message_received(can.Message(timestamp=t + 0.002, arbitration_id=0x100, is_extended_id=False,
                                                data=bytes(8)))
        log.on_message_received(can.Message(timestamp=1000.05, arbitration_id=LIGHT.frame_id, is_extended_id=False,
                                            data=bytes(1)))
    return path


def replayed(node, duration=0.25):
    collected = Collected()
    drive_nodes({"replay": node}, CanLink(None), duration, logger=collected)
    return collected.frames


def test_replayed_e2e_frames_carry_fresh_counters_and_crcs(machine_recording):
    assert not any(dbc_e2e.crc_ok(BRAKE, msg.data) for msg in LogFile(machine_recording)
                   if msg.arbitration_id == BRAKE.frame_id)
    node = build_replay(machine_recording, DBC, own=((0x100, False),))
    frames = [f for f in replayed(node) if f[1] == BRAKE.frame_id]
    assert len(frames) == 20
    assert all(dbc_e2e.crc_ok(BRAKE, data) for _, _, data in frames)
    assert [dbc_e2e.counter_of(BRAKE, data) for _, _, data in frames] == [(1 + k) % 16 for k in range(20)]
    assert {BRAKE.decode(data)["BrakePressure"] for _, _, data in frames} == {20.0}
    assert [round(t, 6) for t, _, _ in frames] == [round(0.01 * k, 6) for k in range(20)]   # recorded timing
    summary = node.summary()["replay"]
    assert summary["own_messages_left_out"] == 20 and summary["reprotected"] == 20 and summary["frames_sent"] == 21


def test_frames_are_remapped_and_filtered(machine_recording):
    options = ReplayOptions(remap=(("0x100", "0x7A0"), ("DisplayLight", "DisplayRequest")), drop=("BrakeE2E",))
    node = build_replay(machine_recording, DBC, options, own=((0x100, False),))
    ids = [frame_id for _, frame_id, _ in replayed(node)]
    assert ids.count(0x7A0) == 20 and ids.count(DATABASE.get_message_by_name("DisplayRequest").frame_id) == 1
    assert BRAKE.frame_id not in ids and 0x100 not in ids
    only = build_replay(machine_recording, DBC, ReplayOptions(only=("DisplayLight",)))
    assert [frame_id for _, frame_id, _ in replayed(only)] == [LIGHT.frame_id]
    assert only.summary()["replay"]["filtered"] == 40


def test_bad_replay_options_are_refused(machine_recording, tmp_path):
    with pytest.raises(ConfigError, match="--replay-map Nothing: neither a frame ID nor a message of the DBC"):
        build_replay(machine_recording, DBC, ReplayOptions(remap=(("Nothing", "0x1"),)))
    with pytest.raises(ConfigError, match="no frame left to replay"):
        build_replay(machine_recording, DBC, ReplayOptions(only=("0x7FF",)))
    with pytest.raises(ConfigError, match="recording not found"):
        build_replay(tmp_path / "none.log", DBC)


def test_python_can_logs_replay_at_their_timing(python_can_logs):  # noqa: F811 (the fixture)
    replayed_logs = 0
    for path in python_can_logs:
        try:
            node = build_replay(path, DBC)
        except ConfigError as exc:   # a damaged or empty test file: one line saying so
            assert str(path.name) in str(exc) or "recording" in str(exc), exc
            continue
        times = [t for t, *_ in node.frames]
        horizon = min(times[-1], 1.0)
        sent = replayed(node, horizon + 0.002)
        assert len(sent) == sum(t <= horizon + 0.002 for t in times), path.name
        assert all(abs(t_sent - t) <= 1e-3 + 1e-9 for (t_sent, *_), t in zip(sent, times, strict=False)), path.name
        replayed_logs += 1
    assert replayed_logs >= 10


def test_demo_replays_its_own_recording_beside_the_loop(tmp_path):
    own = tmp_path / "own.asc"
    first = subprocess.run([sys.executable, "-m", "hydrahil", "demo", "--clock", "virtual", "--duration", "0.2",
                            "--rest-bus", str(DBC), "--log", str(own), "--plot", "none"],
                           capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    again = subprocess.run([sys.executable, "-m", "hydrahil", "demo", "--clock", "virtual", "--duration", "0.2",
                            "--replay", str(own), "--replay-dbc", str(DBC), "--plot", "none", "--json"],
                           capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    summary = json.loads(again.stdout.strip().splitlines()[-1])
    replay = summary["replay"]
    assert replay["frames_sent"] > 0 and replay["reprotected"] > 0 and replay["own_messages_left_out"] > 0
    assert summary["rejected_at_plant"] == 0 and summary["rejected_at_controller"] == 0
