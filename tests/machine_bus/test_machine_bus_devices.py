"""The machine's sensor devices and clocks, frame by frame."""
import math

import pytest

from hydrahil.bus import j1939_diagnostics as dm
from hydrahil.bus.j1939 import J1939Id
from hydrahil.devices import machine_sensors as ms
from hydrahil.devices.aux_valve import matrix_messages
from hydrahil.errors import ConfigError
from hydrahil.machine.emulator import MAX_DRIFT_PPM, build_machine_emulator


def _ticked(node, ticks, period=0.01):
    """Start ``node``, tick it ``ticks`` times after its address claim; everything it sends (the list goes on filling)."""
    sent = []
    node.start(0.0, sent.append)
    for k in range(1, ticks + 1):
        node.on_tick(0.3 + period * k)        # after the address claim's 250 ms
    return sent


def _data(sent, pgn):
    return [f.data for f in sent if J1939Id.parse(f.arbitration_id).pgn == pgn]


def test_position_sensor_wraps_a_motors_angle_and_reports_a_fault_with_its_dtc():
    angle = [0.0]
    sensor = ms.PositionSensorNode(3, lambda: (angle[0], 146.6), angle=True)
    angle[0] = 7.0                                                 # one turn and 0.717 rad
    sent = _ticked(sensor, 1)
    message = matrix_messages()["POS03"]
    decoded = message.decode(_data(sent, 0xFF53)[-1], decode_choices=False)
    position_ids = [J1939Id.parse(f.arbitration_id) for f in sent if J1939Id.parse(f.arbitration_id).pgn == 0xFF53]
    assert position_ids == [J1939Id(3, 0xFF53, 0x83, 0xFF)]
    assert decoded["Position"] == pytest.approx(7.0 - 2 * math.pi, abs=1e-6)
    assert decoded["Velocity"] == pytest.approx(146.6, abs=1e-4) and decoded["SensorStatus"] == ms.SENSOR_OK
    sensor.inject("dropout")
    sensor.on_tick(0.32)
    assert message.decode(_data(sent, 0xFF53)[-1], decode_choices=False)["SensorStatus"] == ms.SENSOR_ERROR
    assert dm.parse_dm(_data(sent, dm.PGN_DM1)[-1])[1][0].key == (dm.section_spn(3, "sensor"), 9)   # DM1 on change
    assert (dm.section_spn(3, "sensor"), 9) in sensor.diagnostics.active and sensor.status == ms.SENSOR_ERROR
    with pytest.raises(ConfigError, match="no fault"):
        sensor.inject("melted")


def test_a_stuck_position_sensor_holds_its_value_and_says_ok():
    position = [0.25]
    sensor = ms.PositionSensorNode(0, lambda: (position[0], 0.1))
    sensor.start(0.0, lambda msg: None)
    sensor.on_tick(0.3)
    sensor.inject("stuck")
    position[0] = 0.9
    sensor.on_tick(0.31)
    assert sensor.position == 0.25 and sensor.status == ms.SENSOR_OK
    assert (dm.section_spn(0, "sensor"), 2) in sensor.diagnostics.active


def test_pressure_transducers_have_their_own_errors_within_a_bar():
    sensor = ms.PressureSensorNode(lambda: (250e5, 220e5), seed=3)
    decoded = matrix_messages()["PRESS"].decode(_data(_ticked(sensor, 2), 0xFF62)[-1])
    assert decoded["PumpPressure"] == pytest.approx(250.0, abs=1.0) and decoded["LSPressure"] == pytest.approx(220.0, abs=1.0)
    assert decoded["PumpPressure"] != 250.0                       # a transducer of its own, not the model's number
    assert ms.PressureSensorNode(lambda: (0.0, 0.0), seed=3).gains == sensor.gains


def test_every_device_runs_on_its_own_clock_from_the_seed():
    emulator = build_machine_emulator("excavator", seed=5)
    devices = emulator.devices.values()
    nominal = {"valve": 0.01, "pump": 0.01, "position": 0.01, "pressures": 0.01}
    drifts = [(d.period_s / nominal[d.label.split("-")[0]] - 1) * 1e6 for d in devices]
    assert all(abs(x) <= MAX_DRIFT_PPM + 1e-6 for x in drifts) and len({round(x, 6) for x in drifts}) == len(drifts)
    assert len({d.phase_s for d in devices}) == len(drifts)
    again = build_machine_emulator("excavator", seed=5)
    assert [d.period_s for d in again.devices.values()] == [d.period_s for d in devices]
    assert [d.address for d in devices] == [0x70, 0x71, 0x72, 0x73, 0x60, 0x80, 0x81, 0x82, 0x83, 0x61]
