"""``hydrahil plant --machine`` and the DBC-only machine controller as two processes on ``udp_multicast``.

Both run inside a private network namespace (only ``lo``, multicast routed to it). The
controller (``tests/dbc_only/j1939_machine_commander.py``) runs with ``hydrahil`` made
unimportable in its process: python-can, cantools and can-j1939 only. A ``udp_multicast``
bus hears its own frames: both sides must ignore their own.
"""
from __future__ import annotations

import json
import signal
import sys

import pytest
from netns import CHANNEL, REPO, last_json, node_env, popen_in, run_in, wait_for_frame

from hydrahil.bus import j1939_diagnostics as dm
from hydrahil.devices import aux_valve as av

pytestmark = pytest.mark.netns

WITHOUT_HYDRAHIL = ("import runpy, sys; sys.modules['hydrahil'] = None; del sys.argv[0]; "
                    "runpy.run_path(sys.argv[0], run_name='__main__')")
COMMANDER = REPO / "tests" / "dbc_only" / "j1939_machine_commander.py"
POS00 = 0x0CFF5080


def test_dbc_only_controller_process_drives_the_machine_process(netns):
    plant = popen_in(netns, [sys.executable, "-m", "hydrahil", "plant", "--machine", "excavator", "-i", "udp_multicast",
                             "-c", CHANNEL, "--duration", "120", "--json", "--quiet", "--fault", "stuck-spool:bucket"],
                     cwd=REPO, env=node_env())
    try:
        assert wait_for_frame(netns, POS00, timeout=60.0), "the machine sent no POS00"
        done = run_in(netns, [sys.executable, "-c", WITHOUT_HYDRAHIL, str(COMMANDER), "--dbc", str(av.DBC),
                              "--interface", "udp_multicast", "--channel", CHANNEL], timeout=90.0, cwd=REPO,
                      env=node_env())
        assert done.returncode == 0, done.stderr[-3000:]
        seen = json.loads(done.stdout.strip().splitlines()[-1])
    finally:
        plant.send_signal(signal.SIGTERM)
    summary = last_json(plant)
    assert seen["claimed"] and seen["sent"] > 20
    assert seen["raised"]["position"] > seen["start"] + 0.01                  # the boom rose at 60 %
    assert seen["raised"]["flow"]["ExtendPortMeasuredFlow"] == pytest.approx(60, abs=10)
    assert seen["pumps"]["FlowLimited"] == 1                                  # four at 100 %: the pump saturates
    assert seen["limits"] == [av.LIMITED_HIGH, av.LIMITED_HIGH, av.NON_RECOVERABLE_FAULT, av.LIMITED_HIGH]
    assert [0x72, [[dm.section_spn(2, "flow"), 7]]] in seen["dm1"]          # the stuck bucket spool's DTC
    assert all(device["claim"] == "claimed" for device in summary["devices"].values())
    assert summary["devices"]["valve-0"]["commands"] > 10 and summary["timing"]["echoes_dropped"] > 0
