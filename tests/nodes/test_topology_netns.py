"""The split topology's device nodes and the DBC-only foreign controller as two processes.

``hydrahil plant --binding tests/data/foreign_cylinder_split.toml`` runs the valve driver,
the position sensor and the pressure transducer of the foreign axis, each on its own
drifting clock and phase; ``tests/dbc_only/foreign_axis_controller.py`` knows nothing but
the foreign DBC. Both run on ``udp_multicast`` inside a private network namespace; the
plant's ``--log`` (read back with python-can) shows every device's frames on the wire.
"""
from __future__ import annotations

import json
import signal
import sys
import time
import tomllib
from pathlib import Path

import can
import cantools
import numpy as np
import pytest
from netns import CHANNEL, last_json, node_env, popen_in, wait_for_frame

pytestmark = pytest.mark.netns

REPO = Path(__file__).resolve().parents[2]
DATA = Path(__file__).resolve().parents[1] / "data"
SPLIT = DATA / "foreign_cylinder_split.toml"
FOREIGN_DBC = DATA / "foreign_cylinder.dbc"
CONTROLLER = Path(__file__).resolve().parents[1] / "dbc_only" / "foreign_axis_controller.py"
BUS = ["-i", "udp_multicast", "-c", CHANNEL]
PLANT_S = 3.0
REFERENCE_MM = 100.0
#: Share of a device's due ticks it must keep on a loaded 2-core host (2907 of 3000 seen
#: for the valve with the controller in the same namespace, 2389 for the position sensor
#: with two other CPU-bound processes on the host, 1134 on a CI host under load); the rest
#: must be counted as skipped (every due tick is run or counted: ACCOUNTED_TICKS).
KEPT_TICKS = 0.2
#: Share of a device's due ticks (``PLANT_S`` over its cycle) that are run or counted as skipped.
ACCOUNTED_TICKS = 0.95
#: Median spacing of a device's frames in the log, off its own period by at most this share
#: of it. Real time on a loaded host: 1.034 ms was seen for a 1 ms device with 699 of 2730
#: ticks overrun. The drift itself (ppm) is checked exactly in lockstep (tests/nodes/test_topology.py).
PERIOD_TOLERANCE = 0.1
#: Spacings of at least this many periods hold a skipped tick (the summary counts those); the
#: period is judged on the others. On a host losing time to others, 843 of 2231 ticks overrun
#: put the median of all spacings at 1.11-1.35 ms for a 1 ms device.
SKIPPED_TICK = 1.5


def run_split(netns, binding: Path, log: Path) -> tuple[dict, dict]:
    """The controller, then the split plant for ``PLANT_S`` s; both summaries."""
    controller = popen_in(netns, [sys.executable, str(CONTROLLER), "--dbc", str(FOREIGN_DBC), *BUS,
                                  "--duration", "60", "--reference-mm", str(REFERENCE_MM)], cwd=REPO, env=node_env())
    plant = None
    try:
        assert wait_for_frame(netns, 0x0CFF0427, timeout=30.0), "the foreign controller never sent VALVE_CMD"
        plant = popen_in(netns, [sys.executable, "-m", "hydrahil", "plant", *BUS, "--duration", str(PLANT_S),
                                 "--json", "--timeout-cycles", "200", "--binding", str(binding), "--log", str(log)],
                         cwd=REPO, env=node_env())
        plant_summary = last_json(plant)
        time.sleep(0.3)
        controller.send_signal(signal.SIGTERM)
        controller_summary = last_json(controller)
    finally:
        for proc in (controller, plant):
            if proc is not None and proc.poll() is None:
                proc.kill()
    return plant_summary, controller_summary


def test_split_devices_and_the_foreign_controller_on_udp_multicast(netns, tmp_path):
    topology = tomllib.loads(SPLIT.read_text())
    db = cantools.database.load_file(str(FOREIGN_DBC))
    plant_summary, seen = run_split(netns, SPLIT, tmp_path / "split.log")
    frames = list(can.LogReader(str(tmp_path / "split.log")))
    report = f"\nplant: {json.dumps(plant_summary)}\ncontroller: {json.dumps(seen)}"

    assert plant_summary["state"] == "running" and plant_summary["fault"] is None, report
    assert plant_summary["fail_safe_entries"] == 0 and plant_summary["rejected_total"] == 0, report
    assert plant_summary["sensor_saturations"] == 0, report
    # The valve node takes the command and sends its feedback; the sensors are their own nodes.
    assert plant_summary["unprotected_messages"] == ["CYL_POS", "CYL_PRESS", "VALVE_CMD", "VALVE_FB"], report
    devices = plant_summary["devices"]
    assert list(devices) == [device["name"] for device in topology["device"]], report

    for device in topology["device"]:
        name, (message_name,) = device["name"], device["messages"]
        message = db.get_message_by_name(message_name)
        cycle_s = message.cycle_time * 1e-3
        period_s = cycle_s * (1 + device["drift_ppm"] * 1e-6)
        figures = devices[name]
        assert figures["period_us"] == pytest.approx(period_s * 1e6, abs=1e-6), (name, report)
        assert figures["phase_us"] == pytest.approx(device["phase_s"] * 1e6, abs=1e-6), (name, report)
        assert figures["cycles"] >= KEPT_TICKS * PLANT_S / cycle_s, (name, report)
        assert figures["cycles"] + figures["skipped"] >= ACCOUNTED_TICKS * PLANT_S / cycle_s, (name, report)
        assert figures["frames_sent"] == figures["cycles"], (name, report)
        # Its frames on the wire, 29-bit, at its own cycle.
        stamps = [f.timestamp for f in frames if f.arbitration_id == message.frame_id and f.is_rx]
        assert len(stamps) >= KEPT_TICKS * PLANT_S / cycle_s, (name, len(stamps), report)
        assert all(f.is_extended_id for f in frames if f.arbitration_id == message.frame_id), name
        spacing = np.diff(stamps)
        consecutive = spacing[spacing < SKIPPED_TICK * period_s]    # a skipped tick is counted, not timed
        assert len(consecutive) >= KEPT_TICKS * len(spacing), (name, len(consecutive), len(spacing), report)
        assert np.median(consecutive) == pytest.approx(period_s, rel=PERIOD_TOLERANCE), (name, report)

    # The step tracked in mm on the wire: the controller's last position and the log's.
    position = db.get_message_by_name("CYL_POS")
    mm = [position.decode(bytes(f.data))["Position"] for f in frames
          if f.arbitration_id == position.frame_id and f.is_rx]
    assert seen["positions_heard"] > 300, report
    assert seen["position_mm"] == pytest.approx(REFERENCE_MM, abs=3.0), report
    assert mm[0] == pytest.approx(0.0, abs=1.0) and mm[-1] == pytest.approx(REFERENCE_MM, abs=3.0), report
    assert max(mm) < REFERENCE_MM * 1.1, report
