"""``--stream``: every trace column and counter, decimated, as JSON datagrams sent off the tick thread."""
from __future__ import annotations

import json
import math
import socket
import threading
import time
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from stream_harness import Receiver, node_of
from test_cli_errors import assert_one_line_error, hydrahil

from hydrahil.cli import main
from hydrahil.errors import ConfigError
from hydrahil.monitor import publisher
from hydrahil.monitor.publisher import LiveStream, parse_address

DURATION_S, RATE_HZ = 2.0, 20.0
#: A sensor fault on the plant from 0.5 s for 0.8 s, small enough to leave the step as it is.
NOISE = "noise:0.5:0.8:signal=PressureA,sigma=0.5"


class RecordingSocket(socket.socket):
    """A UDP socket that notes the thread of every ``sendto``."""

    threads: ClassVar[list[str]] = []

    def sendto(self, data, address):   # type: ignore[override]
        RecordingSocket.threads.append(threading.current_thread().name)
        return super().sendto(data, address)


@pytest.fixture(scope="module")
def streamed_demo():
    """A two-second demo streaming at 20 Hz to a receiver here: its datagrams, the sending threads, summary."""
    monkeypatch = pytest.MonkeyPatch()
    monkeypatch.setattr(publisher.socket, "socket", RecordingSocket)
    RecordingSocket.threads = []
    try:
        with Receiver() as receiver:
            code = main(["demo", "--duration", str(DURATION_S), "--plot", "none", "--stream", receiver.address,
                         "--stream-rate", str(RATE_HZ), "--fault", NOISE])
            threading.Event().wait(0.5)   # the last datagrams on their way
    finally:
        monkeypatch.undo()
    assert code == 0
    return receiver, list(RecordingSocket.threads)


def test_each_datagram_is_one_json_line_with_a_timestamp(streamed_demo):
    receiver, _ = streamed_demo
    assert receiver.datagrams
    for data in receiver.datagrams:
        assert data.endswith(b"\n") and data.count(b"\n") == 1
        sample = json.loads(data)
        assert isinstance(sample["timestamp"], float) and sample["timestamp"] > 1.7e9   # Unix time [s]
        assert node_of(sample) in ("plant", "controller")
        assert set(sample["stream"]) == {"sent", "dropped"}


def test_every_trace_column_and_counter_is_streamed(streamed_demo):
    receiver, _ = streamed_demo
    last = {node_of(s): s[node_of(s)] for s in receiver.samples()}
    counters = {"t", "state", "ticks", "frames_sent", "bits_sent", "overruns", "accepted", "rejected",
                "rejected_by", "lateness_us", "lateness_bins"}
    assert counters | {"faults"} <= set(last["plant"])
    assert counters <= set(last["controller"])
    assert {"x", "v", "p1", "p2", "PistonPosition", "PressureA", "SpoolPosition"} <= set(last["plant"])
    assert {"reference:PistonPosition", "PistonPosition", "ValveCommand"} <= set(last["controller"])
    assert last["plant"]["state"] == "running" and last["plant"]["ticks"] > 0
    assert abs(last["plant"]["PistonPosition"] - 0.1) < 0.01   # the demo's step reached
    assert sum(last["plant"]["lateness_bins"].values()) == last["plant"]["lateness_us"]["n"]


def test_an_injected_fault_is_on_while_its_window_is_open(streamed_demo):
    receiver, _ = streamed_demo
    plant = [s["plant"] for s in receiver.samples() if node_of(s) == "plant"]
    assert all(set(p["injected"]) == {"noise@0.5s"} for p in plant)
    on = [p["t"] for p in plant if p["injected"]["noise@0.5s"]]
    assert on and 0.5 <= min(on) < 0.56 and 1.25 < max(on) <= 1.3 + 1e-3, on
    assert len(on) >= 0.75 * 0.8 * RATE_HZ


def test_samples_are_decimated_to_the_rate(streamed_demo):
    receiver, _ = streamed_demo
    for node in ("plant", "controller"):
        samples = [s for s in receiver.samples() if node_of(s) == node]
        times = np.array([s[node]["t"] for s in samples])
        stamps = np.array([s["timestamp"] for s in samples])
        assert 0.75 * DURATION_S * RATE_HZ <= len(samples) <= DURATION_S * RATE_HZ + 1, (node, len(samples))
        assert np.all(np.diff(times) > 0)
        assert abs(np.median(np.diff(times)) - 1 / RATE_HZ) < 2e-3, node   # on the 50 ms grid, not every tick
        np.testing.assert_allclose(np.diff(stamps), np.diff(times), atol=1e-6)   # one clock


def test_nothing_is_sent_from_a_tick_thread(streamed_demo):
    receiver, threads = streamed_demo
    assert len(threads) == len(receiver.datagrams) > 0
    assert set(threads) == {"live-stream"}


class CountingNode:
    """The least a tapped node has: a tick, its counters."""

    period_s = 1e-3

    def __init__(self) -> None:
        self.ticks = self.frames_sent = self.bits_sent = self.overruns = 0

    def on_tick(self, now: float) -> None:
        self.ticks += 1


def test_a_full_queue_drops_samples_and_counts_them():
    stream = LiveStream([("127.0.0.1", 9)], rate_hz=100.0, queue_size=3)
    node = CountingNode()
    stream.attach({"node": node})
    for k in range(1000):   # one second of 1 ms ticks, nobody taking the samples
        node.on_tick(k * 1e-3)
    assert node.ticks == 1000
    assert stream.queue.qsize() == 3
    assert stream.dropped == 100 - 3


def test_nan_columns_are_null():
    stream = LiveStream([("127.0.0.1", 9)])
    node = CountingNode()
    stream.attach({"node": node})
    tap = stream.taps["node"]
    tap.columns = ("t", "x", "y")
    sample = stream.datagram(tap, 1.0, (1.0, math.nan, 2.5), 1, 0, 0, 0)
    assert sample["node"]["x"] is None and sample["node"]["y"] == 2.5
    json.dumps(sample, allow_nan=False)


@pytest.mark.parametrize("text, fragment", [("127.0.0.1", "expected HOST:PORT"), ("127.0.0.1:0", "port 1..65535"),
                                            ("no-such-host.invalid:9870", "no such host")])
def test_a_bad_address_is_refused(text, fragment):
    with pytest.raises(ConfigError, match=fragment):
        parse_address(text)


def test_a_bad_address_is_one_error_line():
    assert_one_line_error(hydrahil("demo", "--duration", "0.2", "--plot", "none", "--stream", "no-such-host.invalid:1"),
                          "--stream 'no-such-host.invalid:1': no such host", 2)
    assert_one_line_error(hydrahil("demo", "--duration", "0.2", "--plot", "none", "--clock", "virtual",
                                   "--stream", "127.0.0.1:9870"), "--stream shows a wall-clock run", 2)


def test_the_plant_command_streams_its_states_and_the_rest_bus_nodes():
    rest_dbc = Path(__file__).resolve().parents[1] / "restbus" / "data" / "rest_bus.dbc"
    with Receiver() as receiver:
        code = main(["plant", "-i", "virtual", "-c", "hydrahil-stream-test", "--duration", "1.5", "--quiet",
                     "--rest-bus", str(rest_dbc), "--stream", receiver.address, "--stream-rate", "10"])
        threading.Event().wait(0.5)
    assert code == 0
    by_node: dict[str, list] = {}
    for sample in receiver.samples():
        by_node.setdefault(node_of(sample), []).append(sample[node_of(sample)])
    assert {"plant", "rest:ENGINE", "rest:DISPLAY"} <= set(by_node)
    plant = by_node["plant"][-1]   # a plant that keeps no trace: its row built from its engine
    assert {"x", "v", "p1", "p2", "xv", "PistonPosition", "PressureA"} <= set(plant)
    assert plant["x"] == plant["PistonPosition"] and plant["p1"] / 1e5 == pytest.approx(plant["PressureA"])
    assert by_node["rest:ENGINE"][-1]["frames_sent"] > 0
    assert 10 <= len(by_node["plant"]) <= 16


def test_a_sample_json_cannot_carry_is_counted_and_the_stream_goes_on():
    node = CountingNode()
    with Receiver() as receiver:
        host, port = receiver.address.rsplit(":", 1)
        with LiveStream([(host, int(port))], rate_hz=1000.0) as stream:
            stream.attach({"node": node})
            node.faults = {"FaultOdd": math.nan}   # type: ignore[attr-defined]
            node.on_tick(0.0)
            give_up = time.monotonic() + 5
            while stream.sent + stream.send_errors == 0 and time.monotonic() < give_up:
                time.sleep(0.01)   # the sender reads the node's flags when it takes the sample
            node.faults = {"FaultOdd": 0}   # type: ignore[attr-defined]
            node.on_tick(0.01)
        threading.Event().wait(0.3)
    assert stream.send_errors == 1 and stream.sent == 1
    assert [s["node"]["faults"] for s in receiver.samples()] == [{"FaultOdd": 0}]


class BareNode:
    """A node with a tick and no counters (a driver's own helper, a node of another package)."""

    def on_tick(self, now: float) -> None:
        pass


def test_a_node_without_counters_streams_zeros():
    stream = LiveStream([("127.0.0.1", 9)])
    node = BareNode()
    stream.attach({"bare": node})
    node.on_tick(1.0)
    sample = stream.datagram(*stream.queue.get_nowait())
    assert {k: sample["bare"][k] for k in ("ticks", "frames_sent", "bits_sent", "overruns")} == dict.fromkeys(
        ("ticks", "frames_sent", "bits_sent", "overruns"), 0)
