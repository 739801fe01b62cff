"""The foreign CANopen master and ``hydrahil plant --device cia408`` as two processes on a real vcan0.

The same pair as ``tests/devices/test_canopen_netns.py`` on SocketCAN in the QEMU guest (``bash
tests/vcan/run``; elsewhere skipped): the master (``tests/canopen_only_master.py``,
``canopen`` and python-can only, ``hydrahil`` unimportable in its process) starts first,
the plant once the master's heartbeat is on vcan0. The guest's Python is several times
slower than the host's (TCG), so the cycles are slow and the waits long: a 50 ms SYNC,
200 ms heartbeats and event timer, a 2 s command timeout, a 5 s heartbeat consumer time
and wide bounds for the periods; the plant's oil is the softer one of
``slow_matrix.py`` (cheaper physics). Every check is functional; nothing here claims timing.
"""
from __future__ import annotations

import json
import signal
import subprocess
import sys

import pytest
from slow_matrix import plant_param_args
from test_canopen_foreign_master import (
    ENCODER_NODE_ID,
    MASTER,
    NODE_ID,
    assert_devices_counted,
    assert_master_saw_a_cia408_valve,
    master_args,
)
from test_canopen_netns import WITHOUT_HYDRAHIL
from test_socketcan_vcan0 import EXIT_TIMEOUT_S, REPO, hydrahil, open_bus, summary_of, wait_for_frame

pytestmark = pytest.mark.vcan

MASTER_HEARTBEAT = 0x701
COMMAND_TIMEOUT_MS = 2000
#: Slow cycles for the emulated guest: SYNC [ms], heartbeat and TPDO2 event timer [ms].
#: Bounds of the heartbeat and event-timer periods' medians under TCG (factors of the
#: configured 200 ms). Both run on the device's ticks, and the guest keeps a few dozen of the
#: valve's 1 ms ticks a second: a quiet host gave 196 ms (heartbeat) and 227 ms (TPDO2), one
#: with a load average of 6 on its 2 cores 780 ms and 1.35 s. The periods themselves are
#: judged on the host (tests/devices/test_canopen_foreign_master.py, tests/devices/test_canopen_netns.py).
PERIOD_RANGE = (0.5, 5.0)
GUEST_TIMING = ["--sync-ms", "50", "--heartbeat-ms", "200", "--consumer-ms", "5000", "--event-timer-ms", "200",
                "--period-band", "4", "--observe-s", "8", "--move-s", "0.5", "--patience", "60",
                "--sdo-timeout", "5", "--boot-timeout", "600"]
#: How much later than the command timeout the EMCY may come: the guest keeps a few dozen of
#: the valve's 1 ms ticks a second, and a heartbeat or TPDO there is seen up to 0.6 s late.
EMCY_LATE_S = 5.0
MASTER_TIMEOUT_S = 900.0


def test_foreign_master_drives_the_cia408_plant_on_vcan0():
    reader = open_bus(can_filters=[{"can_id": MASTER_HEARTBEAT, "can_mask": 0x7FF, "extended": False}])
    master = plant = None
    try:
        master = subprocess.Popen(
            [sys.executable, "-c", WITHOUT_HYDRAHIL, str(MASTER),
             *master_args("socketcan", "vcan0", *GUEST_TIMING, command_timeout_ms=COMMAND_TIMEOUT_MS)],
            cwd=REPO, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_for_frame(reader, MASTER_HEARTBEAT, master, "foreign master")
        plant = hydrahil("plant", "--device", "cia408", "--node-id", str(NODE_ID), "--encoder-node-id",
                         str(ENCODER_NODE_ID), *plant_param_args(), "--duration", "3600", "--json")
        try:
            out, err = master.communicate(timeout=MASTER_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            master.kill()
            out, err = master.communicate()
        plant.send_signal(signal.SIGTERM)
        devices = summary_of(plant, "plant", timeout=EXIT_TIMEOUT_S)
    finally:
        reader.shutdown()
        for proc in (master, plant):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
    assert out.strip(), f"the master printed nothing\nstderr:\n{err[-3000:]}"
    seen = json.loads(out.strip().splitlines()[-1])
    print("master:", json.dumps(seen), "\nplant:", json.dumps(devices))
    assert_master_saw_a_cia408_valve(seen, period_range=PERIOD_RANGE, command_timeout_ms=COMMAND_TIMEOUT_MS,
                                     emcy_late_s=EMCY_LATE_S)
    assert master.returncode == 0, err[-3000:]
    assert devices["nodes"] == {"valve": NODE_ID, "encoder": ENCODER_NODE_ID}, devices
    assert_devices_counted(devices["devices"])


#: A maker's drive on vcan0: slow cycles for the guest (20 ms SYNC, 1 s heartbeats, 20 s per phase).
MAKER_TIMING = ["--cycle-ms", "20", "--heartbeat-ms", "1000", "--phase-timeout", "20"]
#: The master's wait for the drive's and its encoder's boot-ups: the guest's plant answers the
#: reset of each node in turn, and a slow host has taken more than 10 s for the second one.
MAKER_BOOT_TIMEOUT = ["--boot-timeout", "120"]
MAKER_DRIVE_ID = 32


def test_hydrahils_master_drives_a_makers_emulated_drive_on_vcan0():
    """``hydrahil plant --device cia402 --eds`` with a real Technosoft file, mastered by
    ``hydrahil controller`` with the same file, by node guarding, over SocketCAN."""
    from real_files import real_devices_folder

    path = real_devices_folder() / "eds" / "technosoft_iPOS.eds"
    reader = open_bus(can_filters=[{"can_id": 0x700 + MAKER_DRIVE_ID, "can_mask": 0x7FF, "extended": False}])
    plant = controller = None
    try:
        plant = hydrahil("plant", "--device", "cia402", "--eds", str(path), *MAKER_TIMING[2:4],
                         "--duration", "3600", "--json")
        wait_for_frame(reader, 0x700 + MAKER_DRIVE_ID, plant, "plant")
        controller = hydrahil("controller", "--device", "cia402", "--eds", str(path), "--law", "pid",
                              "--reference", "step:0.05", "--error-control", "guarding", *MAKER_TIMING,
                              *MAKER_BOOT_TIMEOUT,
                              "--duration", "20", "--json")
        seen = summary_of(controller, "controller", timeout=MASTER_TIMEOUT_S)
        plant.send_signal(signal.SIGTERM)
        devices = summary_of(plant, "plant", timeout=EXIT_TIMEOUT_S)
    finally:
        reader.shutdown()
        for proc in (controller, plant):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
    print("controller:", json.dumps(seen), "\nplant:", json.dumps(devices))
    assert seen["law_steps"] > 0 and seen["error_control"][str(MAKER_DRIVE_ID)] == "guarding", seen
    drive = devices["devices"]["drive"]
    assert drive["guard_requests"] > 0 and drive["sdo_aborts"] == 0, drive
