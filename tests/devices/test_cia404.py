"""The CiA 404 pressure transducer: its EDS, its quantised and scaled process value, its TPDO by
event timer on its own clock, its [[device]] kind in a topology, and the closed loop whose
port pressures come from two of them, given their node IDs by LSS."""
from __future__ import annotations

import itertools
import logging
import math
import struct
import tomllib
from pathlib import Path

import canopen
import pytest
from canopen import objectdictionary as odt
from test_canopen_slave import run_scripted

from hydrahil.devices.canopen_master import CanopenMaster, MasterState, RoutedNetwork
from hydrahil.devices.cia404 import NEGATIVE_OVERLOAD, NOT_VALID, POSITIVE_OVERLOAD, TransducerNode, build_transducers
from hydrahil.devices.config_exchange import DirectExchange
from hydrahil.devices.eds import eds_path
from hydrahil.devices.slave.lss import UNCONFIGURED
from hydrahil.devices.transducer_pressures import TransducerPressures
from hydrahil.errors import ConfigError
from hydrahil.lockstep_run import run_canopen
from hydrahil.matrix.topology import parse_topology
from hydrahil.metrics.report import plant_itse, tracking_summary
from hydrahil.run_spec import LinkSpec, RunSpec
from hydrahil.runtime.lockstep import drive_nodes

NODE = 20
SPEC = RunSpec(clock="virtual", duration_s=1.5, reference="step:0.1", link=LinkSpec(1_000_000), device="cia408")
TOPOLOGY = """
[[device]]
name = "valve"
role = "valve"

[[device]]
name = "pressure-a"
kind = "cia404"
port = "A"
cycle_s = 0.001
drift_ppm = 80.0

[[device]]
name = "pressure-b"
kind = "cia404"
port = "B"
cycle_s = 0.001
drift_ppm = -120.0
phase_s = 0.0004
"""


class Port:
    """A settable pressure [bar] on port A; ``None`` samples while ``silent``."""

    def __init__(self, bar=123.456):
        self.bar, self.silent = bar, False

    def __call__(self, now):
        return None if self.silent else {"PressureA": self.bar, "PressureB": 1.0}


def started(transducer):
    transducer.start(0.0, lambda msg: None)
    transducer.on_tick(transducer.period_s)
    return transducer


def test_shipped_eds_imports_cleanly_with_the_profile_objects(caplog):
    with caplog.at_level(logging.DEBUG, logger="canopen"):
        od = canopen.import_od(str(eds_path("cia404_pressure")), NODE)
    assert [r for r in caplog.records if r.levelno >= logging.WARNING] == []
    assert od[0x1000].default & 0xFFFF == 404 and od.device_information.product_number == 0x404
    assert od[0x1800][1].default == 0x180 + NODE and od[0x1800][2].default == 254
    assert [od[0x1A00][k].default for k in range(3)] == [2, 0x91300120, 0x61500108]
    pv, unit, digits = od[0x9130][1], od[0x6131][1], od[0x6132][1]
    assert (pv.data_type, pv.access_type, pv.pdo_mappable) == (odt.INTEGER32, "ro", True)
    assert (unit.data_type, unit.default, digits.default) == (odt.UNSIGNED32, 0x004E0000, 2)
    assert [od[index][1].data_type for index in (0x9100, 0x9120, 0x9121, 0x9122, 0x9123, 0x9148, 0x9149)] == \
        [odt.INTEGER32] * 7
    assert od.device_information.allowed_baudrates == {125_000, 250_000, 500_000, 1_000_000}


def test_process_value_is_the_port_pressure_at_the_profile_resolution():
    transducer = started(TransducerNode(Port(123.456), "A", NODE, serial=7))
    assert transducer.value(0x9130, 1) == 12346 and transducer.value(0x9100, 1) == 12346   # 0.01 bar
    assert transducer.value(0x6150, 1) == 0 and transducer.integer(0x1018, 4) == 7
    transducer.set_value(0x6132, 1, 1)                                                    # 0.1 bar
    transducer.on_tick(2 * transducer.period_s)
    assert transducer.value(0x9130, 1) == 1235


def test_input_scaling_span_and_status():
    port = Port(100.0)
    transducer = started(TransducerNode(port, "A", NODE, serial=1))
    for index, value in ((0x9120, 0), (0x9121, 50), (0x9122, 40000), (0x9123, 40050)):   # +0.5 bar offset
        transducer.set_value(index, 1, value)
    transducer.on_tick(0.002)
    assert transducer.value(0x9130, 1) == 10050 and transducer.value(0x9100, 1) == 10000
    port.bar = 450.0                                                                      # span ends at 400 bar
    transducer.on_tick(0.003)
    assert transducer.value(0x9130, 1) == 40000 and transducer.value(0x6150, 1) == POSITIVE_OVERLOAD
    port.bar = -3.0
    transducer.on_tick(0.004)
    assert transducer.value(0x9130, 1) == 0 and transducer.value(0x6150, 1) == NEGATIVE_OVERLOAD
    port.bar = math.nan
    transducer.on_tick(0.005)
    assert transducer.value(0x9130, 1) == 0 and transducer.value(0x6150, 1) & NOT_VALID
    assert transducer.summary()["invalid_samples"] == 1 and transducer.summary()["overloads"] == 2


def test_tpdo_goes_out_by_its_event_timer_on_its_own_clock():
    drift_ppm = 200.0
    transducer = TransducerNode(Port(), "A", NODE, serial=1, cycle_s=0.002, drift_ppm=drift_ppm)
    assert transducer.period_s == pytest.approx(0.002 * (1 + drift_ppm * 1e-6))
    assert transducer.integer(0x1800, 5) == 2                                 # event timer [ms]: the cycle
    _, _, sent = run_scripted([(0.010, 0x000, bytes([0x01, NODE]))], 0.05, transducer)
    times = [t for t, i, _ in sent if i == 0x180 + NODE]
    assert len(times) == 19 and times[0] == pytest.approx(6 * transducer.period_s)   # every tick once OPERATIONAL
    assert {round(b - a, 9) for a, b in itertools.pairwise(times)} == {round(transducer.period_s, 9)}
    assert {d for t, i, d in sent if i == 0x180 + NODE} == {struct.pack("<lB", 12346, 0)}


def test_a_topology_declares_transducers_by_kind_port_node_id_and_cycle():
    content = tomllib.loads(TOPOLOGY)
    topology = parse_topology("t.toml", None, content["device"])
    a, b = (d for d in topology.devices if d.kind == "cia404")
    assert (a.role, a.port, a.node_id, a.cycle_s, a.drift_ppm) == ("transducer", "A", UNCONFIGURED, 0.001, 80.0)
    assert (b.port, b.phase_s) == ("B", 0.0004)
    nodes = build_transducers(topology.devices, Port(), first_serial=0x500)
    assert [(n.name, n.signal, n.node_id, n.integer(0x1018, 4)) for n in nodes.values()] == \
        [("pressure-a", "PressureA", UNCONFIGURED, 0x500), ("pressure-b", "PressureB", UNCONFIGURED, 0x501)]
    assert nodes["pressure-b"].period_s == pytest.approx(0.001 * (1 - 120e-6))


@pytest.mark.parametrize("change, message", [
    ({"port": "C"}, "port must be one of A, B"),
    ({"node_id": 0}, r"node_id must be 1..127 or 0xFF"),
    ({"node_id": True}, "node_id must be"),
    ({"messages": ["X"]}, "a cia404 device takes"),
    ({"kind": "cia999"}, "kind must be one of dbc, cia404"),
    ({"cycle_s": 0.0}, "cycle_s must be a number"),
])
def test_a_bad_transducer_device_is_one_config_error(change, message):
    devices = tomllib.loads(TOPOLOGY)["device"]
    devices[1].update(change)
    with pytest.raises(ConfigError, match=message):
        parse_topology("t.toml", None, devices)


def test_two_transducers_on_one_node_id_are_refused():
    devices = tomllib.loads(TOPOLOGY)["device"]
    devices[1]["node_id"] = devices[2]["node_id"] = 9
    with pytest.raises(ConfigError, match=r"cia404 devices need their own node IDs, got \[9, 9\]"):
        parse_topology("t.toml", None, devices)
    devices[1]["node_id"] = devices[2]["node_id"] = 0xFF       # both by LSS: fine
    assert len(parse_topology("t.toml", None, devices).devices) == 3


# --- the closed loop: 408 valve, 406 encoder, two 404 transducers, hydrahil's master ------------
TRANSDUCER_IDS = {"pressure-a": 21, "pressure-b": 22}


def commission_by_lss(exchange, transducers):
    """canopen's LSS master gives the unconfigured transducers node IDs by fast scan and stores them."""
    network = RoutedNetwork()
    network.route = exchange.open(network)
    network.lss.RESPONSE_TIMEOUT = 0.02       # every answer arrives within the request (lockstep exchange)
    by_serial = {t.integer(0x1018, 4): name for name, t in transducers.items()}
    found = []
    while True:
        ok, address = network.lss.fast_scan()
        if not ok:
            return found
        name = by_serial[address[3]]
        found.append(name)
        network.lss.configure_node_id(TRANSDUCER_IDS[name])
        network.lss.store_configuration()
        network.lss.send_switch_state_global(0)


def transducer_loop(spec=SPEC, silent=False):
    """The loop of ``spec`` with its port pressures from two transducers set up by LSS; the
    LSS order, the transducers, the device the law drives, the master."""
    exchange = DirectExchange()
    devices = spec.canopen_devices()
    device = next(iter(devices.values()))       # the valve or the drive: it integrates the plant
    topology = parse_topology("t.toml", None, tomllib.loads(TOPOLOGY)["device"])
    transducers = build_transducers(topology.devices, device.sample, first_serial=0x1234_0002)
    taps = exchange.attach({**devices, **transducers})
    for name in transducers:
        taps[name].start(0.0, lambda msg: None)
    found = commission_by_lss(exchange, transducers)
    if silent:
        for transducer in transducers.values():
            transducer.stages.append(Silent())
    shipped = spec.canopen_master()
    profile = TransducerPressures(shipped.profile, {name: (TRANSDUCER_IDS[name], t.signal[-1])
                                                    for name, t in transducers.items()})
    master = CanopenMaster(shipped.drive, profile, shipped.law, shipped.reference, exchange,
                           master_node_id=shipped.master_node_id, heartbeat_ms=shipped.heartbeat_ms)
    law_step, master.law_signals = master.law.step, []

    def step(signals, r):   # what the law was given
        master.law_signals.append(dict(signals))
        return law_step(signals, r)

    master.law.step = step
    drive_nodes({**taps, "controller": master}, spec.link.build(), spec.duration_s)   # power on again: stored IDs
    return found, transducers, device, master


class Silent:
    """A stage that loses every TPDO of its node."""

    def wrap_send(self, send):
        return lambda msg: None if 0x180 < msg.arbitration_id <= 0x1FF else send(msg)

    def before_tick(self, node, now):
        pass


@pytest.fixture(scope="module")
def loops():
    return transducer_loop(), run_canopen(SPEC)


def test_lss_gives_the_two_transducers_their_node_ids_and_the_loop_closes_with_their_pressures(loops):
    """The law (robust-pi) is given the transducers' pressures; it steers by position and velocity,
    so the loop tracks as with the shipped valve's own pressures (ITSE within 5 %)."""
    (found, transducers, valve, master), shipped = loops
    assert found == ["pressure-a", "pressure-b"]                              # lowest serial first
    assert {name: t.node_id for name, t in transducers.items()} == TRANSDUCER_IDS
    # boot-ups: with the node ID from LSS, after the power cycle, after the master's reset communication
    assert all(t.nmt_state == "OPERATIONAL" and t.summary()["boot_ups"] == 3 for t in transducers.values())
    assert master.state is MasterState.RUNNING and master.fault_reactions == 0
    assert "pressure-a TPDO1 0x195 type 254: 0x9130:01, 0x6150:01" in master.pdo_layout()
    figures, reference = tracking_summary(master, SPEC.duration_s), tracking_summary(shipped.master, SPEC.duration_s)
    assert abs(figures["final_error"]) < 1e-3
    assert figures["itse"] / reference["itse"] == pytest.approx(1.0, rel=0.05)
    ours, theirs = plant_itse(valve, master), plant_itse(shipped.devices["valve"], shipped.master)
    assert ours / theirs == pytest.approx(1.0, rel=0.05)
    pressures = master.profile.pressures()
    assert pressures == pytest.approx({"PressureA": transducers["pressure-a"].integer(0x9130, 1) / 100,
                                       "PressureB": transducers["pressure-b"].integer(0x9130, 1) / 100}, abs=1e-9)
    last = master.law_signals[-1]                                             # the law's, from the transducers
    assert (last["PressureA"], last["PressureB"]) == pytest.approx(tuple(pressures.values()), abs=0.02)
    assert last["LoadPressure"] == pytest.approx(last["PressureA"] - last["PressureB"], abs=1e-9)
    for port in "AB":                                                         # bar, the plant's own
        assert abs(last[f"Pressure{port}"] - valve.trace[f"Pressure{port}"][-1]) < 0.05
    assert master.profile.invalid_readings == 0


def test_without_the_transducers_tpdos_the_law_never_runs():
    _, _, _, master = transducer_loop(silent=True)
    assert master.steps == 0 and master.syncs > 1000


def test_the_readme_declares_a_transducer_the_topology_takes():
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    section = readme.split("### Two transducers configured by LSS", 1)[1]
    block = section.split("```toml\n", 1)[1].split("```", 1)[0]
    devices = [{"name": "valve", "role": "valve"}, *tomllib.loads(block)["device"]]
    (transducer,) = (d for d in parse_topology("README.md", None, devices).devices if d.kind == "cia404")
    assert (transducer.port, transducer.node_id, transducer.cycle_s) == ("A", UNCONFIGURED, 0.001)


def test_the_same_transducers_serve_the_402_drive_and_its_ndc_law():
    spec = RunSpec(model="pump-cylinder", clock="virtual", duration_s=1.0, reference="step:0.05", law="ndc",
                   link=LinkSpec(1_000_000), device="cia402")
    found, _, drive, master = transducer_loop(spec)
    shipped = run_canopen(spec)
    assert found == ["pressure-a", "pressure-b"] and master.state is MasterState.RUNNING
    assert master.fault_reactions == 0 and master.steps == shipped.master.steps
    ratio = tracking_summary(master, spec.duration_s)["itse"] / tracking_summary(shipped.master, spec.duration_s)["itse"]
    assert ratio == pytest.approx(1.0, rel=0.05)
    last = master.law_signals[-1]                                 # NDC reads both port pressures
    for port in "AB":
        assert abs(last[f"Pressure{port}"] - drive.trace[f"Pressure{port}"][-1]) < 0.05
