"""The one bus-free sampled loop reproduces the nodes' timing, also for a plant that is not at rest."""
import numpy as np
import pytest

from hydrahil.bus.link import CanLink
from hydrahil.controllers.references import parse_reference
from hydrahil.drives import EHA
from hydrahil.matrix.variants import matrix_variant
from hydrahil.nodes.controller_node import ControllerNode
from hydrahil.nodes.factory import load_matrix
from hydrahil.nodes.plant_node import PlantNode
from hydrahil.runtime.lockstep import drive_nodes
from hydrahil.sim.drive_loop import run_sampled_loop

REFERENCE = "step:0.12"
X0 = 0.1    # the EHA's leakage lets a loaded piston creep: the plant moves before the first command


def _lockstep_positions(duration_s):
    codec = matrix_variant(load_matrix(EHA), None)       # infinite resolution: exact signals
    plant = PlantNode(EHA, codec, EHA.make_plant(x0=X0))
    controller = ControllerNode(EHA, codec, EHA.make_law("flatness", 1e-3), parse_reference(REFERENCE))
    drive_nodes({"plant": plant, "controller": controller}, CanLink(None), duration=duration_s)
    return controller.trace["PistonPosition"]  # received position per law step


@pytest.mark.parametrize("advance_first, equal", [(True, True), (False, False)])
def test_plant_tick_before_the_first_sample_is_the_nodes_timing(advance_first, equal):
    lockstep = _lockstep_positions(0.3)
    run = run_sampled_loop(EHA.make_plant(x0=X0), EHA.make_law("flatness", 1e-3), parse_reference(REFERENCE), 0.3,
                           delay_cycles=1, advance_first=advance_first)
    assert len(run.position) == len(lockstep) == 300
    gap = np.max(np.abs(run.position - lockstep))
    assert bool(gap < 1e-12) == equal, gap
    assert run.t[0] == pytest.approx(1e-3 if advance_first else 0.0)
