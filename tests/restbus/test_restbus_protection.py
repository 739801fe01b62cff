"""Rest-bus frames as a receiver that knows only the DBC sees them: E2E, counters, checksums.

Profile 2 (``BrakeE2E``, from the DBC's ``E2E_DataID`` and ``E2E_Profile``) is checked
with cantools' own CRC (``tests/dbc_only/dbc_e2e.py``); profile 1 by option with
hydrahil's receiver (its CRC is checked against AUTOSAR's examples in tests/matrix);
the plain rolling counter and the checksum hook's value are decoded by cantools.
"""
from __future__ import annotations

import cantools
from restbus_harness import DBC, lockstep_frames, rest_bus

from hydrahil.matrix.e2e import E2EReceiver, Verdict

import dbc_e2e  # isort: skip  (tests/dbc_only, put on the path by restbus_harness)


def test_e2e_profile_2_from_the_dbc_attributes_passes_a_dbc_only_check():
    frames = lockstep_frames(rest_bus(), 0.5)["BrakeE2E"]
    message = cantools.database.load_file(str(DBC)).get_message_by_name("BrakeE2E")
    assert len(frames) == 51
    assert all(dbc_e2e.crc_ok(message, data) for _, _, data in frames)
    counters = [dbc_e2e.counter_of(message, data) for _, _, data in frames]
    assert counters == [(1 + k) % 16 for k in range(len(frames))]
    assert {v["BrakePressure"] for _, v, _ in frames} == {12.34}


def test_profile_1_by_option_passes_the_profile_1_check():
    table = {"messages": {"Gearbox": {"e2e_profile": 1, "data_id": 0x0123}}}
    frames = lockstep_frames(rest_bus(table), 0.5)["Gearbox"]
    receiver = E2EReceiver(0x0123, 8, 0.02, profile=1)
    verdicts = [receiver.check(data, t) for t, _, data in frames]
    assert verdicts[0] == Verdict.INITIAL and set(verdicts[1:]) == {Verdict.OK}, verdicts
    assert [data[1] & 0x0F for _, _, data in frames[:16]] == [(1 + k) % 15 for k in range(16)]
    wrong_id = E2EReceiver(0x0124, 8, 0.02, profile=1)
    assert {wrong_id.check(data, t) for t, _, data in frames} == {Verdict.CRC}


def test_plain_counter_counts_from_its_start_value_and_the_checksum_hook_seals():
    frames = lockstep_frames(rest_bus({"checksum": "rest_hooks.py:xor_checksum"}), 0.5)["EngineData"]
    counters = [v["EngineAliveCounter"] for _, v, _ in frames]
    assert counters == [(3 + k) % 16 for k in range(len(frames))]   # GenSigStartValue 3, then +1 per frame
    for _, values, data in frames:
        expected = 0
        for byte in data[:7]:
            expected ^= byte
        assert values["EngineChecksum"] == expected


def test_counter_signal_named_by_option():
    table = {"counter": "^$", "messages": {"EngineLoad": {"counter": "Load"}}}
    frames = lockstep_frames(rest_bus(table), 0.5)
    assert [v["Load"] for _, v, _ in frames["EngineLoad"]][:3] == [25.0, 25.5, 26.0]   # raw 50, 51, 52
    assert {v["EngineAliveCounter"] for _, v, _ in frames["EngineData"]} == {3}         # pattern matches none


def test_a_message_with_incomplete_e2e_attributes_is_one_warning_and_left_out(tmp_path):
    path = tmp_path / "incomplete.dbc"
    path.write_text(DBC.read_text() + 'BA_ "E2E_DataID" BO_ 769 5;\n')    # Gearbox: no CRC, no counter
    bus = rest_bus(path=path)
    assert bus.warnings == ["incomplete.dbc: message Gearbox left out of the rest bus: lacks the E2E layout of "
                            "profile 2 (CRC in byte 0, counter in the low nibble of byte 1)"]
    assert "Gearbox" not in {m.name for node in bus.nodes.values() for m in node.messages}
