"""``hydrahil demo`` as the README shows it: real time with its PNG, ``--latency-from``,
seeded recordings, and recordings in every suffix python-can writes.

Keys of the demo's summary used here that name a latency are looked up in
:func:`recorded_latency_keys` and :func:`lockstep_latency_p50_us` only.
"""
import contextlib
import io
import json
import math

import can
import pytest
from pngcheck import assert_drawn_png

from hydrahil.cli import main

LINK_NOISE = ("--jitter-us", "20", "--drop", "0.01")  # the seed decides something


def demo_json(*args: str) -> dict:
    """``hydrahil demo ARGS --json``, in this process; its summary."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["demo", *args, "--json"]) == 0
    return json.loads(out.getvalue().strip().splitlines()[-1])


def recorded_latency_keys(summary: dict) -> list[str]:
    """The summary's latency figures of the replayed recording [us]."""
    return [k for k in summary if k.startswith("recorded_") and k.endswith("_us")]


def lockstep_latency_p50_us(summary: dict) -> float:
    """The demo's median plant round trip (sensor frame sent -> command received, plant's clock) [us]."""
    return summary["plant_round_trip_p50_us"]


def frames_of(path) -> list[can.Message]:
    with can.LogReader(str(path)) as reader:
        return list(reader)


@pytest.fixture(scope="module")
def realtime_run(tmp_path_factory):
    """One 0.5 s real-time demo on the in-process bus: (summary, PNG path, recording path)."""
    folder = tmp_path_factory.mktemp("realtime")
    png, log = folder / "demo.png", folder / "demo.log"
    summary = demo_json("--duration", "0.5", "--echo-count", "50", "--plot", str(png), "--log", str(log))
    return summary, png, log


def test_realtime_demo_closes_the_loop_and_draws_its_png(realtime_run):
    summary, png, log = realtime_run
    assert summary["bus"] == "virtual" and summary["duration_s"] == 0.5
    assert summary["plant_cycles"] > 100 and summary["law_steps"] > 100   # 1 kHz for 0.5 s on a busy host
    assert summary["fault"] is None and summary["plant_state"] == "running"
    assert abs(summary["final_error_m"]) < 0.05                           # it moved to the 0.1 m step
    assert summary["plot"] == str(png)
    assert_drawn_png(png)
    ids = {f.arbitration_id for f in frames_of(log)}
    assert {0x080, 0x100, 0x101, 0x180, 0x181} <= ids                    # both nodes recorded


def test_latency_from_replays_a_realtime_recording(realtime_run):
    _, _, log = realtime_run
    plain = demo_json("--clock", "virtual", "--duration", "0.5", "--plot", "none")
    replay = demo_json("--clock", "virtual", "--duration", "0.5", "--plot", "none", "--latency-from", str(log))
    assert replay["recorded_log"] == str(log)
    assert math.isfinite(replay["itse_recorded"]) and replay["itse_recorded"] > 0
    assert replay["itse_lockstep_to_recorded"] == pytest.approx(replay["itse"] / replay["itse_recorded"])
    keys = recorded_latency_keys(replay)
    assert len(keys) >= 2, sorted(replay)
    for key in keys:
        assert math.isfinite(replay[key]) and replay[key] > 0, (key, replay[key])
    # The recorded delays are replayed: the lockstep run's latency is the recorded one
    # (both medians of sensor-to-command delays, over the same link), not the plain run's.
    recorded_p50 = replay[next(k for k in keys if "p50" in k)]
    assert lockstep_latency_p50_us(replay) == pytest.approx(recorded_p50, rel=0.3)
    assert replay["itse"] != plain["itse"]


def test_seeded_recordings_are_byte_identical(tmp_path):
    def record(seed: int, name: str) -> bytes:
        path = tmp_path / name
        demo_json("--clock", "virtual", "--seed", str(seed), "--duration", "0.3", *LINK_NOISE,
                  "--plot", "none", "--log", str(path))
        return path.read_bytes()

    first, again, other = record(1, "a.log"), record(1, "b.log"), record(2, "c.log")
    assert len(frames_of(tmp_path / "a.log")) > 500
    assert first == again
    assert first != other


@pytest.mark.parametrize("suffix", [".csv", ".trc"])
def test_csv_and_trc_recordings_hold_the_frames_of_the_candump_log(tmp_path, suffix, capsys):
    run = ("--clock", "virtual", "--seed", "1", "--duration", "0.3", *LINK_NOISE, "--plot", "none")
    demo_json(*run, "--log", str(tmp_path / "run.log"))
    demo_json(*run, "--log", str(tmp_path / f"run{suffix}"))
    reference, frames = frames_of(tmp_path / "run.log"), frames_of(tmp_path / f"run{suffix}")
    assert len(frames) == len(reference) > 500
    assert [(f.arbitration_id, f.is_extended_id, bytes(f.data)) for f in frames] == \
           [(f.arbitration_id, f.is_extended_id, bytes(f.data)) for f in reference]
    t0, r0 = frames[0].timestamp, reference[0].timestamp
    assert max(abs((f.timestamp - t0) - (r.timestamp - r0)) for f, r in zip(frames, reference, strict=False)) < 2e-6
    capsys.readouterr()
    assert main(["analyze", str(tmp_path / f"run{suffix}"), "--json"]) == 0
    analysis = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert analysis["frames"] == len(frames)
