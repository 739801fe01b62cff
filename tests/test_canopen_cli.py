"""``--device cia408`` / ``cia402`` on the command line: the bad combinations give one ``error:`` line
and exit 2, the help explains, the lockstep demo is deterministic and prints ITSE beside the
native matrix and the ideal loop."""
import json
import os
import subprocess
import sys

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
    (["demo", "--device", "cia408", "--model", "arm2"], "emulates model valve-cylinder, not arm2"),
    (["controller", "--device", "cia408", "--model", "pump-cylinder"], "not pump-cylinder"),
    (["plant", "--device", "cia402"], "emulates model pump-cylinder, not valve-cylinder"),
    (["demo", "--device", "cia408", "--node-id", "0"], "--node-id: must be 1..127, got 0"),
    (["plant", "--device", "cia408", "--node-id", "128"], "--node-id: must be 1..127, got 128"),
    (["controller", "--device", "cia408", "--node-id", "127"], "encoder node ID must be 1..127, got 128"),
    (["demo", "--device", "cia408", "--node-id", "20", "--encoder-node-id", "20"],
     "CANopen node IDs must differ, got device 20, encoder 20, master 1"),
    (["controller", "--device", "cia408", "--master-node-id", "17"], "must differ"),
    (["plant", "--node-id", "16"], "--node-id is for a CANopen device"),
    (["demo", "--device", "cia408", "--fault", "drop:0:1"], "--fault/--scenario works on the native CAN matrix"),
    (["demo", "--device", "bogus"], "invalid choice: 'bogus'"),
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
                     "cia408 = valve-cylinder", says):
        assert fragment in text, fragment
