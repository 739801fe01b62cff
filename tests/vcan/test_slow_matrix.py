"""The guest's closed loop (``slow_matrix.py``) on the host: matrix, law and tracking.

These run in the normal suite (no vcan0 needed), so the loop judged on the guest's
vcan0 is known to be sound before the guest runs it.
"""
from __future__ import annotations

import contextlib
import io
import json

import cantools
import numpy as np
import pytest
from slow_matrix import DBC, FINAL_ERROR_M, OVERSHOOT_PCT, PLANT_PARAMS, SETTLING_S, plant_param_args, write_slow_matrix

from hydrahil.cli import main
from hydrahil.drives import get_drive
from hydrahil.nodes.factory import build_controller_node, load_matrix
from hydrahil.plants.valve_cylinder import ValveCylinderParams
from hydrahil.tuning.sampled_design import OperatingPoint, operating_points, spectral_radii


@pytest.fixture(scope="module")
def slow_dbc(tmp_path_factory):
    return write_slow_matrix(tmp_path_factory.mktemp("dbc") / "valve_cylinder_slow.dbc")


def test_slow_matrix_is_the_matrix_with_20_times_the_cycles(slow_dbc):
    load_matrix(get_drive("valve-cylinder"), slow_dbc)  # meets the contract (raises otherwise)
    original, slow = (cantools.database.load_file(str(p)) for p in (DBC, slow_dbc))
    assert [m.frame_id for m in slow.messages] == [m.frame_id for m in original.messages]
    for a, b in zip(original.messages, slow.messages, strict=False):
        assert (b.name, b.length, b.senders) == (a.name, a.length, a.senders)
        assert [(s.name, s.start, s.length, s.scale, s.offset, s.unit) for s in b.signals] == \
               [(s.name, s.start, s.length, s.scale, s.offset, s.unit) for s in a.signals]
        assert b.dbc.attributes["E2E_DataID"].value == a.dbc.attributes["E2E_DataID"].value
        assert b.cycle_time == 20 * a.cycle_time
    assert {m.name: m.cycle_time for m in slow.messages} == {
        "ValveCommandFrame": 20, "PlantMotion": 20, "PlantPressure": 20, "PlantSpool": 20, "PlantStatus": 200, "ControllerStatus": 200}


def test_robust_pi_is_designed_for_20ms_and_stable_on_the_guest_plant(slow_dbc):
    law = build_controller_node(dbc=slow_dbc).law
    assert law.name == "robust-pi" and law.cycle_s == pytest.approx(0.02) and law.gains.cycle_s == law.cycle_s
    assert law.gains != build_controller_node().law.gains  # not the 1 ms design
    # Robustly stable with one cycle of delay over the design's operating points ...
    design = spectral_radii(operating_points(), law.gains)
    assert design.max() < 1.0
    # ... also with a late frame (two cycles of delay) ...
    assert spectral_radii(operating_points(), law.gains, delay_cycles=2).max() < 1.0
    # ... and on the softer oil the guest's plant runs, at the ends and middle of the stroke.
    soft = ValveCylinderParams(**PLANT_PARAMS)
    points = [OperatingPoint(soft, x0, 1.0) for x0 in (0.0, 0.1, soft.L / 2)]
    assert np.max(spectral_radii(points, law.gains)) < 1.0


def test_slow_loop_tracks_the_step_in_lockstep(slow_dbc):
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["demo", "--clock", "virtual", "--dbc", str(slow_dbc), *plant_param_args(),
                     "--duration", "4", "--plot", "none", "--json"]) == 0
    summary = json.loads(out.getvalue().strip().splitlines()[-1])
    assert summary["plant_cycles"] == 200 and summary["law_steps"] >= 198
    assert summary["settling_time_s"] <= SETTLING_S
    assert summary["overshoot_pct"] < OVERSHOOT_PCT
    assert abs(summary["final_error_m"]) < FINAL_ERROR_M
