"""ISO 11783-7 auxiliary valve sections and the joystick as J1939 devices, in lockstep and in real time.

The real-time test drives a section from a DBC-only machine controller
(``tests/dbc_only/j1939_valve_commander.py``: python-can, cantools and can-j1939, nothing
of hydrahil): it commands the section, reads its flow and its DM1.
"""
import itertools
import os
import sys
import threading
import time
from pathlib import Path

import can
import cantools
import pytest
from real_files import real_devices_folder

from hydrahil.bus import j1939_diagnostics as dm
from hydrahil.bus.j1939 import GLOBAL_ADDRESS, ClaimState, J1939Id, Name, make_id
from hydrahil.bus.j1939_ecu import PGN_COMMANDED_ADDRESS, J1939Ecu
from hydrahil.bus.link import CanLink
from hydrahil.bus.transport import open_bus
from hydrahil.devices import aux_valve as av
from hydrahil.devices import joystick as js
from hydrahil.errors import ConfigError
from hydrahil.runtime.lockstep import drive_nodes
from hydrahil.runtime.realtime import run_realtime

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "dbc_only"))
CONTROLLER = 0x27
DB = cantools.database.load_file(str(av.DBC), strict=True)
_channels = itertools.count()


class Machine(J1939Ecu):
    """A machine controller: sends AVnnC every 100 ms per its script, keeps what it hears."""

    def __init__(self, script):
        super().__init__(Name(identity_number=0x27), CONTROLLER, 0.1)
        self.script = sorted(script, key=lambda s: s[0])   # (from time, section, flow %, state, fail-safe) or None
        self.now_commanding: dict[int, tuple | None] = {}
        self.heard, self.frames = [], []

    def device_tick(self, now):
        while self.script and self.script[0][0] <= now + 1e-9:
            _, section, *command = self.script.pop(0)
            self.now_commanding[section] = None if command[0] is None else tuple(command)
        for section, command in self.now_commanding.items():
            if command is not None:
                flow, state, failsafe = command
                data = DB.get_message_by_name(f"AV{section:02d}C").encode(
                    {"PortFlowCommand": flow, "ResolutionMode": 0, "ValveState": state, "FailSafeMode": failsafe,
                     "PortFlowCommandExtended": 0}, strict=False)
                self.send_pg(av.PGN_COMMAND + section, data, now, priority=3)

    def on_message(self, message):
        self.heard.append(message)

    def decoded(self, name, source):
        message = DB.get_message_by_name(name)
        pgn = (message.frame_id >> 8) & 0x3FFFF
        return [(m.time, message.decode(m.data, decode_choices=False)) for m in self.heard
                if m.pgn == pgn and m.source == source]


def _run(nodes, duration):
    frames = []

    class Recorder(can.Listener):
        def on_message_received(self, msg):
            frames.append(msg)

    drive_nodes(nodes, CanLink(250_000), duration, logger=Recorder())
    return frames


def test_section_follows_the_command_and_reports_every_100_ms():
    valve = av.AuxValveNode(1)
    machine = Machine([(0.1, 1, 40.0, av.EXTEND, av.FAILSAFE_BLOCK), (1.0, 1, 20.0, av.RETRACT, av.FAILSAFE_BLOCK)])
    frames = _run({"machine": machine, "valve": valve}, 2.0)
    ef = machine.decoded("AV01EF", 0x71)
    mf = machine.decoded("AV01MF", 0x71)
    assert [round(t, 2) for t, _ in ef[:3]] == [0.01, 0.11, 0.21]                    # its own 100 ms cycle
    at_09 = next(v for t, v in mf if t > 0.9)
    assert at_09["ExtendPortMeasuredFlow"] == 40 and at_09["RetractPortMeasuredFlow"] == -40
    assert at_09["ExtendPortPressure"] == 8000 and at_09["ReturnPortPressure"] == 304   # 80 bar, 3 bar (16 kPa/bit)
    last = mf[-1][1]
    assert last["ExtendPortMeasuredFlow"] == -20 and ef[-1][1]["ExitReasonCode"] == av.NO_REASON
    assert ef[-1][1]["ExtendPortEstimatedFlow"] == -20 and ef[-1][1]["ValveState"] == av.RETRACT
    status = [J1939Id.parse(f.arbitration_id) for f in frames if J1939Id.parse(f.arbitration_id).source == 0x71]
    assert {(i.priority, i.pgn) for i in status if i.pgn in (0xFE11, 0xFE21)} == {(3, 0xFE11), (3, 0xFE21)}
    assert valve.commands == 19 and valve.refused == 0 and valve.timeouts == 0


def test_command_timeout_takes_the_commanded_fail_safe_latched_until_block():
    valve = av.AuxValveNode(2)
    machine = Machine([(0.1, 2, 60.0, av.EXTEND, av.FAILSAFE_FLOAT), (0.5, 2, None),   # the controller falls silent
                       (1.5, 2, 60.0, av.EXTEND, av.FAILSAFE_FLOAT),                  # ignored: latched
                       (2.0, 2, 0.0, av.BLOCK, av.FAILSAFE_FLOAT),                    # neutral: unlatches
                       (2.5, 2, 30.0, av.EXTEND, av.FAILSAFE_FLOAT)])
    _run({"machine": machine, "valve": valve}, 3.2)
    ef = machine.decoded("AV02EF", 0x72)
    mf = machine.decoded("AV02MF", 0x72)
    dm1 = [(m.time, dm.parse_dm(m.data)[1]) for m in machine.heard if m.pgn == dm.PGN_DM1 and m.source == 0x72]
    timeout_dtc = dm.section_spn_fmi(2, dm.COMMAND_TIMEOUT_DTC)
    # last command at 0.4 s: fail-safe once 250 ms have passed without another
    latched_at = next(t for t, dtcs in dm1 if [d.key for d in dtcs] == [timeout_dtc])
    assert 0.65 < latched_at <= 0.67
    during = [v for t, v in ef if 0.8 < t < 1.9]
    assert during and all(v["ValveState"] == av.FLOAT and v["LimitStatus"] == av.OPERATOR_LIMITED for v in during)
    assert all(v["ExitReasonCode"] == av.REMOTE_COMMAND_TIMEOUT for v in during)
    assert all(v["LimitStatus"] == av.OPERATOR_LIMITED for t, v in mf if 0.8 < t < 1.9)
    assert all(abs(v["ExtendPortMeasuredFlow"]) <= 1 for t, v in mf if 1.2 < t < 1.9)   # floating: no flow
    assert ef[-1][1]["ValveState"] == av.EXTEND and mf[-1][1]["ExtendPortMeasuredFlow"] == 30
    assert ef[-1][1]["ExitReasonCode"] == av.NO_REASON and dm1[-1][1] == [] and valve.timeouts == 1


def test_out_of_range_command_is_refused_with_its_reason():
    valve = av.AuxValveNode(0)
    valve.start(0.0, lambda msg: None)
    bad = bytes([251, 0xFF, 0x01 | 0xC0, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF])   # 100.4 %
    odd_state = bytes([100, 0xFF, 0x07, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF])    # state 7
    for data in (bad, odd_state):
        valve.on_frame(can.Message(arbitration_id=make_id(3, av.PGN_COMMAND, CONTROLLER), data=data,
                                   is_extended_id=True), 0.05)
    assert valve.refused == 2 and valve.commands == 0 and valve.exit_code == av.REMOTE_COMMAND_OUT_OF_RANGE
    assert dm.section_spn_fmi(0, dm.COMMAND_INVALID_DTC) in valve.diagnostics.active


def test_a_flow_model_plugs_in_and_a_stuck_spool_freezes_it_with_its_dtc():
    calls = []

    def model(command, floating, now):
        calls.append((command, floating))
        return av.SectionReading(command * 0.5, -command * 0.5, 150e5, 2e5, 4e5, limited=command > 50)

    valve = av.AuxValveNode(3, flow=model)
    machine = Machine([(0.1, 3, 80.0, av.EXTEND, av.FAILSAFE_BLOCK)])

    _run({"machine": machine, "valve": valve}, 0.6)
    mf = machine.decoded("AV03MF", 0x73)[-1][1]
    assert mf["ExtendPortMeasuredFlow"] == 40 and mf["ExtendPortPressure"] == 15000 and mf["ReturnPortPressure"] == 400
    assert machine.decoded("AV03EF", 0x73)[-1][1]["LimitStatus"] == av.LIMITED_HIGH
    assert (80.0, False) in calls
    valve.inject("stuck-spool")
    count = len(calls)
    valve.device_tick(1.0)
    assert len(calls) == count and valve.limit_status() == av.NON_RECOVERABLE_FAULT
    assert dm.fault_dtc("stuck-spool", 3) in valve.diagnostics.active


def test_four_sections_a_joystick_and_a_machine_share_the_bus_with_dm1_by_bam(tmp_path):
    profile = tmp_path / "dig.toml"
    profile.write_text('[[point]]\nt = 0.0\nx = 0.0\ny = 0.0\n[[point]]\nt = 1.0\nx = -80.0\ny = 55.5\n'
                       '[[error]]\naxis = "y"\nfrom = 1.2\nto = 1.6\n')
    valves = {f"valve{n}": av.AuxValveNode(n, drift_ppm=50.0 * n) for n in range(4)}
    joystick = js.JoystickNode(js.load_profile(profile))
    machine = Machine([(0.1, n, 10.0 * (n + 1), av.EXTEND, av.FAILSAFE_BLOCK) for n in range(4)])
    valves["valve1"].inject("leakage")
    valves["valve1"].inject("supply-drop")
    frames = _run({"machine": machine, "joystick": joystick, **valves}, 2.0)
    for n in range(4):
        assert machine.decoded(f"AV{n:02d}MF", 0x70 + n)[-1][1]["ExtendPortMeasuredFlow"] == 10 * (n + 1)
    dm1 = [dm.parse_dm(m.data)[1] for m in machine.heard if m.pgn == dm.PGN_DM1 and m.source == 0x71]
    assert {d.key for d in dm1[-1]} == {dm.fault_dtc("leakage", 1), dm.fault_dtc("supply-drop", 1)}
    bam = [f for f in frames if J1939Id.parse(f.arbitration_id).pgn == 0xEC00 and J1939Id.parse(f.arbitration_id).source == 0x71]
    assert bam and all(f.data[0] == 32 for f in bam)   # two DTCs: BAM
    bjm = [f for f in frames if J1939Id.parse(f.arbitration_id).pgn == js.PGN_BJM1]
    assert 95 <= len(bjm) <= 101                       # every 20 ms
    y_errors = [m for m in machine.heard if m.pgn == dm.PGN_DM1 and m.source == js.ADDRESS
                and (js.AXIS_SPNS["y"], 2) in [d.key for d in dm.parse_dm(m.data)[1]]]
    assert y_errors and 1.2 <= y_errors[0].time < 1.25
    assert all(v.claim.state == ClaimState.CLAIMED for v in valves.values())


def test_bjm1_reads_as_the_real_joystick_dbc_reads_it(tmp_path):
    danfoss = cantools.database.load_file(str(real_devices_folder() / "dbc" / "danfoss_js1h_j1939.dbc"),
                                          strict=False).get_message_by_name("BJM1")
    profile = js.OperatorProfile((0.0, 1.0), (-100.0, 100.0), (0.0, 0.0),
                                 (js.AxisFault("x", 0.6, 0.7, "error"), js.AxisFault("y", 0.6, 0.7, "not-available")))
    joystick = js.JoystickNode(profile)
    sent = []
    joystick.start(0.0, sent.append)
    for k in range(1, 51):
        joystick.on_tick(0.02 * k)
    bjm = [f for f in sent if J1939Id.parse(f.arbitration_id).pgn == js.PGN_BJM1]
    assert len(bjm) == 50
    readings = [danfoss.decode(bytes(f.data), decode_choices=False, scaling=False) for f in bjm]
    at_0_2 = readings[10]          # profile time 0.2 s (first tick is t = 0): x = -60 %
    assert at_0_2["X_Position"] == 600 and at_0_2["X_LeverLeftNegPosStatus"] == 1
    assert at_0_2["X_LeverRightPosPosStatus"] == 0 and at_0_2["Y_NeutralPosStatus"] == 1
    in_error = readings[31]        # 0.62 s
    assert in_error["X_Position"] == js.ERROR_RAW and in_error["X_NeutralPosStatus"] == js.ERROR
    assert in_error["Y_Position"] == js.NOT_AVAILABLE_RAW and in_error["Y_NeutralPosStatus"] == js.NOT_AVAILABLE
    assert readings[40]["X_Position"] == 600 and readings[40]["X_LeverRightPosPosStatus"] == 1   # 0.8 s: +60 %
    assert (js.AXIS_SPNS["x"], 2) in joystick.diagnostics.previous   # the x error came and went


@pytest.mark.parametrize(("text", "message"), [
    ("", "no [[point]]"),
    ("[[point]]\nt = 0\nx = 0\ny = 120\n", "y must be a number in [-100, 100]"),
    ("[[point]]\nt = 1\nx = 0\ny = 0\n[[point]]\nt = 1\nx = 0\ny = 0\n", "does not follow"),
    ("[[point]]\nt = 0\nx = 0\ny = 0\n[[error]]\naxis = \"z\"\nfrom = 0\nto = 1\n", "axis must be x or y"),
    ("[[point]]\nt = 0\nx = 0\ny = 0\n[[error]]\naxis = \"x\"\nfrom = 2\nto = 1\n", "must come after"),
    ("speed = 3\n", "unknown key(s) speed"),
    ("[[point]\n", "not TOML"),
])
def test_bad_operator_profiles_are_one_error_each(tmp_path, text, message):
    path = tmp_path / "profile.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as error:
        js.load_profile(path)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_commanded_address_moves_a_section_which_keeps_working():
    valve = av.AuxValveNode(0)
    command = valve.claim.name.to_bytes() + bytes([0x60])
    machine = Machine([(0.1, 0, 50.0, av.EXTEND, av.FAILSAFE_BLOCK)])
    machine.script_pg = [(0.5, PGN_COMMANDED_ADDRESS, command)]
    original = machine.device_tick

    def tick(now):
        original(now)
        while machine.script_pg and machine.script_pg[0][0] <= now:
            _, pgn, data = machine.script_pg.pop(0)
            machine.send_pg(pgn, data, now, GLOBAL_ADDRESS)

    machine.device_tick = tick
    _run({"machine": machine, "valve": valve}, 1.5)
    assert valve.address == 0x60 and valve.claim.state == ClaimState.CLAIMED
    assert machine.decoded("AV00MF", 0x60)[-1][1]["ExtendPortMeasuredFlow"] == 50
    assert valve.timeouts == 0


def test_real_time_dbc_only_controller_commands_a_section_reads_its_flow_and_dm1():
    pytest.importorskip("j1939")
    from j1939_valve_commander import ValveCommander
    channel = f"hydrahil-auxvalve-{os.getpid()}-{next(_channels)}"
    commander = ValveCommander(str(av.DBC), channel, section=1)
    valve = av.AuxValveNode(1)
    bus = open_bus("virtual", channel)
    stop = threading.Event()
    runner = threading.Thread(target=run_realtime, args=(valve, bus, None, stop))

    def wait_for(condition, budget_s=30.0):
        deadline = time.monotonic() + budget_s   # the driver's spinning thread holds the GIL: wait on events
        while not condition() and time.monotonic() < deadline:
            time.sleep(0.02)
        return condition()

    try:
        runner.start()
        assert wait_for(lambda: valve.dm1_sent >= 1)
        commander.command(40.0, "Extend")
        assert wait_for(lambda: commander.read("MF").get("ExtendPortMeasuredFlow") == 40)
        assert commander.read("EF")["ValveState"] == "Extend" and commander.read("EF")["LimitStatus"] == "NotLimited"
        valve.inject("stuck-spool")
        stuck = dm.fault_dtc("stuck-spool", 1)
        assert wait_for(lambda: any(stuck in dtcs for _, dtcs in commander.dm1))
        commander.silence()
        timeout = dm.section_spn_fmi(1, dm.COMMAND_TIMEOUT_DTC)
        assert wait_for(lambda: commander.read("EF").get("ExitReasonCode") == "RemoteCommandTimeout")
        assert wait_for(lambda: any(dtcs == sorted([stuck, timeout]) for _, dtcs in commander.dm1))   # BAM of 2
    finally:
        stop.set()
        runner.join()
        commander.close()
        bus.shutdown()
    assert commander.sources == {0x71} and valve.timeouts == 1 and valve.commands >= 2
    assert valve.transport.completed["bam sent"] >= 1 and not valve.transport.aborted


def test_two_sections_on_one_address_the_higher_name_falls_silent():
    first, second = av.AuxValveNode(0, identity=5), av.AuxValveNode(1, address=0x70, identity=9)
    frames = _run({"first": first, "second": second}, 0.5)
    assert first.claim.state == ClaimState.CLAIMED and second.claim.state == ClaimState.LOST
    cannot_claim = [f for f in frames if J1939Id.parse(f.arbitration_id).source == 0xFE]
    assert len(cannot_claim) == 1 and Name.from_bytes(cannot_claim[0].data) == second.claim.name
    after = [J1939Id.parse(f.arbitration_id) for f in frames if f.timestamp > cannot_claim[0].timestamp]
    assert not any(i.pgn == 0xFE21 for i in after)   # the loser's status stays off the bus
    assert any(i.pgn == 0xFE20 and i.source == 0x70 for i in after)


def test_a_dont_care_state_changes_the_flow_and_keeps_the_state():
    valve = av.AuxValveNode(0)
    valve.start(0.0, lambda msg: None)
    for t, data in ((0.05, bytes([100, 0xFC, 0x02 | 0x30, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF])),    # retract 40 %
                    (0.15, bytes([25, 0xFC, 0x0F | 0x30, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF]))):    # don't care, 10 %
        valve.on_frame(can.Message(arbitration_id=make_id(3, av.PGN_COMMAND, CONTROLLER), data=data,
                                   is_extended_id=True), t)
    assert valve.state == av.RETRACT and valve.signed_command_percent == pytest.approx(-10.0)
    assert valve.refused == 0 and valve.commands == 2
