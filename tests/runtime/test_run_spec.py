"""The run specification: one description of a run for the CLI and ``hydrahil.testing``."""
import ast
from pathlib import Path

import pytest

from hydrahil.bus.link import TX_QUEUE_DEPTH
from hydrahil.cli import build_parser
from hydrahil.commands.common import run_spec
from hydrahil.errors import ConfigError
from hydrahil.faults import parse_fault
from hydrahil.run_spec import RANGES, HostSpec, LinkSpec, RunSpec
from hydrahil.runtime.realtime import SPIN_S
from hydrahil.testing import PlantUnderTest

PACKAGE = Path(__file__).resolve().parents[2] / "hydrahil"


def spec_of(*argv) -> RunSpec:
    return run_spec(build_parser().parse_args(list(argv)))


def test_the_cli_describes_a_run_as_the_api_does():
    cli = spec_of("demo", "--clock", "virtual", "--duration", "0.5", "--cycle-ms", "2", "--seed", "7",
                  "--latency-us", "30", "--drop", "0.01", "--fault", "flood:0.1:0.05", "--param", "m=20")
    assert cli == RunSpec(duration_s=0.5, cycle_s=2e-3, clock="virtual", params={"m": 20.0},
                          faults=(parse_fault("flood:0.1:0.05"),),
                          link=LinkSpec(seed=7, latency_s=30 * 1e-6, drop=0.01))
    assert cli.link.build().tx_queue_depth == TX_QUEUE_DEPTH


def test_the_plant_and_controller_commands_spin_by_the_one_constant():
    assert spec_of("plant", "-i", "virtual").spin_s == SPIN_S
    assert spec_of("controller", "-i", "virtual").spin_s == SPIN_S
    assert spec_of("plant", "-i", "virtual", "--spin-us", "50").spin_s == pytest.approx(50e-6)


def test_plant_under_test_is_checked_as_the_plant_command_is():
    with pytest.raises(ConfigError, match="x0"):
        PlantUnderTest(x0=0.7)  # beyond the 0.5 m stroke
    with pytest.raises(ConfigError, match="timeout_cycles"):
        PlantUnderTest(timeout_cycles=0)
    with PlantUnderTest(channel="run-spec-test", x0=0.2) as hil:
        assert hil.node.plant.state[0] == pytest.approx(0.2)
        assert hil.spec.bus.interface == "virtual" and hil.spec.bus.channel == "run-spec-test"


def test_one_link_definition_for_every_run():
    assert LinkSpec().tx_queue_depth == TX_QUEUE_DEPTH
    assert LinkSpec(bitrate=None).build().tx_queue_depth == TX_QUEUE_DEPTH


def test_nothing_below_the_commands_sees_the_parsed_command_line():
    below = [path for path in PACKAGE.rglob("*.py")
             if "commands" not in path.relative_to(PACKAGE).parts and path.name != "cli.py"]
    assert below
    for path in below:
        imported = {alias.name for node in ast.walk(ast.parse(path.read_text()))
                    if isinstance(node, (ast.Import, ast.ImportFrom))
                    for alias in node.names} | {node.module for node in ast.walk(ast.parse(path.read_text()))
                                                if isinstance(node, ast.ImportFrom)}
        assert "argparse" not in imported and "hydrahil.commands" not in imported, path
        assert not any(name and name.startswith("hydrahil.commands") for name in imported), path


@pytest.mark.parametrize("make, shown", [
    (lambda: HostSpec(rt_priority=128), "got 128"),
    (lambda: RunSpec(timeout_cycles=0), "got 0"),
    (lambda: RunSpec(duration_s=-1.5), "got -1.5"),
    (lambda: RANGES["heartbeat_s"].check("heartbeat", 0.0005, 1e-3, "ms"), "got 0.5"),
])
def test_a_value_out_of_range_is_shown_as_given(make, shown):
    with pytest.raises(ConfigError) as caught:
        make()
    assert str(caught.value).endswith(shown)


def test_the_command_line_defaults_are_read_from_the_spec(monkeypatch):
    """Every default is written once, in RunSpec or LinkSpec: change one there and the flag follows."""
    import dataclasses

    changed = {(RunSpec, "stale_cycles"): 5, (RunSpec, "heartbeat_s"): 0.08, (RunSpec, "echo_count"): 77,
               (RunSpec, "timeout_cycles"): 6, (RunSpec, "master_node_id"): 9, (RunSpec, "trigger"): "cycle",
               (RunSpec, "duration_s"): 4.0, (RunSpec, "clock"): "virtual",
               (LinkSpec, "bitrate"): 250_000, (LinkSpec, "seed"): 4, (LinkSpec, "latency_s"): 2e-5,
               (LinkSpec, "jitter_s"): 3e-5, (LinkSpec, "drop"): 0.25, (LinkSpec, "corrupt"): 0.125}
    for (cls, name), value in changed.items():
        monkeypatch.setattr({f.name: f for f in dataclasses.fields(cls)}[name], "default", value)
    demo = build_parser().parse_args(["demo"])
    assert (demo.duration, demo.clock) == (4.0, "virtual")
    assert (demo.stale_cycles, demo.heartbeat_ms, demo.echo_count, demo.master_node_id, demo.trigger) == \
        (5, 80, 77, 9, "cycle")
    assert (demo.link_bitrate, demo.seed, demo.latency_us, demo.jitter_us, demo.drop, demo.corrupt) == \
        (250_000, 4, pytest.approx(20.0), pytest.approx(30.0), 0.25, 0.125)
    sweep = build_parser().parse_args(["sweep"])
    assert (sweep.bitrates, sweep.drop, sweep.corrupt) == ((250_000,), 0.25, 0.125)
    assert build_parser().parse_args(["plant", "-i", "virtual"]).timeout_cycles == 6
    assert build_parser().parse_args(["matrix", "check"]).bitrate == 250_000
