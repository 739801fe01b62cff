"""A rest-bus node silenced, delayed or faulted like the contract's nodes (the fault library's frame faults)."""
from __future__ import annotations

import numpy as np
import pytest
from restbus_harness import lockstep_frames, rest_bus

from hydrahil.errors import ConfigError


def test_a_silenced_node_sends_nothing_in_its_window_and_the_others_go_on():
    bus = rest_bus({"faults": {"ENGINE": ["drop:0.2:0.3"]}})
    frames = lockstep_frames(bus, 1.0)
    times = np.array([t for t, _, _ in frames["EngineData"]])
    assert not np.any((times > 0.2 - 1e-9) & (times < 0.5 - 1e-9))
    assert np.allclose(times, [t for t in np.arange(0, 1.0 + 1e-9, 0.02) if not 0.2 - 1e-9 < t < 0.5 - 1e-9])
    assert len(frames["DisplayHeartbeat"]) == 11          # the display keeps sending
    summary = bus.summary()["ENGINE"]
    # 15 ticks of 20 ms with EngineData and BrakeE2E, 8 with Gearbox, 6 with EngineLoad (from 0.23 s)
    assert summary["frames_withheld"] == 15 + 30 + 15 + 6


def test_a_delayed_node_sends_every_frame_late_and_in_order():
    frames = lockstep_frames(rest_bus({"faults": {"DISPLAY": ["delay:0:inf:ms=30"]}}), 1.0)
    times = [t for t, _, _ in frames["DisplayHeartbeat"]]
    assert times == pytest.approx([0.03 + 0.1 * k for k in range(10)], abs=1e-9)
    assert [v["HeartbeatState"] for _, v, _ in frames["DisplayHeartbeat"]] == [7] * 10


def test_bad_crc_on_a_node_corrupts_its_e2e_frames():
    frames = lockstep_frames(rest_bus({"faults": {"ENGINE": ["bad-crc:0:inf:message=BrakeE2E"]}}), 0.1)
    clean = lockstep_frames(rest_bus(), 0.1)
    assert [d[0] ^ 0xFF for _, _, d in frames["BrakeE2E"]] == [d[0] for _, _, d in clean["BrakeE2E"]]
    assert [d for _, _, d in frames["EngineData"]] == [d for _, _, d in clean["EngineData"]]


@pytest.mark.parametrize(("faults", "says"), [
    ({"NOBODY": ["drop:0:1"]}, "rest_bus.faults names NOBODY, no node of the DBC"),
    ({"ECU": ["drop:0:1"]}, "rest_bus.faults names ECU, which sends nothing on this rest bus"),
    ({"ENGINE": ["stuck:0:1:signal=Load"]}, "a rest-bus node takes drop, delay, duplicate, bad-crc, wrong-dlc, "
                                            "bus-off, not stuck"),
    ({"ENGINE": ["drop:0:1:message=EcuCommand"]}, "ENGINE sends no message 'EcuCommand'"),
])
def test_a_fault_the_node_cannot_take_is_one_config_error(faults, says):
    with pytest.raises(ConfigError, match=says.replace("(", r"\(")):
        rest_bus({"faults": faults})


def test_frame_accounting_of_a_faulted_run_balances_beside_a_rest_bus(tmp_path, capsys):
    import json
    from pathlib import Path

    from hydrahil.cli import main
    dbc = Path(__file__).parent / "data" / "rest_bus.dbc"
    code = main(["demo", "--clock", "virtual", "--duration", "0.5", "--rest-bus", str(dbc), "--fault", "drop:0.1:0.1",
                 "--json", "--plot", "none"])
    frames = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["frames"]
    assert code == 0
    # The drive's nodes: sent - withheld reached the wire; the rest bus's frames are counted apart
    # and the recording holds both.
    assert frames["withheld"] > 0 and frames["carried"] == frames["to_bus"] == frames["sent"] - frames["withheld"]
    assert frames["carried_beside"] > 0
    assert frames["recorded"] == frames["carried"] + frames["carried_beside"]
    assert frames["balanced"] is True
