"""MDF4 recordings: raw frames, decoded signals and traces, read back by asammdf, python-can and analyze."""
import json
import os
import signal
import subprocess
import sys
import time

import can
import numpy as np
import pytest
from asammdf import MDF

from hydrahil.bus.link import CanLink
from hydrahil.commands.analyze import analyze
from hydrahil.drives import VALVE_CYLINDER
from hydrahil.errors import ConfigError
from hydrahil.metrics.mdf4 import Mdf4Recorder
from hydrahil.nodes.factory import build_controller_node, build_plant_node, load_matrix
from hydrahil.run_spec import frame_logger
from hydrahil.runtime.lockstep import drive_nodes

HYDRAHIL = [sys.executable, "-m", "hydrahil"]


class _Tee(can.Listener):
    """Hands every frame to the recorder and keeps a copy."""

    def __init__(self, recorder):
        self.recorder, self.frames = recorder, []

    def on_message_received(self, msg):
        self.frames.append(msg)
        self.recorder.on_message_received(msg)


def _record(path, duration=0.3):
    codec = load_matrix(VALVE_CYLINDER)
    plant = build_plant_node()
    controller = build_controller_node(reference="step:0.1")
    with frame_logger(str(path), codec, {"plant": plant, "controller": controller}) as recorder:
        tee = _Tee(recorder)
        drive_nodes({"plant": plant, "controller": controller}, CanLink(1_000_000, seed=1), duration, logger=tee)
    return codec, plant, controller, tee.frames


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("mdf4") / "run.mf4"
    return (path, *_record(path))


def _group(mdf, acq_name):
    found = [i for i, g in enumerate(mdf.groups) if g.channel_group.acq_name == acq_name]
    assert len(found) == 1, [g.channel_group.acq_name for g in mdf.groups]
    return found[0]


def test_raw_frames_are_an_asam_bus_logging_group(recorded):
    path, _codec, _plant, _controller, frames = recorded
    with MDF(path) as mdf:
        assert mdf.version >= "4.10"
        raw = mdf.get("CAN_DataFrame", raw=True)
        samples = raw.samples
        assert len(samples) == len(frames) > 1000
        assert list(samples["CAN_DataFrame.ID"]) == [m.arbitration_id for m in frames]
        assert list(samples["CAN_DataFrame.DLC"]) == [m.dlc for m in frames]
        assert list(samples["CAN_DataFrame.IDE"]) == [int(m.is_extended_id) for m in frames]
        assert list(samples["CAN_DataFrame.Dir"]) == [0 if m.is_rx else 1 for m in frames]
        assert set(samples["CAN_DataFrame.BusChannel"]) == {0}
        for row, msg in zip(samples, frames, strict=True):
            assert bytes(row["CAN_DataFrame.DataBytes"][:row["CAN_DataFrame.DataLength"]]) == bytes(msg.data)
        # a lockstep run's clock starts at 0: the file's time is the frames' own
        np.testing.assert_allclose(raw.timestamps, [m.timestamp for m in frames], rtol=0, atol=1e-9)
        assert "hydrahil run" in mdf.header.comment and "raw CAN frames" in mdf.header.comment


def test_decoded_signals_equal_the_frames_decoded_with_the_dbc(recorded):
    path, codec, _plant, _controller, frames = recorded
    with MDF(path) as mdf:
        for name in ("PlantMotion", "ValveCommandFrame", "PlantStatus"):
            message = codec.by_name[name]
            mine = [m for m in frames if m.arbitration_id == message.frame_id]
            group = _group(mdf, name)
            assert name in mdf.groups[group].channel_group.comment
            for signal_name in message.signal_names:
                channel = mdf.get(signal_name, group)
                assert channel.unit == (message.message.get_signal_by_name(signal_name).unit or "")
                np.testing.assert_allclose(channel.timestamps, [m.timestamp for m in mine], rtol=0, atol=1e-9)
                np.testing.assert_array_equal(channel.samples, [message.decode(m.data)[signal_name] for m in mine])
        assert mdf.get("PistonPosition", _group(mdf, "PlantMotion")).unit == "m"


def test_the_plant_and_controller_traces_are_channels_with_their_units(recorded):
    path, _codec, plant, controller, _frames = recorded
    with MDF(path) as mdf:
        for node_name, node in (("plant", plant), ("controller", controller)):
            group = _group(mdf, node_name)
            trace = node.trace
            assert len(trace) > 200
            for column in trace.columns[1:]:
                channel = mdf.get(f"{node_name}.{column.name}", group)
                assert channel.unit == column.unit and channel.comment
                np.testing.assert_array_equal(channel.samples, trace[column.name])
        states = [c for c in plant.trace.columns if c.role == "state"]
        assert {c.unit for c in states} >= {"m", "m/s", "Pa"}
        position = mdf.get("plant.x", _group(mdf, "plant"))
        assert "true plant state" in position.comment
        # plant trace time 0 is the engine's start (0 on the lockstep clock): on the frames' time axis
        np.testing.assert_allclose(position.timestamps, plant.trace.time, rtol=0, atol=1e-12)


def test_extract_bus_logging_with_the_dbc_gives_the_same_values(recorded):
    path, codec, _plant, _controller, _frames = recorded
    with MDF(path) as mdf:
        extracted = mdf.extract_bus_logging({"CAN": [(str(VALVE_CYLINDER.dbc), 0)]})
        for name in ("PistonPosition", "PressureA", "ValveCommand", "SpoolPosition"):
            message = codec.message_for_signal(name).name
            mine = mdf.get(name, _group(mdf, message))
            theirs = extracted.get(name)
            np.testing.assert_allclose(theirs.timestamps, mine.timestamps, rtol=0, atol=1e-9)
            np.testing.assert_allclose(theirs.samples, mine.samples, rtol=1e-12, atol=1e-12)
        extracted.close()


def test_python_can_reads_the_frames_back(recorded):
    path, _codec, _plant, _controller, frames = recorded
    with MDF(path) as mdf:
        start = mdf.header.start_time.timestamp()
    back = list(can.LogReader(str(path)))   # python-can's MF4Reader, chosen by the suffix
    assert len(back) == len(frames)
    for read, sent in zip(back, frames, strict=True):
        assert read.arbitration_id == sent.arbitration_id and bytes(read.data) == bytes(sent.data)
        assert read.is_rx == sent.is_rx and read.is_extended_id == sent.is_extended_id
        assert read.timestamp - start == pytest.approx(sent.timestamp, abs=1e-6)


def test_analyze_reads_an_mf4_as_the_other_formats(recorded):
    path, codec, _plant, _controller, frames = recorded
    summary = analyze(path, VALVE_CYLINDER, codec, "step:0.1")
    assert summary["format"] == "mf4" and summary["damage"] is None
    assert summary["frames"] == len(frames)
    assert summary["rejected"] == {"crc": 0, "counter": 0, "length": 0, "wrong_sequence": 0, "sync": 0}
    assert summary["controller_reaction_us"]["n"] > 200
    assert summary["messages"]["PlantMotion"]["cycle_us"]["p50"] == pytest.approx(1000, abs=5)


def test_a_run_that_fails_keeps_every_frame_recorded_so_far(tmp_path):
    path = tmp_path / "failed.mf4"
    codec = load_matrix(VALVE_CYLINDER)
    message = codec.by_name["PlantMotion"]
    count = 3 * 4096 + 17    # three chunks moved into asammdf's buffer, and a part of one
    with pytest.raises(RuntimeError), frame_logger(str(path), codec) as recorder:
        for k in range(count):
            data = message.encode({"PistonPosition": 1e-5 * k, "PistonVelocity": 0.0})
            recorder.on_message_received(can.Message(timestamp=1e-3 * k, arbitration_id=message.frame_id,
                                                     is_extended_id=False, data=data))
        raise RuntimeError("a fault in the run")
    with MDF(path) as mdf:
        assert len(mdf.get("CAN_DataFrame", raw=True).samples) == count
        position = mdf.get("PistonPosition")
        assert position.samples[-1] == pytest.approx(1e-5 * (count - 1), abs=1e-6)


def test_a_decoding_that_fails_leaves_the_frames_written_and_one_warning(tmp_path, capsys, monkeypatch):
    path = tmp_path / "undecoded.mf4"
    codec = load_matrix(VALVE_CYLINDER)
    message = codec.by_name["PlantMotion"]

    def broken(data):
        raise ValueError("no such layout")

    monkeypatch.setattr(message, "decode", broken)
    with frame_logger(str(path), codec) as recorder:
        for k in range(10):
            recorder.on_message_received(can.Message(timestamp=1e-3 * k, arbitration_id=message.frame_id,
                                                     is_extended_id=False, data=bytes(message.length)))
    assert capsys.readouterr().err.splitlines() == [f"warning: {path}: decoded signals not written: no such layout"]
    with MDF(path) as mdf:
        assert len(mdf.get("CAN_DataFrame", raw=True).samples) == 10


@pytest.mark.parametrize("kept", [0, 64, 0.5])
def test_analyze_of_an_mf4_cut_short_is_one_error_line(recorded, tmp_path, kept):
    whole = recorded[0].read_bytes()
    cut = tmp_path / "cut.mf4"
    cut.write_bytes(whole[:int(kept * len(whole)) if isinstance(kept, float) else kept])
    result = subprocess.run([*HYDRAHIL, "analyze", str(cut)], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and result.stdout == ""
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith(f"error: {cut}: ")
    assert ("the file is empty" if kept == 0 else "(cut short, or its run killed before it ended?)") in line


def test_without_asammdf_one_error_names_the_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "asammdf", None)
    with pytest.raises(ConfigError, match=r"asammdf: pip install 'hydrahil\[mdf4\]'"):
        Mdf4Recorder(tmp_path / "run.mf4")
    assert not (tmp_path / "run.mf4").exists()


def test_a_path_that_cannot_be_written_is_one_error_line(tmp_path):
    result = subprocess.run([*HYDRAHIL, "demo", "--clock", "virtual", "--duration", "0.05", "--plot", "none",
                             "--log", str(tmp_path / "missing" / "run.mf4")], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode != 0
    assert result.stderr.strip().splitlines() == [f"error: cannot record to {tmp_path / 'missing' / 'run.mf4'}: "
                                                  "No such file or directory"]


def _groups(path):
    with MDF(path) as mdf:
        return {g.channel_group.acq_name: g.channel_group.cycles_nr for g in mdf.groups}, mdf.header.start_time


def test_a_lockstep_demo_writes_frames_signals_and_traces(tmp_path):
    path = tmp_path / "lockstep.mf4"
    result = subprocess.run([*HYDRAHIL, "demo", "--clock", "virtual", "--duration", "0.5", "--plot", "none",
                             "--json", "--log", str(path)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    groups, _ = _groups(path)
    assert groups["CAN"] > 1500 and groups["PlantMotion"] == pytest.approx(500, abs=2)
    assert groups["plant"] == pytest.approx(500, abs=2) and groups["controller"] > 450
    analyzed = subprocess.run([*HYDRAHIL, "analyze", str(path), "--json"], capture_output=True, text=True,
                              timeout=120)
    assert analyzed.returncode == 0, analyzed.stderr
    assert json.loads(analyzed.stdout)["frames"] == groups["CAN"]


def test_a_real_time_demo_puts_traces_on_the_frames_time_axis(tmp_path):
    path = tmp_path / "realtime.mf4"
    result = subprocess.run([*HYDRAHIL, "demo", "--duration", "0.5", "--plot", "none", "--json",
                             "--log", str(path)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    with MDF(path) as mdf:
        frames = mdf.get("CAN_DataFrame", raw=True).timestamps
        plant = mdf.get("plant.x", _group(mdf, "plant")).timestamps
        motion = mdf.get("PistonPosition", _group(mdf, "PlantMotion")).timestamps
    assert len(frames) > 1000 and 0.4 < frames[-1] - frames[0] < 0.6
    # the plant sends PlantMotion in its tick: each of its frames within a tick of a trace row
    gap = np.abs(motion[:, None] - plant[None, :]).min(axis=1)
    assert np.percentile(gap, 99) < 1e-3


def test_ctrl_c_closes_the_file_with_every_frame(tmp_path):
    path = tmp_path / "interrupted.mf4"
    plant = subprocess.Popen([*HYDRAHIL, "plant", "-i", "virtual", "-c", f"mdf4-{os.getpid()}", "--json",
                              "--log", str(path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert "started" in plant.stderr.readline()   # its status line, once the bus and the recorder are open
    time.sleep(4.0)
    plant.send_signal(signal.SIGINT)
    out, err = plant.communicate(timeout=120)
    assert plant.returncode == 0, err
    groups, _ = _groups(path)
    assert groups["CAN"] == json.loads(out)["frames_sent"] > 0   # every frame the plant sent until Ctrl-C
    assert groups["PlantMotion"] == pytest.approx(groups["CAN"] * 10 / 31, rel=0.05)
