"""A third process babbles on the ``udp_multicast`` bus beside the plant and its controller.

hydrahil's plant and controller track a 0.1 m step across processes; once the piston has
settled, the DBC-only babbler (``tests/dbc_only/babbler.py``) sends 2500 random frames/s on
the matrix's own IDs for 2 s. The piston position the plant sent (its ``--log``, decoded
and E2E-checked) must stay within 1 mm of the step while it babbles (with every message in
profile 2 the issue measured 8.0-8.2 mm of tracking error at 1.7 kHz, and this test 2.7 mm;
with profile 5 on the command and the motion message three runs stayed below the 1 um the
position is sent at).
"""
from __future__ import annotations

import json
import time

import pytest
from test_two_process_netns import (  # noqa: F401
    BUS,
    CONTROLLER_STATUS,
    PATIENT,
    TARGET,
    hydrahil_controller,
    on_bus,
    start,
    stop,
    summary,
)

from hydrahil.drives import VALVE_CYLINDER
from hydrahil.metrics.recording import read_recording
from hydrahil.nodes.factory import load_matrix

pytestmark = pytest.mark.netns

RUN_S = 6.0       # plant run [s]
BABBLE_AT_S = 2.5  # the piston has settled by then [s]
BABBLE_S = 2.0


def test_a_babbling_process_does_not_move_the_piston_by_a_millimetre(start, netns, tmp_path):  # noqa: F811
    log = tmp_path / "plant.log"
    ctrl = hydrahil_controller(start)
    on_bus(netns, ctrl, CONTROLLER_STATUS)
    plant = start("hydrahil", "plant", *BUS, "--duration", RUN_S, "--json", "--timeout-cycles", PATIENT,
                  "--log", str(log))
    time.sleep(BABBLE_AT_S)
    babbler = start("babbler", *BUS, "--duration", BABBLE_S, "--rate", 2500, "--seed", 3)
    b = summary(babbler)
    p = summary(plant)
    c = stop(ctrl)
    print("plant:", json.dumps(p), "\nbabbler:", json.dumps(b), "\ncontroller:", json.dumps(c))

    assert b["sent"] >= 0.5 * 2500 * BABBLE_S, b
    assert p["rejected_total"] > 0, p                       # it did babble on the command's ID
    assert p["fail_safe_entries"] == 0 and p["fault"] is None, p
    motion = read_recording(log, load_matrix(VALVE_CYLINDER)).tracks["PlantMotion"]
    t0 = motion.times[0]
    during = [v["PistonPosition"] for t, v in zip(motion.times, motion.values, strict=True)
              if BABBLE_AT_S - 0.5 <= t - t0 <= RUN_S - 0.5]
    assert len(during) > 1000, len(during)
    deviation = max(abs(x - TARGET) for x in during)
    print(f"largest deviation while babbling: {deviation * 1e3:.3f} mm")
    assert deviation < 1e-3, deviation
