"""The foreign CANopen master and ``hydrahil plant --device cia408`` as two processes on ``udp_multicast``.

Both run inside a private network namespace (only ``lo``, multicast routed to it: no
frame leaves the machine). The master (``tests/canopen_only_master.py``) runs with
``hydrahil`` made unimportable in its process, so it can only be what it claims: a master
built on ``canopen`` and python-can with the two EDS files. It starts first; once its
heartbeat is heard the plant starts, so the master hears both boot-ups. The nodes sit
at IDs 5 and 9 here, not the defaults. A
``udp_multicast`` bus hears its own frames: each side must ignore its own.
"""
from __future__ import annotations

import json
import signal
import subprocess
import sys

import pytest
from netns import CHANNEL, REPO, last_json, node_env, popen_in, wait_for_frame
from test_canopen_foreign_master import MASTER, assert_devices_counted, assert_master_saw_a_cia408_valve, master_args

pytestmark = pytest.mark.netns

#: Runs ``sys.argv[1]`` as ``__main__`` with every ``hydrahil`` import failing.
WITHOUT_HYDRAHIL = ("import runpy, sys; sys.modules['hydrahil'] = None; del sys.argv[0]; "
                    "runpy.run_path(sys.argv[0], run_name='__main__')")
MASTER_HEARTBEAT = 0x701
#: Node IDs other than the defaults (16, 17), not adjacent: the EDS's $NODEID formulas at work.
NODE_ID, ENCODER_NODE_ID = 5, 9
PLANT_S = 300         # s, safety net only: the plant is stopped with SIGTERM when the master is done
MASTER_TIMEOUT_S = 240.0


def test_foreign_master_process_drives_the_cia408_plant_process(netns):
    master = popen_in(netns, [sys.executable, "-c", WITHOUT_HYDRAHIL, str(MASTER),
                              *master_args("udp_multicast", CHANNEL, node_id=NODE_ID, encoder_node_id=ENCODER_NODE_ID)],
                    cwd=REPO, env=node_env())
    plant = None
    try:
        assert wait_for_frame(netns, MASTER_HEARTBEAT, timeout=30.0), "the master sent no heartbeat"
        plant = popen_in(netns, [sys.executable, "-m", "hydrahil", "plant", "--device", "cia408",
                                 "--node-id", NODE_ID, "--encoder-node-id", ENCODER_NODE_ID,
                                 "-i", "udp_multicast", "-c", CHANNEL, "--duration", PLANT_S, "--json"],
                         cwd=REPO, env=node_env())
        try:
            out, err = master.communicate(timeout=MASTER_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            master.kill()
            out, err = master.communicate()
        seen = json.loads(out.strip().splitlines()[-1]) if out.strip() else {"stderr": err[-3000:]}
        plant.send_signal(signal.SIGTERM)
        devices = last_json(plant)
    finally:
        for proc in (master, plant):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.communicate()
    print("master:", json.dumps(seen), "\nplant:", json.dumps(devices))
    assert master.returncode in (0, 1), err[-3000:]
    assert_master_saw_a_cia408_valve(seen, node_id=NODE_ID, encoder_node_id=ENCODER_NODE_ID)
    assert master.returncode == 0
    assert devices["nodes"] == {"valve": NODE_ID, "encoder": ENCODER_NODE_ID}, devices
    assert_devices_counted(devices["devices"], NODE_ID, ENCODER_NODE_ID)
