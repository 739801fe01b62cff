"""``--device cia408`` / ``cia402`` on the command line: the bad combinations give one ``error:`` line
and exit 2, the help explains, the lockstep demo is deterministic and prints ITSE beside the
native matrix and the ideal loop."""
import json
import os
import subprocess
import sys
import time

import pytest

from hydrahil.cli import build_parser
from hydrahil.commands.common import run_spec
from hydrahil.errors import ConfigError
from hydrahil.run_spec import RunSpec


def hydrahil(*args, timeout=120):
    env = {**os.environ, "COLUMNS": "400"}  # help lines unbroken
    return subprocess.run([sys.executable, "-m", "hydrahil", *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


def assert_one_line_error(result, fragment, code=2):
    assert result.returncode == code, (result.returncode, result.stderr)
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), result.stderr
    assert fragment in lines[0], lines[0]


@pytest.mark.parametrize("argv, fragment", [
    (["demo", "--device", "cia408", "--model", "arm2"], "emulates model valve-cylinder or eha, not arm2"),
    (["controller", "--device", "cia408", "--model", "pump-cylinder"], "not pump-cylinder"),
    (["plant", "--device", "cia402", "--model", "valve-cylinder"], "emulates model pump-cylinder, not valve-cylinder"),
    (["demo", "--device", "cia402", "--model", "eha"], "emulates model pump-cylinder, not eha"),
    (["demo", "--device", "cia408", "--node-id", "0"], "--node-id: must be 1..127, got 0"),
    (["plant", "--device", "cia408", "--node-id", "128"], "--node-id: must be 1..127, got 128"),
    (["controller", "--device", "cia408", "--node-id", "127"], "encoder node ID must be 1..127, got 128"),
    (["demo", "--device", "cia408", "--node-id", "20", "--encoder-node-id", "20"],
     "CANopen node IDs must differ, got device 20, encoder 20, master 1"),
    (["controller", "--device", "cia408", "--master-node-id", "17"], "must differ"),
    (["plant", "--node-id", "16"], "--node-id is for a CANopen device"),
    (["demo", "--device", "cia408", "--fault", "drop:0:1"], "--fault/--scenario works on the native CAN matrix"),
    (["demo", "--device", "bogus"], "invalid choice: 'bogus'"),
    (["controller", "--device", "cia408", "--trigger", "cycle"], "--trigger works on the native CAN matrix only"),
    (["plant", "--device", "cia408", "--timeout-cycles", "9"], "--timeout-cycles works on the native CAN matrix"),
    (["demo", "--device", "cia408", "--heartbeat-ms", "0"], "--heartbeat-ms: must be 1..65535 ms, got 0"),
])
def test_bad_device_combinations_are_refused_in_one_line(argv, fragment):
    assert_one_line_error(hydrahil(*argv, "--duration", "0.1"), fragment)


def test_the_same_checks_guard_the_api():
    with pytest.raises(ConfigError, match="must differ"):
        RunSpec(device="cia408", node_id=5, encoder_node_id=1)
    with pytest.raises(ConfigError, match="device must be one of native, cia408, cia402"):
        RunSpec(device="cia409")
    spec = run_spec(build_parser().parse_args(["controller", "--device", "cia408", "--node-id", "40"]))
    assert spec == RunSpec(device="cia408", node_id=40, duration_s=None)
    assert spec.canopen_node_ids() == {"device": 40, "encoder": 41, "master": 1}


@pytest.mark.parametrize("command", ["plant", "controller", "demo"])
def test_the_device_implies_its_model(command):
    def model(*argv):
        return run_spec(build_parser().parse_args([command, *argv])).model
    assert model("--device", "cia402") == "pump-cylinder"
    assert model("--device", "cia408") == model() == "valve-cylinder"
    assert model("--device", "cia408", "--model", "eha") == "eha"
    assert RunSpec(device="cia402") == RunSpec(device="cia402", model="pump-cylinder")


@pytest.mark.parametrize("command, says", [
    ("plant", "a CiA 408 proportional valve at --node-id and a CiA 406 position encoder"),
    ("controller", "it is a CANopen master instead"),
    ("demo", "its ITSE is printed beside that of the native matrix and of the ideal sampled-data loop"),
])
def test_help_explains_the_device_options(command, says):
    result = hydrahil(command, "--help")
    assert result.returncode == 0
    text = " ".join(result.stdout.split())
    for fragment in ("--device {native,cia408,cia402}", "--node-id N", "--encoder-node-id N",
                     "cia408 = valve-cylinder or eha, cia402 = pump-cylinder", says):
        assert fragment in text, fragment


def demo_json(*extra):
    result = hydrahil("demo", "--device", "cia408", "--json", "--plot", "none", *extra)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def test_the_lockstep_demo_is_deterministic_and_prices_canopen():
    first, second = (demo_json("--clock", "virtual", "--duration", "1") for _ in range(2))
    for summary in (first, second):
        summary.pop("lockstep_realtime_factor")
    assert first == second
    assert first["state"] == "running" and first["fault_reactions"] == 0
    assert first["itse_canopen"] == first["itse"]
    assert first["itse_canopen_to_native"] == pytest.approx(first["itse_canopen"] / first["itse_native_matrix"])
    assert first["itse_canopen_to_ideal"] == pytest.approx(first["itse_canopen"] / first["itse_ideal"])
    assert 0.9 < first["itse_canopen_to_native"] < 1.1
    assert first["pdo_layout"] == ["valve RPDO1 0x210 type 255: 0x6040:00, 0x6300:00",
                                   "valve TPDO1 0x190 type 1: 0x6041:00, 0x6301:00, 0x2101:00, 0x2102:00",
                                   "encoder TPDO1 0x191 type 1: 0x6004:00, 0x6030:01"]
    assert first["devices"]["valve"]["device_state"] == "ACTIVE"


def test_the_lockstep_demo_takes_other_node_ids():
    summary = demo_json("--clock", "virtual", "--duration", "0.2", "--node-id", "40", "--encoder-node-id", "9",
                        "--master-node-id", "100")
    assert summary["nodes"] == {"valve": 40, "encoder": 9} and summary["master_node_id"] == 100
    assert summary["state"] == "running"
    assert "encoder TPDO1 0x189 type 1: 0x6004:00, 0x6030:01" in summary["pdo_layout"]


def test_the_wall_clock_demo_configures_and_enables_the_valve():
    summary = demo_json("--duration", "0.5")
    assert summary["enabled_at_s"] is not None and summary["law_steps"] > 0   # no timing judged here
    assert summary["devices"]["valve"]["sdo_aborts"] == 0


def test_the_pump_cylinder_runs_over_cia402():
    summary = demo_json("--clock", "virtual", "--duration", "0.5")  # the valve for comparison of the keys
    pump = json.loads(hydrahil("demo", "--device", "cia402", "--clock", "virtual",   # the device implies the model
                               "--duration", "0.5", "--json", "--plot", "none").stdout)
    assert pump["state"] == "running" and pump["nodes"] == {"drive": 32, "encoder": 33}
    assert pump["itse_ideal"] is None and 0.9 < pump["itse_canopen_to_native"] < 1.1  # no ideal loop of the pump
    assert set(summary) == set(pump)


def test_the_plant_writes_the_shipped_eds_files(tmp_path):
    from hydrahil.devices.eds import eds_path
    result = hydrahil("plant", "--device", "cia408", "--node-id", "20", "--write-eds", str(tmp_path / "eds"))
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == [f"{tmp_path / 'eds' / 'cia408_valve.eds'}  (node ID 20)",
                                          f"{tmp_path / 'eds' / 'cia406_encoder.eds'}  (node ID 21)"]
    for name in ("cia408_valve", "cia406_encoder"):
        assert (tmp_path / "eds" / f"{name}.eds").read_bytes() == eds_path(name).read_bytes()
    assert_one_line_error(hydrahil("plant", "--write-eds", str(tmp_path)), "--write-eds writes the EDS files")
    (tmp_path / "file").write_text("")
    assert_one_line_error(hydrahil("plant", "--device", "cia408", "--write-eds", str(tmp_path / "file")),
                          "cannot write the EDS files to")


def test_the_controller_command_masters_the_devices_on_a_bus(capsys):
    import threading

    from hydrahil.cli import main
    from hydrahil.runtime.inprocess import run_nodes

    devices, stop = RunSpec(device="cia408", record=False).canopen_devices(), threading.Event()
    channel = f"canopen-controller-{os.getpid()}"
    thread = threading.Thread(target=run_nodes, args=(devices, None), kwargs={"channel": channel, "stop": stop})
    thread.start()
    try:
        code = main(["controller", "--device", "cia408", "-i", "virtual", "-c", channel, "--duration", "0.5",
                     "--json"])
        # the master's last control word (disable) is on the bus when it returns; the valve's
        # thread takes it at its next tick, so give it that tick before the devices stop
        deadline = time.monotonic() + 2.0
        while devices["valve"].summary()["device_state"] == "ACTIVE" and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        stop.set()
        thread.join()
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["enabled_at_s"] is not None and summary["law_steps"] > 0   # no timing judged here
    assert devices["valve"].summary()["sdo_aborts"] == 0 and devices["valve"].summary()["nmt_state"] == "OPERATIONAL"
    assert devices["valve"].summary()["device_state"] == "INIT"              # disabled when the master stopped
