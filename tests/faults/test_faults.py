"""Faults as written by users: text, scenario files, the CLI and hydrahil.testing; what they do to frames."""
import json
import math
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from nodes_harness import Wire
from test_cli_errors import assert_one_line_error

from hydrahil.errors import ConfigError
from hydrahil.faults import KINDS, load_scenario, make_fault, parse_fault
from hydrahil.faults.base import Effect
from hydrahil.faults.effects import make_effect
from hydrahil.faults.flood import FloodingNode
from hydrahil.faults.injector import FaultInjector
from hydrahil.faults.kinds import markdown_table
from hydrahil.faults.options import REQUIRED
from hydrahil.nodes.factory import build_controller_node, build_plant_node
from hydrahil.testing import PlantUnderTest

#: Hook of the node an effect of each family uses (a sensor dropout silences its frame).
STAGES = {"sensor": {"sensor", "frame"}, "frame": {"frame"}, "plant": {"plant"}, "flood": {"flood"}}


@pytest.mark.parametrize("name", sorted(KINDS))
def test_each_kind_is_one_entry_with_an_effect_of_its_family(name):
    kind = KINDS[name]
    assert kind.name == name and issubclass(kind.effect, Effect)
    assert kind.effect.stage in STAGES[kind.family], (name, kind.effect.stage)
    assert kind.reaction and kind.doc
    given = {o.name: "x" if o.type is str else (1.0 if o.high is None else o.high)
             for o in kind.options if o.default is REQUIRED}
    given.update({"high": 1.0} if name == "saturation" else {})  # needs one of its limits
    spec = make_fault(name, 0.0, 1.0, **given)
    assert type(make_effect(spec)) is kind.effect
    assert all(spec[o.name] == o.default for o in kind.options if o.name not in given)


def test_docs_table_of_kinds_is_the_registry():
    docs = (Path(__file__).resolve().parents[2] / "docs" / "safety.md").read_text()
    assert markdown_table() in docs, ("docs/safety.md: the table of fault kinds differs from hydrahil.faults.kinds; "
                                      "paste the output of hydrahil.faults.kinds.markdown_table()")


def test_text_form_round_trips_with_defaults_filled_in():
    spec = parse_fault("drop:1.5:0.05:sender=controller,rate=0.25")
    assert (spec.kind, spec.start_s, spec.duration_s) == ("drop", 1.5, 0.05)
    assert spec.options == {"sender": "controller", "message": None, "rate": 0.25, "seed": 0}
    assert parse_fault(spec.text) == spec
    assert parse_fault("load-step:0:inf:F0=100").duration_s == math.inf
    assert parse_fault("flood:0:1:id=0x10").options["id"] == 16


@pytest.mark.parametrize("text, fragment", [
    ("drop:1", "KIND:START:DURATION"),
    ("bogus:1:1", "unknown fault kind 'bogus'"),
    ("drop:-1:1", "start must be in [0"),
    ("drop:1:0", "duration must be > 0"),
    ("drop:1:nan", "duration must be a number"),
    ("drop:1:1:rate=2", "rate must be in (0, 1]"),
    ("drop:1:1:rat=1", "unknown option(s) 'rat'; drop takes: message, rate, seed, sender"),
    ("drop:1:1:rate", "not name=value"),
    ("drop:1:1:rate=1,rate=1", "given twice"),
    ("drop:1:1:sender=ecu", "sender must be one of plant, controller"),
    ("offset:0:1:signal=PistonPosition", "option value is required"),
    ("offset:0:1:signal=PistonPosition,value=inf", "value must be finite"),
    ("noise:0:1:signal=PressureA,sigma=0", "sigma must be in (0, inf)"),
    ("saturation:0:1:signal=PressureA", "needs low, high or both"),
    ("saturation:0:1:signal=PressureA,low=5,high=1", "low must be below high"),
    ("wrong-dlc:0:1:dlc=9", "dlc must be in [0, 8]"),
    ("wrong-dlc:0:1:dlc=2.5", "dlc: not an integer"),
    ("flood:0:1:id=0x800", "id must be in [0, 2047]"),
    ("leakage:0:1:Cl=1e-3", "Cl must be in (0, 1e-09]"),
    ("supply-drop:0:1:Ps=-5", "Ps must be in (0, 1e+08]"),
    ("load-step:0:1:F0=1e9", "F0 must be in [-1e+06, 1e+06]"),
])
def test_bad_fault_text_is_one_clear_config_error(text, fragment):
    with pytest.raises(ConfigError) as error:
        parse_fault(text)
    assert fragment in str(error.value) and "\n" not in str(error.value)


@pytest.mark.parametrize("text, fragment", [
    ("stuck:0:1:signal=ValveCommand", "not a sensor signal of valve-cylinder"),
    ("dropout:0:1:signal=Nope", "not a sensor signal"),
    ("drop:0:1:message=ValveCommandFrame", "sends no message 'ValveCommandFrame'"),
    ("wrong-dlc:0:1:message=PlantMotion,dlc=8", "nothing would change"),
    ("supply-drop:0:1:Ps=20e6", "no drop from the supply pressure"),
    ("non-finite:0:1:state=q", "has no state 'q'"),
])
def test_faults_that_cannot_act_on_the_plant_are_refused_before_the_run(text, fragment):
    with pytest.raises(ConfigError, match=fragment):
        make_effect(parse_fault(text)).bind(build_plant_node(record=False))


@pytest.mark.parametrize("text, node, fragment", [
    ("stuck:0:1:signal=PistonPosition", "controller", "acts on a plant node's sensor messages, not on a ControllerNode"),
    ("dropout:0:1:signal=PistonPosition", "flood", "acts on a plant node's sensor messages, not on a FloodingNode"),
    ("drop:0:1", "flood", "acts on the frames of a plant or controller node, not of a FloodingNode"),
])
def test_faults_given_to_a_node_they_cannot_act_on_are_refused(text, node, fragment):
    nodes = {"controller": lambda: build_controller_node(record=False), "flood": lambda: FloodingNode([], None)}
    with pytest.raises(ConfigError, match=fragment):
        make_effect(parse_fault(text)).bind(nodes[node]())


TOML_OK = '''
[[fault]]
kind = "noise"
start_s = 0.05
duration_s = 0.05
signal = "PressureA"
sigma = 2.0

[[fault]]
kind = "drop"
start_s = 0.15
duration_s = 0.02
sender = "controller"

[[fault]]
kind = "load-step"
start_s = 0.2
F0 = 500
'''


def test_scenario_files_in_toml_and_json_give_the_same_faults(tmp_path):
    toml = tmp_path / "run.toml"
    toml.write_text(TOML_OK)
    faults = load_scenario(toml)
    document = {"fault": [{"kind": s.kind, "start_s": s.start_s, "duration_s": s.duration_s,
                           **{k: v for k, v in s.options.items() if v is not None}} for s in faults]}
    document["fault"][2]["duration_s"] = "inf"
    (tmp_path / "run.json").write_text(json.dumps(document))
    assert load_scenario(tmp_path / "run.json") == faults
    assert [f.kind for f in faults] == ["noise", "drop", "load-step"] and faults[2].duration_s == math.inf


SCENARIO_ERRORS = {
    "syntax.toml": ("[[fault]\nkind = 'drop'", "syntax.toml: "),
    "unknown_key.toml": ("[[fault]]\nkind = 'drop'\nstart_s = 1\nrat = 0.5", "fault 1 (drop): unknown option(s) 'rat'"),
    "negative.toml": ("[[fault]]\nkind = 'drop'\nstart_s = -1\nduration_s = 1", "start must be in [0"),
    "range.json": ('{"fault": [{"kind": "drop", "start_s": 0, "rate": 7}]}', "rate must be in (0, 1]"),
    "kind.json": ('{"fault": [{"kind": "explode", "start_s": 0}]}', "unknown fault kind 'explode'"),
    "type.json": ('{"fault": [{"kind": "drop", "start_s": true}]}', "start must be a number of seconds"),
    "missing.json": ('{"fault": [{"kind": "drop"}]}', "fault 1: start_s required"),
    "top.json": ('[1, 2]', "expected a table with a 'fault' list"),
    "extra.toml": ("seed = 3\n[[fault]]\nkind = 'drop'\nstart_s = 1", "unknown top-level key(s) 'seed'"),
    "entry.json": ('{"fault": [3]}', "fault 1: expected a table, got int"),
    "suffix.yaml": ("fault: []", "scenario files are .toml or .json"),
    "binary.toml": (b"\xff\xfe\x00[[fault]]", "not UTF-8 text"),
    "deep.json": ("[" * 100_000 + "]" * 100_000, "deep.json: "),
}


@pytest.mark.parametrize("name", SCENARIO_ERRORS)
def test_bad_scenario_files_are_one_clear_config_error(tmp_path, name):
    content, fragment = SCENARIO_ERRORS[name]
    path = tmp_path / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(ConfigError) as error:
        load_scenario(path)
    assert fragment in str(error.value) and "\n" not in str(error.value)


def _plant_behind(*faults):
    """A plant node with ``faults`` attached, started on a wire at t = 0 (no controller)."""
    plant = build_plant_node(record=False)
    plant.stages.append(FaultInjector(plant, [make_effect(parse_fault(f)) for f in faults]))
    wire = Wire()
    plant.start(0.0, wire.send)
    return plant, wire


def _published(plant, wire, ticks, signal):
    """Readings of ``signal`` on the wire and the plant's true values, per tick."""
    codec = plant.codec.message_for_signal(signal)
    bus, true = [], []
    for k in range(1, ticks + 1):
        plant.on_tick(k * 1e-3)
        frames = [m for m in wire.frames if m.arbitration_id == codec.frame_id]
        wire.frames.clear()
        bus.append(codec.decode(frames[-1].data)[signal] if frames else None)
        true.append(plant.plant.sensors()[signal])
    return bus, true


def test_sensor_faults_change_the_published_readings_only_in_their_window():
    plant, wire = _plant_behind("offset:0.005:0.005:signal=PressureA,value=12.5",
                                "drift:0.005:0.005:signal=PressureB,rate=1000",
                                "saturation:0.005:0.005:signal=SpoolPosition,low=5")
    a, a_true = _published(plant, wire, 15, "PressureA")
    assert [round(x - y, 2) for x, y in zip(a, a_true, strict=False)] == [0.0] * 4 + [12.5] * 5 + [0.0] * 6
    plant, wire = _plant_behind("drift:0.005:0.005:signal=PressureB,rate=1000")
    b, b_true = _published(plant, wire, 12, "PressureB")
    assert [round(x - y, 1) for x, y in zip(b, b_true, strict=False)][3:10] == [0.0, 0.0, 1.0, 2.0, 3.0, 4.0, 0.0]
    plant, wire = _plant_behind("saturation:0.005:0.005:signal=SpoolPosition,low=5")
    spool, _ = _published(plant, wire, 12, "SpoolPosition")
    assert spool[4:9] == [5.0] * 5 and spool[9] == 0.0


def test_noise_is_seeded_and_stuck_holds_the_reading_at_the_start():
    runs = [_published(*_plant_behind("noise:0:inf:signal=PressureA,sigma=1,seed=7"), 200, "PressureA")
            for _ in range(2)]
    assert runs[0] == runs[1]
    errors = [x - y for x, y in zip(*runs[0], strict=False)]
    assert 0.8 < (sum(e * e for e in errors) / len(errors)) ** 0.5 < 1.2
    plant, wire = _plant_behind("stuck:0.002:inf:signal=PistonPosition,value=0.25")
    stuck, _ = _published(plant, wire, 6, "PistonPosition")
    assert stuck == [0.0] + [0.25] * 5


def test_dropout_withholds_only_the_message_carrying_the_signal():
    plant, wire = _plant_behind("dropout:0.002:0.003:signal=PressureB")
    sent = []
    for k in range(1, 7):
        plant.on_tick(k * 1e-3)
        sent.append(sorted(m.arbitration_id for m in wire.frames if m.arbitration_id in (256, 257)))
        wire.frames.clear()
    assert sent == [[256, 257], [256], [256], [256], [256, 257], [256, 257]]


def test_stuck_spool_ignores_commands_then_takes_the_last_one():
    plant = build_plant_node(record=False)
    effect = make_effect(parse_fault("stuck-spool:0:1"))
    plant.plant.apply_command({"ValveCommand": 20.0})
    effect.activate(plant, 0.0)
    plant.plant.apply_command({"ValveCommand": 50.0})
    plant.plant.fail_safe()
    assert plant.plant.xv_cmd == pytest.approx(0.2e-3)
    effect.deactivate(plant, 1.0)
    assert plant.plant.xv_cmd == 0.0  # the fail-safe asked for during the fault


def test_parameter_faults_put_the_value_back_and_keep_other_changes():
    plant = build_plant_node(record=False)
    effect = make_effect(parse_fault("leakage:0:1:Cl=2e-12"))
    effect.activate(plant, 0.0)
    plant.plant.params = plant.plant.params.with_overrides(F0=50.0)  # e.g. PlantUnderTest.at
    assert plant.plant.params.Cl == 2e-12
    effect.deactivate(plant, 1.0)
    assert plant.plant.params.Cl == 0.0 and plant.plant.params.F0 == 50.0


def hydrahil(*args):
    return subprocess.Popen([sys.executable, "-m", "hydrahil", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def test_bad_faults_and_scenarios_on_the_command_line_are_one_error_line(tmp_path):
    (tmp_path / "bad.toml").write_text("[[fault]]\nkind = 'drop'\nstart_s = 0\nduration_s = -2\n")
    cases = {
        ("demo", "--clock", "virtual", "--fault", "drop:1:1:rate=2"): "rate must be in (0, 1]",
        ("demo", "--clock", "virtual", "--fault", "stuck:0:1:signal=Nope"): "not a sensor signal",
        ("demo", "--clock", "virtual", "--fault", "supply-drop:0:1:Ps=30e6"): "no drop from the supply",
        ("demo", "--clock", "virtual", "--scenario", str(tmp_path / "bad.toml")): "duration must be > 0",
        ("demo", "--clock", "virtual", "--scenario", str(tmp_path / "none.toml")): "scenario file not found",
        ("plant", "-i", "virtual", "--fault", "drop:0:1:sender=controller"): "hits the controller",
        ("plant", "-i", "virtual", "--param", "Cl=-1e-12"): "parameter Cl must be >= 0",
    }
    running = {args: hydrahil(*args, "--duration", "0.1", "--plot", "none") if args[0] == "demo"
               else hydrahil(*args, "--duration", "0.1") for args in cases}
    for args, process in running.items():
        stdout, stderr = process.communicate(timeout=60)
        assert_one_line_error(subprocess.CompletedProcess(args, process.returncode, stdout, stderr), cases[args])


def test_demo_reports_each_fault_and_its_reaction(tmp_path):
    (tmp_path / "run.toml").write_text(TOML_OK)
    process = hydrahil("demo", "--clock", "virtual", "--duration", "0.3", "--plot", "none", "--json",
                       "--scenario", str(tmp_path / "run.toml"), "--fault", "bus-off:0.25:0.01")
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == 0, stderr
    summary = json.loads(stdout)
    assert summary["faults_opened"] == 4 and summary["reactions_failed"] == 0
    assert summary["frames"]["balanced"] and summary["frames"]["withheld"] > 0
    assert "drop:0.15:0.02:sender=controller: fail-safe ok after 3 cycles" in summary["reactions"]


def _controller_in_thread(channel, duration):
    from hydrahil.bus.transport import open_bus
    from hydrahil.runtime.realtime import run_realtime

    node, bus = build_controller_node(reference="step:0.05"), open_bus("virtual", channel)

    def target():
        try:
            run_realtime(node, bus, duration, spin_s=0.0)
        finally:
            bus.shutdown()

    thread = threading.Thread(target=target, name="ecu-under-test")
    thread.start()
    return node, thread


def test_plant_under_test_schedules_faults_and_checks_the_reactions():
    with PlantUnderTest(channel="hil-faults-1") as hil:
        hil.fault("bad-crc", start_s=0.4, duration_s=0.1)
        hil.fault("load-step", start_s=0.6, duration_s=0.2, F0=300.0)
        ecu, thread = _controller_in_thread("hil-faults-1", 1.0)
        trace = hil.run(1.0)
        thread.join()
    trace.assert_reactions()
    assert {r["reaction"] for r in trace.reactions} >= {"applied", "recovers"}
    assert ecu.inbox.rejected["crc"] > 50 and ecu.stale_entries >= 1  # the ECU saw it and reacted


def test_plant_under_test_refuses_faults_it_cannot_inject(hil_plant):
    with pytest.raises(ConfigError, match="not ours to fault"):
        hil_plant.fault("drop", 0.1, 0.1, sender="controller")
    with pytest.raises(ConfigError, match="not a sensor signal"):
        hil_plant.fault("noise", 0.1, 0.1, signal="Torque", sigma=1.0)
