"""Rest buses of DBCs nobody here wrote: the cantools sdist's, canmatrix's J1939 database
(357 messages, the largest at hand) and the real J1939 devices'.

Each builds (or is refused with one :class:`~hydrahil.errors.HydrahilError`), each message it
cannot send is one single-line warning, and every frame it sends decodes with cantools
to the message's start values.
"""
from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import cantools
import pytest
from real_files import real_files
from restbus_harness import Recorder
from sdist_files import sdist_files

from hydrahil.bus.link import CanLink
from hydrahil.errors import HydrahilError
from hydrahil.restbus.build import build_rest_bus
from hydrahil.restbus.config import RestBusConfig
from hydrahil.restbus.values import start_values
from hydrahil.runtime.lockstep import drive_nodes

CANMATRIX_VERSION = "1.3.3"
#: Messages of canmatrix's J1939 database that fail cantools' strict check (overlapping or
#: oversized signals) or do not fit a classic frame: left out with a warning each.
J1939_LEFT_OUT = 33


@pytest.fixture(scope="module")
def cantools_dbc_files(pytestconfig) -> list[Path]:
    data = sdist_files(pytestconfig, "cantools", cantools.__version__,
                       keep=lambda name: name.lower().endswith(".dbc"),
                       name_of=lambda name: name.split("/", 1)[1].replace("/", "__"))
    return sorted(data.glob("*.dbc"))


@pytest.fixture(scope="module")
def j1939_database(pytestconfig) -> Path:
    data = sdist_files(pytestconfig, "canmatrix", CANMATRIX_VERSION,
                       keep=lambda name: name.endswith("src/canmatrix/j1939.dbc"), name_of=lambda name: "j1939.dbc")
    return data / "j1939.dbc"


DURATION_S = 0.25


def _sent_as_started(path: Path, duration: float = DURATION_S) -> tuple:
    """The rest bus of ``path`` (100 ms where the DBC gives no cycle), run in lockstep: it and its
    frames, each checked to decode to its message's start values."""
    bus = build_rest_bus(path, RestBusConfig(default_cycle_ms=100))
    recorder = Recorder()
    if bus.nodes:   # a DBC of nothing the rest bus can send (the commands refuse it: "nothing to send")
        drive_nodes(bus.nodes, CanLink(None), duration, logger=recorder)
    database = cantools.database.load_file(str(path), strict=False)
    by_id = {(m.frame_id, m.is_extended_frame): m for m in database.messages}
    for msg in recorder.frames:
        message = by_id[msg.arbitration_id, msg.is_extended_id]
        if message.is_multiplexed():
            continue   # only the signals of the start value's multiplexer go out
        decoded = message.decode(bytes(msg.data), decode_choices=False, scaling=True)
        expected = start_values(database, message)
        for signal in message.signals:
            if signal.name in getattr(next(n for node in bus.nodes.values() for n in node.messages
                                           if n.name == message.name).encoder, "written", ()):
                continue
            assert decoded[signal.name] == pytest.approx(expected[signal.name], abs=abs(signal.scale) / 2 + 1e-9), \
                (path.name, message.name, signal.name)
    return bus, recorder.frames


def test_every_cantools_dbc_gives_a_rest_bus_or_one_error(cantools_dbc_files):
    assert len(cantools_dbc_files) >= 80
    built = refused = 0
    for path in cantools_dbc_files:
        try:
            bus, frames = _sent_as_started(path)
        except HydrahilError as exc:
            assert "\n" not in str(exc), (path.name, str(exc))
            refused += 1
            continue
        built += 1
        assert all("\n" not in line for line in bus.warnings), path.name
        counts = Counter((m.arbitration_id, m.is_extended_id) for m in frames)
        for node in bus.nodes.values():
            for message in node.messages:
                timing, key = message.timing, (message.frame_id, message.is_extended_id)
                if timing.cyclic:
                    due = math.floor((DURATION_S - timing.start_delay_s) / timing.cycle_s + 1e-9) + 1
                    assert counts[key] == due, (path.name, message.name)
                elif timing.on_change:
                    assert counts[key] == 1, (path.name, message.name)     # its start values, once
    assert built >= 70 and refused <= 15, (built, refused)


def test_the_largest_database_357_j1939_messages(j1939_database):
    bus, frames = _sent_as_started(j1939_database)
    database = cantools.database.load_file(str(j1939_database), strict=False)
    assert len(database.messages) == 357
    assert bus.messages == 357 - J1939_LEFT_OUT == 324
    assert len(bus.warnings) == J1939_LEFT_OUT
    assert all(line.startswith("j1939.dbc: message ") and "left out of the rest bus" in line for line in bus.warnings)
    assert list(bus.nodes) == ["Vector__XXX"]        # the database names no senders
    assert len(frames) == 324 * 3                     # at 0, 100 and 200 ms


def test_real_j1939_device_dbcs():
    outcomes = {}
    for path in real_files("dbc", ".dbc"):
        bus, frames = _sent_as_started(path, 1.0)
        outcomes[path.name] = (bus.messages, len(bus.warnings), len(frames))
    assert outcomes["tico_EHSU-1_hpulse.dbc"] == (19, 0, 19 * 3)          # 500 ms each, from the DBC
    assert outcomes["css_tp_j1939.dbc"] == (0, 1, 0)                      # 40 bytes: a transport-protocol PGN
    assert outcomes["danfoss_js1h_j1939.dbc"][0] == 4
