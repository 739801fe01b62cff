"""analyze measures from where the controller's reference starts, and agrees with the node's own ITSE."""
from __future__ import annotations

import json
import threading
import time

import can

from hydrahil.bus.transport import open_bus
from hydrahil.cli import main
from hydrahil.metrics.report import controller_summary
from hydrahil.run_spec import RunSpec
from hydrahil.runtime.realtime import run_realtime


class ReceiveStamps(can.Listener):
    """Stamps each received frame when the node takes it, as a kernel's receive timestamp does
    (python-can's in-process bus gives a frame its sender's time)."""

    def __init__(self, logger: can.Listener) -> None:
        self.logger = logger

    def on_message_received(self, msg: can.Message) -> None:
        if msg.is_rx:
            msg.timestamp = time.time()
        self.logger.on_message_received(msg)


def test_analyze_of_a_controllers_log_gives_its_own_itse_when_the_plant_started_first(tmp_path, capsys):
    """The plant publishes 0.3 s before the controller starts, as two processes started one after
    the other do; analyze's ITSE of the controller's log is the controller's own within 1 %."""
    log = tmp_path / "ctrl.log"
    spec = RunSpec(duration_s=2.0)
    plant, controller = spec.plant_node(), spec.controller_node()
    channel = f"origin-{time.monotonic_ns()}"
    plant_bus, controller_bus = open_bus("virtual", channel), open_bus("virtual", channel)
    plant_thread = threading.Thread(target=run_realtime, args=(plant, plant_bus, 2.6))
    plant_thread.start()
    try:
        time.sleep(0.3)
        with can.Logger(str(log)) as logger:
            stats = run_realtime(controller, controller_bus, 2.0, logger=ReceiveStamps(logger))
    finally:
        plant_thread.join()
        plant_bus.shutdown()
        controller_bus.shutdown()
    own = controller_summary(controller, stats)["itse"]
    assert main(["analyze", str(log), "--reference", "step:0.1", "--json"]) == 0
    analysed = json.loads(capsys.readouterr().out)
    assert abs(analysed["itse"] / own - 1) < 0.01, (analysed["itse"], own)
    assert analysed["reference_origin"].startswith("sensor frame before the first non-zero command")


def test_analyze_says_when_most_frames_are_foreign_and_names_the_binding(tmp_path, capsys):
    log = tmp_path / "other.log"
    with can.Logger(str(log)) as logger:
        for k in range(20):
            logger.on_message_received(can.Message(timestamp=k * 1e-3, arbitration_id=0x18FF0111, data=bytes(8),
                                                   channel="vcan0"))
    assert main(["analyze", str(log)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].startswith("note: 20 of 20 frames are foreign to valve_cylinder.dbc"), lines
    assert "--binding FILE.toml" in lines[1]
    assert main(["analyze", str(log), "--json"]) == 0
    assert "--binding FILE.toml" in json.loads(capsys.readouterr().out)["foreign_hint"]
