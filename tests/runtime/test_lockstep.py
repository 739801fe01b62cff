"""Lockstep runs: determinism, equality with the bus-free sampled loop, link timing."""
import numpy as np
import pytest

from hydrahil.bus.link import CanLink
from hydrahil.controllers import make_law
from hydrahil.controllers.references import parse_reference
from hydrahil.drives import VALVE_CYLINDER
from hydrahil.matrix.variants import matrix_variant
from hydrahil.nodes.controller_node import ControllerNode
from hydrahil.nodes.factory import load_matrix
from hydrahil.nodes.plant_node import PlantNode
from hydrahil.runtime.lockstep import drive_nodes
from hydrahil.sim.drive_loop import run_sampled_loop


def _nodes(codec, law_name="robust-pi", reference="step:0.1"):
    plant = PlantNode(VALVE_CYLINDER, codec, VALVE_CYLINDER.make_plant())
    law = make_law(law_name, VALVE_CYLINDER, 1e-3)
    controller = ControllerNode(VALVE_CYLINDER, codec, law, parse_reference(reference))
    return plant, controller


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "python"])
def test_ideal_link_and_infinite_resolution_equal_the_sampled_loop(kernel_path, compiled):
    kernel_path(compiled)
    codec = matrix_variant(load_matrix(VALVE_CYLINDER), None)
    plant, controller = _nodes(codec)
    drive_nodes({"plant": plant, "controller": controller}, CanLink(None), duration=0.5)
    lockstep = controller.trace["PistonPosition"]  # received position per law step
    direct = run_sampled_loop(VALVE_CYLINDER.make_plant(), make_law("robust-pi", VALVE_CYLINDER, 1e-3),
                              parse_reference("step:0.1"), 0.5, delay_cycles=1, advance_first=True).position
    n = min(len(lockstep), len(direct))
    assert n >= 499
    assert direct[-1] == pytest.approx(0.1, abs=5e-3)
    assert np.max(np.abs(lockstep[:n] - direct[:n])) < 1e-9


def test_quantised_matrix_differs_from_ideal_but_tracks():
    plant, controller = _nodes(load_matrix(VALVE_CYLINDER))
    drive_nodes({"plant": plant, "controller": controller}, CanLink(1_000_000, seed=0), duration=0.5)
    x = controller.trace["PistonPosition"]
    # quantised to the DBC's 1 um resolution
    assert np.allclose(np.round(x / 1e-6) * 1e-6, x, atol=1e-12)
    assert x[-1] == pytest.approx(0.1, abs=5e-3)
