"""A maker's drive across processes: ``hydrahil plant --device cia402 --eds FILE`` and
``hydrahil controller --device cia402 --eds FILE`` on ``udp_multicast`` in a private network
namespace (no frame leaves the machine). The plant starts first; once its heartbeat is
heard, the controller resets, configures and enables it and runs the law. Functional
checks only: the host is shared, nothing here judges timing.
"""
from __future__ import annotations

import json
import signal
import sys

import pytest
from netns import CHANNEL, REPO, last_json, node_env, popen_in, run_in, wait_for_frame
from real_files import real_devices_folder

pytestmark = pytest.mark.netns

DRIVE_ID = 32
#: Slack for a loaded host: 500 ms heartbeats and guard periods (missed after 1.25 s), a 3 s run of the law.
TIMING = ["--heartbeat-ms", "500"]
PLANT_S = 300   # s, safety net only: the plant is stopped with SIGTERM when the controller is done


@pytest.mark.parametrize("name, error_control", [("technosoft_iPOS.eds", "guarding"),
                                                 ("elmo_gold_drive.dcf", "heartbeat")])
def test_controller_process_drives_a_makers_drive_in_the_plant_process(netns, name, error_control):
    path = real_devices_folder() / "eds" / name
    bus = ["-i", "udp_multicast", "-c", CHANNEL]
    plant = popen_in(netns, [sys.executable, "-m", "hydrahil", "plant",
                             "--device", "cia402", "--eds", str(path), *bus, *TIMING, "--duration", PLANT_S,
                             "--json"], cwd=REPO, env=node_env())
    try:
        assert wait_for_frame(netns, 0x700 + DRIVE_ID, timeout=60.0), "the plant sent no boot-up or heartbeat"
        controller = run_in(netns, [sys.executable, "-m", "hydrahil", "controller", "--device",
                                    "cia402", "--eds", str(path), "--law", "pid", "--reference", "step:0.05",
                                    "--error-control", error_control, *bus, *TIMING, "--duration", "3", "--json"],
                            timeout=240.0, cwd=REPO, env=node_env())
        plant.send_signal(signal.SIGTERM)
        devices = last_json(plant)
    finally:
        if plant.poll() is None:
            plant.kill()
            plant.communicate()
    assert controller.returncode == 0, controller.stderr[-3000:]
    assert "error:" not in controller.stderr, controller.stderr
    seen = json.loads([line for line in controller.stdout.splitlines() if line.strip()][-1])
    print("controller:", json.dumps(seen), "\nplant:", json.dumps(devices))
    assert seen["law_steps"] > 0 and seen["fault"] is None, seen
    assert seen["error_control"][str(DRIVE_ID)] == error_control
    drive = devices["devices"]["drive"]
    assert drive["sdo_aborts"] == 0 and drive["malformed"] == 0, drive
    assert (drive["guard_requests"] > 0) == (error_control == "guarding"), drive
    assert drive["drive_state"] in ("SWITCH ON DISABLED", "QUICK STOP ACTIVE"), drive   # quick stop at the end
