"""The split topology's device nodes and the DBC-only foreign controller on a real vcan0.

``hydrahil plant --binding`` with a copy of ``tests/data/foreign_cylinder_split.toml``
runs the valve driver, the position sensor and the pressure transducer of the foreign
axis as three nodes (their own drifting clocks and phases) in one process, and
``tests/dbc_only/foreign_axis_controller.py`` (python-can and cantools only) runs as
another. As in ``test_foreign_matrix_vcan0.py`` the matrix's cycles are slower and the oil
softer, here 40 times (40 ms: three device threads in one process keep that cycle in the
emulated guest, not 20 ms); the topology's phases and pairing window are scaled alike.
A raw python-can socket in this test sees every frame. Run with ``bash tests/vcan/run``; elsewhere skipped.
"""
from __future__ import annotations

import re
import tomllib
from pathlib import Path

import cantools
import numpy as np
import pytest
from slow_matrix import write_slow_matrix
from test_foreign_matrix_vcan0 import (
    BAND_MM,
    FINAL_ERROR_MM,
    FOREIGN_DBC,
    OVERSHOOT_MM,
    PLANT_S,
    REFERENCE_MM,
    SETTLING_S,
    run_with_foreign_controller,
    settling_time,
)

SPLIT_BINDING = Path(__file__).resolve().parents[1] / "data" / "foreign_cylinder_split.toml"
#: Each cycle time of the foreign matrix (1 ms) times this. At 20 ms the three device threads
#: kept 108, 113 and 131 of 150 ticks in the guest (ticks 6.8 ms late at the median, while the
#: one-node plant of test_foreign_matrix_vcan0 kept 150 of 150 in the same run).
SPLIT_FACTOR = 40
#: Share of its 40 ms ticks each device must keep on the guest: a functional check (each device
#: clocked itself through the run), not a timing claim, which TCG cannot support: 75 of 75 each
#: with this test alone in the guest, 63, 61 and 66 of 75 in the whole guest suite on a loaded
#: host, 40, 56 and 50 of 75 at host load 4 (the valve's 35 skipped ticks in bursts of whole
#: periods, its p99 lateness one period).
KEPT_TICKS = 0.4
#: A device's median frame spacing on the guest's vcan0, off its cycle by at most this [s].
PERIOD_TOLERANCE_S = 2e-3


def slow_topology(text: str, factor: int = SPLIT_FACTOR) -> str:
    """The split binding ``text`` naming the slow matrix, every ``phase_s`` and the
    ``pairing_window_s`` [s] times ``factor``."""
    assert 'dbc = "foreign_cylinder.dbc"' in text
    text = text.replace('dbc = "foreign_cylinder.dbc"', 'dbc = "foreign_cylinder_slow.dbc"')
    return re.sub(r"^(phase_s|pairing_window_s)( *= *)([0-9.eE+-]+)",
                  lambda m: f"{m[1]}{m[2]}{float(m[3]) * factor:g}", text, flags=re.MULTILINE)


@pytest.fixture
def slow_split(tmp_path) -> Path:
    """The foreign matrix at 40 ms cycles and a split binding naming it, both in ``tmp_path``."""
    write_slow_matrix(tmp_path / "foreign_cylinder_slow.dbc", SPLIT_FACTOR, source=FOREIGN_DBC)
    binding = tmp_path / "foreign_cylinder_split_slow.toml"
    binding.write_text(slow_topology(SPLIT_BINDING.read_text()))
    return binding


def test_slow_topology_scales_phases_and_window():
    fast, slow = tomllib.loads(SPLIT_BINDING.read_text()), tomllib.loads(slow_topology(SPLIT_BINDING.read_text()))
    assert slow["dbc"] == "foreign_cylinder_slow.dbc"
    assert slow["topology"]["pairing_window_s"] == pytest.approx(SPLIT_FACTOR * fast["topology"]["pairing_window_s"])
    assert [d["phase_s"] for d in slow["device"]] == pytest.approx([SPLIT_FACTOR * d["phase_s"] for d in fast["device"]])
    assert [d["drift_ppm"] for d in slow["device"]] == [d["drift_ppm"] for d in fast["device"]]


@pytest.mark.vcan
def test_split_devices_and_the_foreign_controller_on_vcan0(slow_split):
    topology = tomllib.loads(slow_split.read_text())
    slow_dbc = slow_split.with_name("foreign_cylinder_slow.dbc")
    db = cantools.database.load_file(str(slow_dbc))
    position, command = db.get_message_by_name("CYL_POS"), db.get_message_by_name("VALVE_CMD")
    assert {m.cycle_time for m in db.messages} == {SPLIT_FACTOR}
    frames, plant_summary, controller_summary, stamps, mm, report = run_with_foreign_controller(
        slow_split, slow_dbc, position)

    # Only the foreign matrix's four 29-bit frames on the wire, every one of them.
    assert all(f.is_extended_id for f in frames), report
    assert {f.arbitration_id for f in frames} == {m.frame_id for m in db.messages}, report
    assert plant_summary["fault"] is None and plant_summary["state"] == "running", report
    assert plant_summary["fail_safe_entries"] == 0 and plant_summary["rejected_total"] == 0, report
    assert plant_summary["sensor_saturations"] == 0, report
    assert plant_summary["unprotected_messages"] == ["CYL_POS", "CYL_PRESS", "VALVE_CMD", "VALVE_FB"], report
    # Each device node ran its own clock and phase and sent its own message at its cycle.
    devices = plant_summary["devices"]
    assert list(devices) == [device["name"] for device in topology["device"]], report
    due = round(PLANT_S / (command.cycle_time * 1e-3))
    for device in topology["device"]:
        name, (message_name,) = device["name"], device["messages"]
        message = db.get_message_by_name(message_name)
        cycle_s = message.cycle_time * 1e-3
        figures = devices[name]
        assert figures["period_us"] == pytest.approx(cycle_s * (1 + device["drift_ppm"] * 1e-6) * 1e6), report
        assert figures["phase_us"] == pytest.approx(device["phase_s"] * 1e6), report
        assert figures["cycles"] >= KEPT_TICKS * due, (name, report)
        sent = [f.timestamp for f in frames if f.arbitration_id == message.frame_id]
        # The reader lost none of the device's frames (its first ones may precede the socket's).
        assert figures["frames_sent"] - len(sent) < 3, (name, figures, len(sent))
        assert np.median(np.diff(sent)) == pytest.approx(cycle_s, abs=PERIOD_TOLERANCE_S), (name, report)
    assert plant_summary["frames_accepted"] >= 0.9 * plant_summary["cycles"], report
    # The controller ran the DBC's 40 ms cycle and heard the position device.
    assert controller_summary["period_s"] == pytest.approx(SPLIT_FACTOR * 1e-3), report
    assert controller_summary["positions_heard"] >= 0.9 * devices["position"]["cycles"], report
    # Tracking in mm on the wire: 100 mm is the model's 0.1 m step.
    assert mm[0] == pytest.approx(0.0, abs=1.0), report
    assert settling_time(stamps, mm, REFERENCE_MM, BAND_MM) <= SETTLING_S, report
    assert max(mm) < REFERENCE_MM + OVERSHOOT_MM, report
    assert mm[-1] == pytest.approx(REFERENCE_MM, abs=FINAL_ERROR_MM), report
    assert controller_summary["position_mm"] == pytest.approx(REFERENCE_MM, abs=FINAL_ERROR_MM), report
