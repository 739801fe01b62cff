"""hydrahil's CANopen master: its configuration as a plain ``canopen`` slave stores it, the closed
loop over the CiA 408 valve and the CiA 406 encoder in lockstep, and its reaction to a
silenced heartbeat and to an EMCY."""
from dataclasses import replace

import can
import canopen
import numpy as np
import pytest

from hydrahil.bus.node import TickedNode
from hydrahil.devices.canopen_master import MasterState, RoutedNetwork
from hydrahil.devices.config_exchange import DirectExchange
from hydrahil.devices.eds import load_eds
from hydrahil.errors import BusError
from hydrahil.lockstep_run import run_canopen, run_lockstep
from hydrahil.metrics.report import plant_itse, tracking_summary
from hydrahil.run_spec import LinkSpec, RunSpec
from hydrahil.runtime.lockstep import drive_nodes

SPEC = RunSpec(clock="virtual", duration_s=1.5, reference="step:0.1", link=LinkSpec(1_000_000), device="cia408")
VALVE, ENCODER, MASTER = 16, 17, 1


class LocalSlave(TickedNode):
    """A plain ``canopen.LocalNode`` as a Node: its SDO server and data store, a boot-up at start
    and on NMT reset; nothing else (no PDOs, no heartbeat)."""

    period_s = 1e-3

    def __init__(self, eds: str, node_id: int):
        self.node_id = node_id
        self.network = RoutedNetwork()
        self.local = canopen.LocalNode(node_id, load_eds(eds, node_id))
        self.local._write_callbacks.remove(self.local.nmt.on_write)  # its heartbeat would need a thread
        self.network.add_node(self.local)

    def start(self, now, send, clock=None):
        self.network.route = send
        self.network.send_message(0x700 + self.node_id, [0])

    def on_frame(self, msg, now):
        self.network.notify(msg.arbitration_id, msg.data, now)
        if msg.arbitration_id == 0 and msg.data[0] in (0x81, 0x82) and msg.data[1] in (0, self.node_id):
            self.network.send_message(0x700 + self.node_id, [0])

    def on_tick(self, now):
        pass

    def stop(self, now):
        pass

    def stored(self, index: int, subindex: int = 0) -> int:
        return int.from_bytes(self.local.data_store[index][subindex], "little")


def configured_local_slaves():
    """The master's configuration at t = 0 against two plain canopen slaves with the shipped EDS."""
    exchange = DirectExchange()
    slaves = {"valve": LocalSlave("cia408_valve", VALVE), "encoder": LocalSlave("cia406_encoder", ENCODER)}
    taps = exchange.attach(slaves)
    master = SPEC.canopen_master(exchange)
    sent = []
    for tap in taps.values():
        tap.start(0.0, sent.append)
    master.start(0.0, sent.append)
    return master, slaves, sent


def test_the_configuration_is_what_a_plain_canopen_slave_stores():
    master, slaves, sent = configured_local_slaves()
    valve, encoder = slaves["valve"], slaves["encoder"]
    assert master.state is MasterState.ENABLING and sent == []  # all of it within the exchange
    for slave in slaves.values():
        assert slave.stored(0x1017) == 50                              # heartbeat producer [ms]
        assert slave.stored(0x1016, 1) == MASTER << 16 | 125           # consumer: the master, 125 ms
        assert slave.local.nmt.state == "OPERATIONAL"
    assert valve.stored(0x6042) == 1 and valve.stored(0x6043) == 2    # setpoint via bus, spool closed loop
    assert [valve.stored(0x1600, s) for s in range(3)] == [2, 0x60400010, 0x63000010]
    assert valve.stored(0x1400, 1) == 0x200 + VALVE and valve.stored(0x1400, 2) == 255
    assert [valve.stored(0x1A00, s) for s in range(5)] == [4, 0x60410010, 0x63010010, 0x21010010, 0x21020010]
    assert valve.stored(0x1800, 1) & 0x7FF == 0x180 + VALVE and valve.stored(0x1800, 2) == 1
    assert [encoder.stored(0x1A00, s) for s in range(3)] == [2, 0x60040020, 0x60300110]
    assert encoder.stored(0x1800, 2) == 1 and encoder.stored(0x1800, 5) == 0  # on SYNC, no event timer
    for slave in slaves.values():
        others = [index for index in range(0x1801, 0x1A00) if index in slave.local.object_dictionary]
        assert all(slave.stored(index, 1) & 1 << 31 for index in others), "a TPDO besides TPDO1 left valid"
    assert len([i for i in range(0x1801, 0x1A00) if i in valve.local.object_dictionary]) == 3
    assert "valve TPDO1 0x190 type 1: 0x6041:00, 0x6301:00, 0x2101:00, 0x2102:00" in master.pdo_layout()


def test_a_device_that_never_boots_is_one_error():
    exchange = DirectExchange()
    taps = exchange.attach({"valve": LocalSlave("cia408_valve", VALVE)})   # no encoder on the bus
    master = SPEC.canopen_master(exchange)
    master.boot_timeout_s = 0.0
    for tap in taps.values():
        tap.start(0.0, lambda msg: None)
    with pytest.raises(BusError, match="no boot-up from CANopen node 17"):
        master.start(0.0, lambda msg: None)


@pytest.fixture(scope="module")
def canopen_run():
    return run_canopen(SPEC)


@pytest.fixture(scope="module")
def native_run():
    return run_lockstep(replace(SPEC, device="native"), compiled=False)


def test_the_closed_loop_over_canopen_settles_like_the_native_one(canopen_run, native_run):
    master = canopen_run.master
    figures = tracking_summary(master, horizon_s=SPEC.duration_s)
    native = tracking_summary(native_run.controller, horizon_s=SPEC.duration_s)
    assert master.state is MasterState.RUNNING and master.fault_reactions == 0
    assert abs(figures["final_error"]) < 1e-3                       # within 1 mm of the 0.1 m step
    assert figures["itse"] / native["itse"] == pytest.approx(1.0, rel=0.05)  # within 5 %
    valve = canopen_run.devices["valve"]                              # the plant's true position
    assert valve.trace["x"][-1] == pytest.approx(0.1, abs=1e-3)
    assert plant_itse(valve, master) / plant_itse(native_run.plant, native_run.controller) == \
        pytest.approx(1.0, rel=0.05)
    cycles = SPEC.duration_s / master.period_s
    assert master.syncs == pytest.approx(cycles, abs=1)
    assert master.steps >= cycles - 10                                # one law step per SYNC once enabled
    assert master.enabled_at is not None and master.enabled_at <= 5 * master.period_s  # INIT, DISABLED, HOLD


def test_the_eha_runs_over_the_valve_with_its_load_pressure():
    spec = replace(SPEC, model="eha")
    run = run_canopen(spec)
    native = run_lockstep(replace(spec, device="native"), compiled=False)
    master = run.master
    assert "valve TPDO1 0x190 type 1: 0x6041:00, 0x6301:00, 0x6381:00" in master.pdo_layout()
    assert master.state is MasterState.RUNNING and master.fault_reactions == 0
    assert tracking_summary(master)["itse"] / tracking_summary(native.controller)["itse"] == \
        pytest.approx(1.0, rel=0.05)


def test_lockstep_runs_over_canopen_are_deterministic(canopen_run):
    again = run_canopen(SPEC)
    assert np.array_equal(again.master.trace.to_numpy(), canopen_run.master.trace.to_numpy())
    assert again.link.busy_time_s == canopen_run.link.busy_time_s
    assert again.master.summary() == canopen_run.master.summary()


class SilenceHeartbeat:
    """A node stage: from ``at_s`` on, the node's heartbeat frames are lost (its PDOs still go out)."""

    def __init__(self, at_s: float):
        self.at_s = at_s
        self.now = 0.0

    def wrap_send(self, send):
        def silenced(msg):
            if self.now < self.at_s or not 0x700 < msg.arbitration_id <= 0x77F:
                send(msg)
        return silenced

    def before_tick(self, node, now):
        self.now = now


class RaiseEmcy:
    """A node stage: at ``at_s`` the node raises an EMCY ``code``."""

    def __init__(self, at_s: float, code: int):
        self.at_s, self.code, self.raised = at_s, code, False

    def wrap_send(self, send):
        return send

    def before_tick(self, node, now):
        if now >= self.at_s and not self.raised:
            self.raised = True
            node.emcy(self.code, 0x80)


class NmtCommand:
    """A node stage: at ``at_s`` the node handles NMT command ``command`` as if the bus had sent it."""

    def __init__(self, at_s: float, command: int):
        self.at_s, self.command, self.done = at_s, command, False

    def wrap_send(self, send):
        return send

    def before_tick(self, node, now):
        if now >= self.at_s and not self.done:
            self.done = True
            node.on_frame(can.Message(arbitration_id=0, is_extended_id=False, data=[self.command, node.node_id]), now)


def run_with_stage(device: str, stage) -> tuple:
    """A lockstep run with ``stage`` on the ``device`` node; the master and the frames on the bus."""
    exchange = DirectExchange()
    devices = SPEC.canopen_devices()
    devices[device].stages.append(stage)
    taps = exchange.attach(devices)
    master = SPEC.canopen_master(exchange)
    frames = can.BufferedReader()
    drive_nodes({**taps, "controller": master}, SPEC.link.build(), 1.0, logger=frames)
    frames = list(iter(lambda: frames.get_message(0.0), None))
    return master, frames


def rpdo_words(frames, after_s: float) -> set:
    """(control word, spool setpoint) of every valve RPDO1 sent after ``after_s`` [s]."""
    return {(int.from_bytes(f.data[:2], "little"), int.from_bytes(f.data[2:4], "little", signed=True))
            for f in frames if f.arbitration_id == 0x200 + VALVE and f.timestamp > after_s}


def test_a_silenced_heartbeat_disables_the_valve(canopen_run):
    master, frames = run_with_stage("encoder", SilenceHeartbeat(0.5))
    assert master.heartbeat_misses == 1 and master.state is MasterState.FAULT
    (at, reason), = master.reactions
    assert reason.startswith(f"heartbeat of node {ENCODER} missed")
    last_heartbeat = max(f.timestamp for f in frames if f.arbitration_id == 0x700 + ENCODER)
    assert master.consumer_s < at - last_heartbeat <= master.consumer_s + master.period_s
    assert rpdo_words(frames, at + master.period_s) == {(0, 0)}       # disabled, spool at zero, every cycle
    assert master.trace.time[-1] + master.t_ref0 <= at + 1e-3          # the law stopped
    assert master.summary()["fault"] == reason


def test_an_emcy_disables_the_valve():
    master, frames = run_with_stage("valve", RaiseEmcy(0.4, 0xFF42))
    assert master.emcy_received == 1 and master.heartbeat_misses == 0 and master.state is MasterState.FAULT
    (at, reason), = master.reactions
    assert reason.startswith(f"EMCY 0xFF42 from valve (node {VALVE})")
    assert 0.4 <= at <= 0.4 + 2e-3
    assert rpdo_words(frames, at + master.period_s) == {(0, 0)}
    assert master.summary()["emcy_received"] == 1


@pytest.mark.parametrize("command, state", [(0x80, "PRE-OPERATIONAL"), (0x81, "INITIALISING")])
def test_a_device_that_leaves_operational_disables_the_valve(command, state):
    master, frames = run_with_stage("encoder", NmtCommand(0.3, command))  # pre-operational; reset node
    assert master.state is MasterState.FAULT and master.heartbeat_misses == 0
    at, reason = master.reactions[0]
    assert reason == f"node {ENCODER} is not OPERATIONAL: NMT state {state}"
    assert 0.3 <= at <= 0.3 + master.heartbeat_ms * 1e-3 + 2e-3                # its next heartbeat, or boot-up
    assert rpdo_words(frames, at + master.period_s) == {(0, 0)}
