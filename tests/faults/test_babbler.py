"""A third node on the bus that knows only the DBC: random payloads and 29-bit impostors.

The babbler (``tests/dbc_only/babbler.py``) sends 2500 frames/s on the matrix's own IDs
with random bytes: about one in 256 passes the 8-bit CRC by chance, and of those the
profile-2 counter check lets through only a counter inside its window (2 of 16 values
with ``E2E_MaxDeltaCounterInit`` 1). With the repeated-counter check alone (any other
counter passed) 6 seeded 2 s runs moved the piston 3.7-12 mm off its setpoint; with
the profile-2 check 4 of the 6 stay within 2 um of the run without babbler, one frame
passing both checks by chance moves it 1.4 and 3.7 mm in the other two.
"""
import statistics
import sys
from pathlib import Path

import can
import cantools
import pytest

from hydrahil.bus.link import CanLink
from hydrahil.bus.node import TickedNode
from hydrahil.drives import VALVE_CYLINDER
from hydrahil.metrics.recording import read_recording
from hydrahil.nodes.factory import build_controller_node, build_plant_node
from hydrahil.nodes.plant_node import PlantState
from hydrahil.runtime.lockstep import drive_nodes

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "dbc_only"))
from babbler import Babbler as DbcOnlyBabbler


class Babbler(DbcOnlyBabbler, TickedNode):
    """The DBC-only babbler declared as a node of hydrahil's drivers (their defaults: no phase)."""


SETPOINT = 0.05  # [m]
SETTLED_S = 0.5


class PositionProbe(TickedNode):
    """A lockstep node that samples the emulated piston position every 1 ms."""

    period_s = 1e-3

    def __init__(self, plant):
        self.plant, self.samples = plant, []

    def start(self, now, send, clock=None):
        pass

    def on_frame(self, msg, now):
        pass

    def on_tick(self, now):
        self.samples.append((now, self.plant.plant.state[0]))

    def stop(self, now):
        pass


def run_with(third=None, duration=2.0, logger=None):
    """Plant, controller (step to SETPOINT) and ``third`` in lockstep; max deviation after settling [m]."""
    plant = build_plant_node(record=False)
    controller = build_controller_node(reference=f"step:{SETPOINT}", record=False)
    probe = PositionProbe(plant)
    nodes = {"plant": plant, "controller": controller, "probe": probe}
    if third is not None:
        nodes["third"] = third
    drive_nodes(nodes, CanLink(1_000_000, seed=1), duration, logger=logger)
    deviation = max(abs(x - SETPOINT) for t, x in probe.samples if t > SETTLED_S)
    return deviation, plant, controller


@pytest.fixture(scope="module")
def matrix():
    return cantools.database.load_file(str(VALVE_CYLINDER.dbc))


def test_random_payloads_on_the_matrix_ids_no_longer_move_the_piston(matrix):
    quiet, _, _ = run_with()
    deviations = []
    for seed in range(4):
        deviation, plant, controller = run_with(Babbler(matrix, 2500.0, seed))
        deviations.append(deviation)
        assert plant.inbox.rejected["crc"] > 900 and controller.inbox.rejected["crc"] > 1800  # it did babble
        assert plant.fail_safe_entries == 0 and controller.stale_entries == 0  # and the loop kept running
    assert quiet < 1e-5
    assert statistics.median(deviations) < quiet + 1e-5, deviations
    assert sum(d > 1e-4 for d in deviations) <= 1, deviations


def test_a_29_bit_impostor_of_the_command_is_foreign_to_the_plant_and_to_analyze(tmp_path):
    # well-formed ValveCommandFrame payloads (valid CRC and counter, +100 %) under ID 0x80 extended
    matrix = cantools.database.load_file(str(VALVE_CYLINDER.dbc))
    impostor = Babbler(matrix, 1000.0, impostor="ValveCommandFrame")
    path = tmp_path / "impostor.log"
    logger = can.Logger(str(path))
    try:
        deviation, plant, _ = run_with(impostor, duration=1.0, logger=logger)
    finally:
        logger.stop()
    assert impostor.sent >= 999
    assert deviation < 1e-5 and plant.state is PlantState.RUNNING  # without the ID format: the end stop
    assert sum(plant.inbox.rejected.values()) == 0
    recording = read_recording(path, plant.codec)
    assert impostor.sent - 1 <= recording.foreign <= impostor.sent  # the last one may still be on the wire
    assert plant.inbox.foreign >= recording.foreign  # (and the controller's heartbeats)
    assert len(recording.tracks["ValveCommandFrame"].times) == plant.inbox.accepted
    assert sum(recording.rejected.values()) == 0
