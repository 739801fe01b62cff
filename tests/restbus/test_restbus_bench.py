"""The bench's 200-message DBC (``bench/restbus.py``) is what it says: 200 messages, 8 senders, its cycles."""
from __future__ import annotations

import cantools
from restbus_harness import Recorder

from bench.restbus import CYCLES_MS, SENDERS, rest_bus_dbc
from hydrahil.bus.link import CanLink
from hydrahil.restbus.build import build_rest_bus
from hydrahil.runtime.lockstep import drive_nodes


def test_the_bench_dbc_sends_200_messages_at_their_cycles(tmp_path):
    path = tmp_path / "bench.dbc"
    path.write_text(rest_bus_dbc(200))
    database = cantools.database.load_file(str(path))
    assert len(database.messages) == 200 and {m.senders[0] for m in database.messages} == set(SENDERS)
    bus = build_rest_bus(path)
    assert bus.messages == 200 and not bus.warnings and list(bus.nodes) == list(SENDERS)
    recorder = Recorder()
    drive_nodes(bus.nodes, CanLink(None), 1.0 - 1e-6, logger=recorder)
    expected = sum(round(1000 / CYCLES_MS[k % len(CYCLES_MS)]) for k in range(200))
    assert len(recorder.frames) == expected == 2960
