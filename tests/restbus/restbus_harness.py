"""What the rest-bus tests share: the test DBC, a rest bus of it, and its frames in lockstep."""
from __future__ import annotations

import sys
from collections import defaultdict
from pathlib import Path

import cantools

from hydrahil.bus.link import CanLink
from hydrahil.restbus.build import RestBus, build_rest_bus
from hydrahil.restbus.config import RestBusConfig, parse_rest_bus
from hydrahil.runtime.lockstep import drive_nodes

HERE = Path(__file__).resolve().parent
if str(HERE.parent / "dbc_only") not in sys.path:   # dbc_e2e: E2E from cantools alone
    sys.path.append(str(HERE.parent / "dbc_only"))
DBC = HERE / "data" / "rest_bus.dbc"
#: What the ECU under test sends in the test DBC: its command and status messages.
ECU_MESSAGES = ("EcuCommand", "EcuStatus")


class Recorder:
    """A python-can listener that keeps every frame."""

    def __init__(self):
        self.frames = []

    def on_message_received(self, msg):
        self.frames.append(msg)


def rest_bus(table: dict | None = None, path: Path = DBC, **options) -> RestBus:
    """The rest bus of ``path`` beside the ECU (its messages taken), ``table`` its ``[rest_bus]``."""
    config = parse_rest_bus(table, "test", HERE) if table is not None else RestBusConfig(base=HERE)
    return build_rest_bus(path, config, taken=ECU_MESSAGES, commands=ECU_MESSAGES, **options)


def lockstep_frames(bus: RestBus, duration: float, path: Path = DBC) -> dict[str, list]:
    """Message name -> [(time [s], decoded signals)] of every frame on an ideal link in ``duration`` [s]."""
    recorder = Recorder()
    drive_nodes(bus.nodes, CanLink(None), duration, logger=recorder)
    return decoded(recorder.frames, path)


def decoded(frames, path: Path = DBC) -> dict[str, list]:
    """Frames by message name as (time stamp [s], signals decoded by cantools, payload)."""
    database = cantools.database.load_file(str(path))
    by_name: dict[str, list] = defaultdict(list)
    for msg in frames:
        message = database.get_message_by_frame_id(msg.arbitration_id)
        by_name[message.name].append((msg.timestamp, message.decode(bytes(msg.data), decode_choices=False),
                                      bytes(msg.data)))
    return by_name
