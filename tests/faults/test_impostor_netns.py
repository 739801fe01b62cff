"""A third process on the ``udp_multicast`` bus sends the valve command under a 29-bit ID.

The impostor (``tests/dbc_only/babbler.py --impostor``) sends well-formed
``ValveCommandFrame`` payloads (valid E2E CRC and counter, +100 %) under the extended ID
0x80, 1000 per second, while the DBC-only controller drives the hydrahil plant. The
plant must count them as foreign and keep following the real command (before, in
lockstep, such frames drove the piston 298 mm off its setpoint, to the end stop).
"""
from __future__ import annotations

import json

import pytest
from test_two_process_netns import (  # noqa: F401
    BUS,
    RUN_S,
    TARGET,
    VALVE_COMMAND,
    hydrahil_plant,
    minimal_controller,
    on_bus,
    start,
    stop,
    summary,
)

pytestmark = pytest.mark.netns


def test_a_29_bit_impostor_on_the_bus_is_foreign_to_the_plant(start, netns):  # noqa: F811 (fixture)
    ctrl = minimal_controller(start)
    on_bus(netns, ctrl, VALVE_COMMAND)
    impostor = start("babbler", *BUS, "--duration", RUN_S + 3, "--rate", 1000, "--impostor", "ValveCommandFrame")
    p = summary(hydrahil_plant(start))
    b = summary(impostor)
    c = stop(ctrl)
    print("plant:", json.dumps(p), "\nimpostor:", json.dumps(b), "\nminimal controller:", json.dumps(c))

    assert b["sent"] >= 0.5 * 1000 * RUN_S, b
    # the impostor's frames reached the plant (its own frames come back on udp_multicast too)
    assert p["foreign"] - p["frames_sent"] >= 0.3 * 1000 * RUN_S, p
    assert p["rejected_total"] == 0, p["rejected"]            # and were not taken for the command
    assert p["fault"] is None, p
    assert c["final_position"] == pytest.approx(TARGET, abs=1e-3), c
