"""The DBC-only foreign controller and hydrahil's plant as two processes on ``udp_multicast``.

The plant runs the valve-cylinder model through ``tests/data/foreign_cylinder.toml``
(29-bit IDs, mm and kPa, no E2E); the controller (``tests/dbc_only/foreign_axis_controller.py``)
knows nothing but the foreign DBC. Both run inside a private network namespace.
"""
from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

import pytest
from netns import CHANNEL, last_json, node_env, popen_in, wait_for_frame

pytestmark = pytest.mark.netns

REPO = Path(__file__).resolve().parents[2]
DATA = Path(__file__).resolve().parents[1] / "data"
CONTROLLER = Path(__file__).resolve().parents[1] / "dbc_only" / "foreign_axis_controller.py"
BUS = ["-i", "udp_multicast", "-c", CHANNEL]
VALVE_CMD = 0x0CFF0427


def test_foreign_controller_process_drives_the_plant_through_the_binding(netns):
    controller = popen_in(netns, [sys.executable, str(CONTROLLER), "--dbc", str(DATA / "foreign_cylinder.dbc"),
                                  *BUS, "--duration", "60"], cwd=REPO, env=node_env())
    plant = None
    try:
        assert wait_for_frame(netns, VALVE_CMD, timeout=30.0), "the foreign controller never sent VALVE_CMD"
        plant = popen_in(netns, [sys.executable, "-m", "hydrahil", "plant", *BUS, "--duration", "3", "--json",
                                 "--timeout-cycles", "200", "--binding", str(DATA / "foreign_cylinder.toml")],
                         cwd=REPO, env=node_env())
        plant_summary = last_json(plant)
        time.sleep(0.3)
        controller.send_signal(signal.SIGTERM)
        seen = last_json(controller)
    finally:
        for proc in (controller, plant):
            if proc is not None and proc.poll() is None:
                proc.kill()
    assert plant_summary["state"] == "running", plant_summary
    assert plant_summary["unprotected_messages"] == ["CYL_POS", "CYL_PRESS", "VALVE_CMD", "VALVE_FB"]
    assert seen["positions_heard"] > 300, seen
    assert seen["position_mm"] == pytest.approx(100.0, abs=3.0), seen  # 0.1 m in the model
