"""The shipped ISO 11783-7 matrix: identifiers, codings, bus load, and the real J1939 DBCs' BJM1."""
import math

import cantools
import pytest
from real_files import real_devices_folder
from sdist_files import sdist_files

from hydrahil.bus.busload import bus_load
from hydrahil.bus.j1939 import J1939Id
from hydrahil.drives import DBC_DIR
from hydrahil.matrix.codec import MatrixCodec

DBC = DBC_DIR / "iso11783_aux_valves.dbc"
SECTIONS = 4
CONTROLLER, JOYSTICK, FIRST_VALVE = 0x27, 0x2C, 0x70
PUMP_CONTROLLER, PRESSURE_SENSORS, FIRST_POSITION_SENSOR = 0x60, 0x61, 0x80


def _database():
    return cantools.database.load_file(str(DBC), strict=True)


def test_messages_have_the_iso_11783_7_pgns_priority_3_and_cycles():
    by_name = {m.name: m for m in _database().messages}
    expected = {"BJM1": (0xFDD6, JOYSTICK, 20)}
    for n in range(SECTIONS):
        expected |= {f"AV{n:02d}C": (0xFE30 + n, CONTROLLER, 100), f"AV{n:02d}EF": (0xFE10 + n, FIRST_VALVE + n, 100),
                     f"AV{n:02d}MF": (0xFE20 + n, FIRST_VALVE + n, 100),
                     f"POS{n:02d}": (0xFF50 + n, FIRST_POSITION_SENSOR + n, 10)}
    expected |= {"PUMPS": (0xFF60, PUMP_CONTROLLER, 20), "PUMPC": (0xFF61, CONTROLLER, 100),
                 "PRESS": (0xFF62, PRESSURE_SENSORS, 10)}
    assert set(by_name) == set(expected)
    for name, (pgn, source, cycle_ms) in expected.items():
        message = by_name[name]
        assert message.protocol == "j1939" and message.is_extended_frame and message.length == 8
        assert J1939Id.parse(message.frame_id) == J1939Id(3, pgn, source, 0xFF), name
        assert message.cycle_time == cycle_ms, name


def test_codings_follow_the_standard():
    db = _database()
    command = db.get_message_by_name("AV02C")
    flow = command.get_signal_by_name("PortFlowCommand")
    assert (flow.start, flow.length, flow.scale, flow.maximum) == (0, 8, 0.4, 100)   # 0.4 %/bit
    assert command.encode({"PortFlowCommand": 100, "ResolutionMode": 0, "ValveState": 1, "FailSafeMode": 1,
                           "PortFlowCommandExtended": 100}) == bytes([250, 0, 0x41, 0x00, 0xFA, 0, 0, 0])
    assert command.get_signal_by_name("ValveState").choices[3] == "Float"
    assert command.get_signal_by_name("ValveState").choices[15] == "DontCare"
    assert command.get_signal_by_name("PortFlowCommandExtended").scale == 0.0015625
    estimated = db.get_message_by_name("AV02EF")
    assert estimated.decode(bytes([125 + 40, 125, 0x01, 6 << 5, 0, 0, 0, 0]), decode_choices=False)[
        "ExtendPortEstimatedFlow"] == 40                                                  # 1 %/bit from -125 %
    assert estimated.get_signal_by_name("ExitReasonCode").choices[5] == "RemoteCommandTimeout"
    assert estimated.get_signal_by_name("ExitReasonCode").choices[21] == "ValveLockedOut"
    measured = db.get_message_by_name("AV02MF")
    assert measured.get_signal_by_name("ExtendPortPressure").scale == 5                  # kPa/bit
    assert measured.get_signal_by_name("ReturnPortPressure").scale == 16
    limit = measured.get_signal_by_name("LimitStatus")
    assert (limit.start, limit.length, limit.choices[6]) == (61, 3, "NonRecoverableFault")   # byte 8, bits 6-8
    bjm = db.get_message_by_name("BJM1")
    assert bjm.decode(bytes([0x3F << 2 | 0, 0xFF, 0, 0, 0, 0, 0, 0]), decode_choices=False)["XAxisPosition"] == \
        pytest.approx(102.3)                                                              # 1023: not available


def test_fits_250_kbit_with_room_and_loads_unprotected_in_hydrahil():
    codec = MatrixCodec(DBC, allow_unprotected=True)
    _, load = bus_load(codec, 250_000)
    assert 0.40 < load < 0.50           # 46.7 %: four POSnn and PRESS at 10 ms are 32 % of it
    assert set(codec.unprotected) == set(codec.by_name)
    command = codec.by_name["AV01C"]
    values = {"PortFlowCommand": 37.2, "ResolutionMode": 0, "ValveState": 2, "FailSafeMode": 0,
              "PortFlowCommandExtended": 37.2}
    assert command.encode(values) == command.message.encode(values)   # bit-exact with cantools


def test_machine_messages_cover_strokes_angles_and_pressures_at_their_resolution():
    db = _database()
    for n in range(SECTIONS):
        position = db.get_message_by_name(f"POS{n:02d}")
        stroke = position.get_signal_by_name("Position")
        assert stroke.length >= 16 and stroke.scale <= 5e-5 and stroke.scale <= 1e-4
        assert stroke.minimum <= -math.pi and stroke.maximum >= 2.6
        for value in (0.0, 2.6, -math.pi, math.pi, 1.234567):
            decoded = position.decode(position.encode({"Position": value, "Velocity": -0.25, "SensorStatus": 0}))
            assert decoded["Position"] == pytest.approx(value, abs=stroke.scale)
            assert decoded["Velocity"] == pytest.approx(-0.25, abs=1e-4)
        assert position.get_signal_by_name("SensorStatus").choices[3] == "NotAvailable"
    press = db.get_message_by_name("PRESS")
    assert all(press.get_signal_by_name(name).scale <= 0.1 for name in ("PumpPressure", "LSPressure"))
    pumps = db.get_message_by_name("PUMPS")
    decoded = pumps.decode(pumps.encode({"PumpPressure": 350.0, "LSPressure": 320.0, "PumpFlow": 396.0,
                                         "Displacement": 100.0, "FlowLimited": 1, "PressureLimited": 0}),
                           decode_choices=False)
    assert decoded["PumpFlow"] == pytest.approx(396.0) and decoded["FlowLimited"] == 1
    limits = db.get_message_by_name("PUMPC")
    assert limits.receivers == {"PumpController"} and limits.senders == ["MachineController"]


def _layout(message, names):
    signals = {s.name: s for s in message.signals}
    return [(signals[n].start, signals[n].length) for n in names]


OURS = ["XAxisNeutralStatus", "XAxisLeverLeftNegativeStatus", "XAxisLeverRightPositiveStatus", "XAxisPosition",
        "YAxisNeutralStatus", "YAxisLeverBackNegativeStatus", "YAxisLeverForwardPositiveStatus", "YAxisPosition",
        "YAxisDetentStatus", "XAxisDetentStatus", "Button4Status", "Button3Status", "Button2Status", "Button1Status"]


def test_bjm1_is_laid_out_as_in_the_real_j1939_dbcs(pytestconfig):
    ours = _layout(_database().get_message_by_name("BJM1"), OURS)
    danfoss = cantools.database.load_file(str(real_devices_folder() / "dbc" / "danfoss_js1h_j1939.dbc"), strict=False)
    theirs = danfoss.get_message_by_name("BJM1")
    names = ["X_NeutralPosStatus", "X_LeverLeftNegPosStatus", "X_LeverRightPosPosStatus", "X_Position",
             "Y_NeutralPosStatus", "Y_LeverBackNegPosStatus", "Y_LeverForwardPosPosStatus", "Y_Position",
             "Y_DetentPosStatus", "X_DetentPosStatus", "Button4_PressedStatus", "Button3_PressedStatus",
             "Button2_PressedStatus", "Button1_PressedStatus"]
    assert _layout(theirs, names) == ours
    assert theirs.get_signal_by_name("X_Position").scale == 0.1 == _database().get_message_by_name(
        "BJM1").get_signal_by_name("XAxisPosition").scale
    assert (theirs.frame_id >> 8) & 0x3FFFF == 0xFDD6
    folder = sdist_files(pytestconfig, "canmatrix", "1.3.3", keep=lambda name: name.endswith("src/canmatrix/j1939.dbc"),
                         name_of=lambda name: "j1939.dbc")
    j1939 = cantools.database.load_file(str(folder / "j1939.dbc"), strict=False)
    bjm1 = next(m for m in j1939.messages if (m.frame_id >> 8) & 0x3FFFF == 0xFDD6)
    positions = {s.name: (s.start, s.length) for s in bjm1.signals if s.name.endswith("Axis_Position")}
    assert positions == {"Joystick_1_X_Axis_Position": (6, 10), "Joystick_1_Y_Axis_Position": (22, 10)}
    assert ours[3] == (6, 10) and ours[7] == (22, 10)
