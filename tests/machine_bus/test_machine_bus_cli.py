"""``hydrahil plant --machine PRESET``: the emulated machine alone on a python-can bus, its summary on exit."""
import json
import os

import can

from hydrahil.bus.j1939 import J1939Id
from hydrahil.cli import main


def test_plant_machine_puts_every_device_on_the_bus_with_its_fault_in_dm1(capsys):
    channel = f"hydrahil-plant-machine-{os.getpid()}"
    with can.Bus(interface="virtual", channel=channel) as listener:
        code = main(["plant", "--machine", "excavator", "-i", "virtual", "-c", channel, "--duration", "1.5",
                     "--fault", "stuck-spool:boom", "--fault", "pump-at-limit", "--json", "--quiet"])
        frames = []
        while (msg := listener.recv(0)) is not None:
            frames.append(msg)
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["preset"] == "excavator" and summary["faults"] == ["stuck-spool:boom", "pump-at-limit"]
    devices = summary["devices"]
    assert len(devices) == 10 and all(d["claim"] == "claimed" for d in devices.values())
    assert devices["valve-0"]["active_dtcs"] == [[520193, 7]] and devices["pump"]["active_dtcs"] == [[520464, 18]]
    assert summary["timing"]["ticks"] > 1000
    heard = {(i.pgn, i.source) for i in (J1939Id.parse(f.arbitration_id) for f in frames)}
    expected = {(0xFF50 + n, 0x80 + n) for n in range(4)} | {(0xFE10 + n, 0x70 + n) for n in range(4)}
    assert expected | {(0xFF60, 0x60), (0xFF62, 0x61), (65226, 0x70)} <= heard


def test_plant_machine_refuses_a_bad_fault_in_one_line(capsys):
    assert main(["plant", "--machine", "excavator", "-i", "virtual", "-c", "unused", "--duration", "1",
                 "--fault", "stuck-spool:dipper"]) != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "dipper" in err[0]
