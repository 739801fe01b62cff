"""A DBC-only machine controller (``tests/dbc_only/j1939_machine_commander.py``: python-can, cantools and
can-j1939, nothing of hydrahil) drives the emulated excavator over a real-time python-can ``virtual`` bus
across threads: the boom moves as the hydraulics say, a fault shows in DM1, four sections at full
saturate the pump."""
import itertools
import os
import sys
import threading
import time
from pathlib import Path

import pytest

from hydrahil.bus import j1939_diagnostics as dm
from hydrahil.bus.transport import open_bus
from hydrahil.devices import aux_valve as av
from hydrahil.machine.emulator import build_machine_emulator
from hydrahil.runtime.realtime import run_realtime

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "dbc_only"))
_channels = itertools.count()


def wait_for(condition, budget_s=20.0):
    deadline = time.monotonic() + budget_s   # the driver's spinning thread holds the GIL: wait on events
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.02)
    return condition()


def rising_speed(history, window_s):
    """Mean rate of the positions of the last ``window_s`` of ``history`` [m/s] (by their arrival times)."""
    last = history[-1][0]
    recent = [(t, v["Position"]) for t, v in history if t >= last - window_s]
    return (recent[-1][1] - recent[0][1]) / (recent[-1][0] - recent[0][0])


def test_dbc_only_controller_moves_the_boom_sees_dm1_and_saturates_the_pump():
    pytest.importorskip("j1939")
    from j1939_machine_commander import MachineCommander
    channel = f"hydrahil-machine-{os.getpid()}-{next(_channels)}"
    emulator = build_machine_emulator("excavator", positions={"boom": 0.5, "arm": 0.5, "bucket": 0.4})
    bus = open_bus("virtual", channel)
    stop = threading.Event()
    runner = threading.Thread(target=run_realtime, args=(emulator.group(), bus, None, stop))
    runner.start()
    commander = MachineCommander(str(av.DBC), channel)
    try:
        assert wait_for(lambda: commander.claimed() and commander.read("POS00") and commander.read("PUMPS"))
        assert commander.sources["POS00"] == 0x80 and commander.sources["PUMPS"] == 0x60
        start = commander.read("POS00")["Position"]
        assert start == pytest.approx(0.5, abs=1e-3)
        boom = emulator.plant.params.function("boom")
        commander.command(0, 60.0)
        assert wait_for(lambda: commander.read("POS00")["Position"] > start + 0.1)
        measured = commander.read("AV00MF")
        assert measured["ExtendPortMeasuredFlow"] == pytest.approx(60, abs=5)       # the section's flow
        speed = rising_speed(commander.history["POS00"], 0.4)
        assert speed == pytest.approx(0.6 * boom.flow_a / boom.area_a, rel=0.3)
        commander.command(0, -40.0)
        high = commander.read("POS00")["Position"]
        assert wait_for(lambda: commander.read("POS00")["Position"] < high - 0.05)  # retracting
        assert commander.read("AV00MF")["ExtendPortMeasuredFlow"] < -30

        emulator.inject("stuck-spool:bucket")
        emulator.inject("leaking-compensator:bucket")
        flow_spn = dm.section_spn(2, "flow")
        assert wait_for(lambda: any(source == 0x72 and dtcs == [(flow_spn, 7), (flow_spn, 16)]
                                    for source, dtcs in list(commander.dm1)))   # two DTCs: reassembled from BAM

        for section in range(4):
            commander.command(section, 100.0)
        assert wait_for(lambda: commander.read("PUMPS").get("FlowLimited") == 1)
        assert wait_for(lambda: all(commander.read(f"AV{n:02d}EF").get("LimitStatus") == av.LIMITED_HIGH
                                    for n in (0, 1, 3)))
        max_flow = emulator.plant.params.pump.max_flow * 6e4
        assert wait_for(lambda: commander.read("PUMPS")["PumpFlow"] == pytest.approx(max_flow, rel=0.05))
        assert commander.read("PRESS")["PumpPressure"] == pytest.approx(commander.read("PUMPS")["PumpPressure"],
                                                                         abs=30)
    finally:
        stop.set()
        runner.join(10)
        commander.close()
        bus.shutdown()
    assert not runner.is_alive()
    assert all(valve.timeouts == 0 for valve in emulator.valves)
