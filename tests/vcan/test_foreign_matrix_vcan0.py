"""A DBC-only foreign controller drives hydrahil's plant through a binding on a real vcan0.

The matrix is ``tests/data/foreign_cylinder.dbc`` (other names, mm and kPa, no E2E,
29-bit IDs) with each cycle time times 20 (``slow_matrix.write_slow_matrix``: 20 ms, a
cycle the emulated guest keeps), bound to the valve-cylinder model by a copy of
``tests/data/foreign_cylinder.toml``. ``hydrahil plant --binding`` and
``tests/dbc_only/foreign_axis_controller.py`` (python-can and cantools only, its command
cycle read from the DBC) run as two processes on vcan0; a raw python-can socket in this
test sees every frame. Run with ``bash tests/vcan/run``; elsewhere skipped.
"""
from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import cantools
import pytest
from slow_matrix import plant_param_args, write_slow_matrix
from test_socketcan_vcan0 import SLOW_PATIENCE, UNSEEN_START_TIMEOUT_S, hydrahil, open_bus, summary_of, wait_for_frame

pytestmark = pytest.mark.vcan

TESTS = Path(__file__).resolve().parents[1]
FOREIGN_DBC = TESTS / "data" / "foreign_cylinder.dbc"
FOREIGN_BINDING = TESTS / "data" / "foreign_cylinder.toml"
CONTROLLER = TESTS / "dbc_only" / "foreign_axis_controller.py"
#: The plant's run: 150 cycles of 20 ms.
PLANT_S = 3.0
REFERENCE_MM = 100.0
#: Tracking bounds on vcan0. On the host (virtual bus, real time) the 100 mm step enters
#: the 5 % band after 0.8 s and ends 0.01 mm off without overshoot; on the guest's vcan0
#: after 0.65 to 0.76 s, peak 99.99 mm, 0.011 to 0.014 mm off (four runs).
SETTLING_S = 2.0
BAND_MM = 5.0
OVERSHOOT_MM = 10.0
FINAL_ERROR_MM = 1.0
#: Share of the plant's 20 ms ticks it must keep on the guest.
KEPT_TICKS = 0.8


@pytest.fixture
def slow_binding(tmp_path) -> Path:
    """The foreign matrix at 20 ms cycles and a binding naming it, both in ``tmp_path``."""
    write_slow_matrix(tmp_path / "foreign_cylinder_slow.dbc", source=FOREIGN_DBC)
    text = FOREIGN_BINDING.read_text()
    assert 'dbc = "foreign_cylinder.dbc"' in text
    binding = tmp_path / "foreign_cylinder_slow.toml"
    binding.write_text(text.replace('dbc = "foreign_cylinder.dbc"', 'dbc = "foreign_cylinder_slow.dbc"'))
    return binding


def settling_time(stamps: list[float], values: list[float], target: float, band: float) -> float:
    """Time [s] from ``stamps[0]`` after which every value stays within ``band`` of ``target``."""
    outside = [t for t, v in zip(stamps, values, strict=False) if abs(v - target) > band]
    return (outside[-1] if outside else stamps[0]) - stamps[0]


def run_with_foreign_controller(binding: Path, dbc: Path, position) -> tuple[list, dict, dict, list, list, str]:
    """The DBC-only controller on vcan0, then ``hydrahil plant --binding`` for ``PLANT_S`` s.

    Returns every frame seen on vcan0, the plant's and the controller's summaries, the
    times [s] and values [mm] of the ``position`` message's frames, and a report to print.
    """
    command = cantools.database.load_file(str(dbc)).get_message_by_name("VALVE_CMD")
    reader = open_bus()  # every frame on vcan0, 11-bit or 29-bit
    controller = plant = None
    try:
        controller = subprocess.Popen(
            [sys.executable, str(CONTROLLER), "--dbc", str(dbc), "-i", "socketcan", "-c", "vcan0",
             "--duration", "900", "--reference-mm", str(REFERENCE_MM)],
            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        frames = [wait_for_frame(reader, command.frame_id, controller, "foreign controller")]
        plant = hydrahil("plant", "--binding", str(binding), *plant_param_args(), "--duration", str(PLANT_S),
                         "--timeout-cycles", SLOW_PATIENCE, "--json")
        # The frames wait in the reader's large socket buffer, read after the run: the
        # guest's two vCPUs go to the nodes meanwhile.
        plant_summary = summary_of(plant, "plant", timeout=UNSEEN_START_TIMEOUT_S)
        controller.send_signal(signal.SIGTERM)
        controller_summary = summary_of(controller, "foreign controller")
        while (msg := reader.recv(timeout=0.5)) is not None:
            frames.append(msg)
    finally:
        reader.shutdown()
        for proc in (controller, plant):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()

    positions = [(f.timestamp, position.decode(bytes(f.data))["Position"]) for f in frames
                 if f.arbitration_id == position.frame_id]
    stamps, mm = [t for t, _ in positions], [x for _, x in positions]
    report = (f"\nplant: {json.dumps(plant_summary)}\ncontroller: {json.dumps(controller_summary)}"
              f"\n{len(frames)} frames, {len(mm)} CYL_POS; settling "
              f"{settling_time(stamps, mm, REFERENCE_MM, BAND_MM) if mm else None} s, peak {max(mm, default=None)} mm")
    print(report)
    return frames, plant_summary, controller_summary, stamps, mm, report


def test_foreign_controller_drives_the_bound_plant_on_vcan0(slow_binding):
    slow_dbc = slow_binding.with_name("foreign_cylinder_slow.dbc")
    db = cantools.database.load_file(str(slow_dbc))
    position, command = db.get_message_by_name("CYL_POS"), db.get_message_by_name("VALVE_CMD")
    assert {m.cycle_time for m in db.messages} == {20}
    ids = {m.frame_id for m in db.messages}
    frames, plant_summary, controller_summary, stamps, mm, report = run_with_foreign_controller(
        slow_binding, slow_dbc, position)

    # Only the foreign matrix's four 29-bit frames on the wire, every one of them.
    assert all(f.is_extended_id for f in frames), report
    assert {f.arbitration_id for f in frames} == ids, report
    # The reader lost none of the plant's frames (its first ones may precede the socket's).
    from_plant = sum(f.arbitration_id != command.frame_id for f in frames)
    assert plant_summary["frames_sent"] - from_plant < 3, (plant_summary["frames_sent"], from_plant)
    # The plant kept the 20 ms cycle, heard a command on (nearly) every tick, no E2E anywhere.
    # Every deadline is accounted for; under TCG on a loaded host the plant skips some
    # ticks (counted, never run late in a burst): 150, 150, 149, 142 and 128 of 150 kept with
    # a host load of 3 on 2 cores (128 while this test still read the bus during the run).
    due = round(PLANT_S / (position.cycle_time * 1e-3))
    assert due - 2 <= plant_summary["cycles"] + plant_summary["skipped"] <= due + 5, report
    assert plant_summary["cycles"] >= KEPT_TICKS * due, report
    assert plant_summary["frames_accepted"] >= 0.9 * plant_summary["cycles"], report
    assert plant_summary["rejected_total"] == 0, report
    assert plant_summary["fault"] is None and plant_summary["state"] == "running", report
    assert plant_summary["fail_safe_entries"] == 0, report
    assert plant_summary["sensor_saturations"] == 0, report  # positions fit CYL_POS's range in mm
    assert plant_summary["unprotected_messages"] == ["CYL_POS", "CYL_PRESS", "VALVE_CMD", "VALVE_FB"], report
    # The controller ran the DBC's 20 ms cycle and heard the plant's positions.
    assert controller_summary["period_s"] == pytest.approx(0.02), report
    assert controller_summary["positions_heard"] >= 0.9 * plant_summary["cycles"], report
    assert len(mm) >= 0.9 * plant_summary["cycles"], report
    # Tracking in mm on the wire: 100 mm is the model's 0.1 m step.
    assert mm[0] == pytest.approx(0.0, abs=1.0), report
    assert settling_time(stamps, mm, REFERENCE_MM, BAND_MM) <= SETTLING_S, report
    assert max(mm) < REFERENCE_MM + OVERSHOOT_MM, report
    assert mm[-1] == pytest.approx(REFERENCE_MM, abs=FINAL_ERROR_MM), report
    assert controller_summary["position_mm"] == pytest.approx(REFERENCE_MM, abs=FINAL_ERROR_MM), report
