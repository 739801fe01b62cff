"""Codec: quantisation and saturation from the DBC, E2E profiles 5 and 2 on send and receive."""
import math

import cantools
import pytest
from cantools.autosar import check_profile5_crc, compute_profile2_crc

from hydrahil.bus.busload import bus_load, frame_bits_worst_case
from hydrahil.drives import VALVE_CYLINDER
from hydrahil.matrix.codec import FrameInbox, MatrixCodec, NonFiniteSignal

DBC = VALVE_CYLINDER.dbc


@pytest.fixture()
def codec():
    return MatrixCodec(DBC)


def test_round_trip_is_exact_to_one_resolution_step(codec):
    motion = codec.by_name["PlantMotion"]
    values = {"PistonPosition": 0.1234567, "PistonVelocity": -0.123456}
    decoded = FrameInbox([motion]).accept(motion.frame_id, False, motion.encode(values))[1]
    assert decoded["PistonPosition"] == pytest.approx(0.123457, abs=1e-12)  # nearest 1 um
    assert decoded["PistonVelocity"] == pytest.approx(-0.1235, abs=1e-12)   # nearest 0.1 mm/s


def test_every_message_round_trips_through_plain_cantools(codec):
    db = cantools.database.load_file(str(DBC))
    for mc in codec.by_name.values():
        message = db.get_message_by_name(mc.name)
        values = {}
        for s in message.signals:
            if s.name in mc.signal_names:
                values[s.name] = (s.minimum + s.maximum) / 3
        payload = mc.encode(values)
        decoded = db.decode_message(mc.frame_id, payload)
        for name, value in values.items():
            assert decoded[name] == pytest.approx(value, abs=message.get_signal_by_name(name).scale / 2 + 1e-12)
        # the CRC is that of the E2E_Profile attribute (5, else profile 2) and the data ID of E2E_DataID
        data_id = message.dbc.attributes["E2E_DataID"].value
        if "E2E_Profile" in message.dbc.attributes:
            assert message.dbc.attributes["E2E_Profile"].value == 5 and check_profile5_crc(payload, data_id)
        else:
            assert payload[0] == compute_profile2_crc(payload, data_id)


def test_out_of_range_saturates_and_is_counted_never_wraps(codec):
    pressure, spool = codec.by_name["PlantPressure"], codec.by_name["PlantSpool"]
    inbox = FrameInbox([pressure, spool])
    payload = pressure.encode({"PressureA": 900.0, "PressureB": -3.0})
    decoded = inbox.accept(pressure.frame_id, False, payload)[1]
    assert decoded["PressureA"] == pytest.approx(600.0)
    assert decoded["PressureB"] == 0.0
    assert inbox.accept(spool.frame_id, False, spool.encode({"SpoolPosition": 130.0}))[1]["SpoolPosition"] == \
        pytest.approx(100.0)
    assert pressure.saturations == {"PressureA": 1, "PressureB": 1} and spool.saturations == {"SpoolPosition": 1}


def test_non_finite_value_is_refused(codec):
    command = codec.by_name["ValveCommandFrame"]
    with pytest.raises(NonFiniteSignal):
        command.encode({"ValveCommand": math.nan})


def test_alive_counter_advances_mod_256_in_profile_5_and_mod_16_in_profile_2(codec):
    command, status = codec.by_name["ValveCommandFrame"], codec.by_name["ControllerStatus"]
    counters = [command.encode({"ValveCommand": 1.0})[2] for _ in range(300)]
    assert counters == [(i + 1) % 256 for i in range(300)]
    values = dict.fromkeys(status.signal_names, 0)
    assert [status.encode(values)[1] & 0x0F for _ in range(20)] == [(i + 1) % 16 for i in range(20)]


def test_bad_crc_repeated_counter_and_wrong_length_are_rejected_and_counted(codec):
    command = codec.by_name["ValveCommandFrame"]
    inbox = FrameInbox([command])
    good = command.encode({"ValveCommand": 12.5})
    corrupted = bytearray(command.encode({"ValveCommand": 12.5}))
    corrupted[2] ^= 0x01
    assert inbox.accept(command.frame_id, False, good)[1]["ValveCommand"] == pytest.approx(12.5)
    assert inbox.accept(command.frame_id, False, good) is None            # same counter again
    assert inbox.accept(command.frame_id, False, bytes(corrupted)) is None  # bit flip
    assert inbox.accept(command.frame_id, False, good[:3]) is None          # short DLC
    assert inbox.accept(command.frame_id, False, good + b"\x00") is None    # long DLC
    assert inbox.rejected["counter"] == 1 and inbox.rejected["crc"] == 1 and inbox.rejected["length"] == 2
    assert inbox.accepted == 1
    assert inbox.accept(0x7FF, False, good) is None                   # foreign id: not checked
    assert sum(inbox.rejected.values()) == 4 and inbox.foreign == 1


def test_wrong_data_id_fails_crc(codec):
    command, spool = codec.by_name["ValveCommandFrame"], codec.by_name["PlantSpool"]
    payload = command.encode({"ValveCommand": 10.0})
    inbox = FrameInbox([spool])
    # a command payload presented under the spool frame's id (same length, other data id) is rejected
    assert len(payload) == spool.length
    assert inbox.accept(spool.frame_id, False, payload) is None
    assert inbox.rejected["crc"] == 1


def test_lost_frames_are_counted_from_counter_jumps(codec):
    motion = codec.by_name["PlantMotion"]  # 1 ms cycle
    inbox = FrameInbox([motion])
    frames = [motion.encode({"PistonPosition": 0.0, "PistonVelocity": 0.0}) for _ in range(6)]
    for i in (0, 1, 4, 5):  # 2 and 3 are lost: their cycles pass in silence
        assert inbox.accept(motion.frame_id, False, frames[i], 0.5 + i * 1e-3) is not None
    assert inbox.lost == 2 and inbox.no_new_data == 2
    assert inbox.passed == {"initial": 1, "ok": 2, "ok_some_lost": 1}


def test_a_counter_jump_the_silent_cycles_do_not_explain_is_a_wrong_sequence(codec):
    motion = codec.by_name["PlantMotion"]  # E2E_MaxDeltaCounterInit 1: one frame may be lost unseen
    inbox = FrameInbox([motion])
    frames = [motion.encode({"PistonPosition": 0.0, "PistonVelocity": 0.0}) for _ in range(8)]
    for i, t in ((0, 0.0), (2, 1e-3), (5, 2e-3)):  # arriving one cycle apart: counters skipped
        inbox.accept(motion.frame_id, False, frames[i], t)
    assert inbox.passed == {"initial": 1, "ok": 0, "ok_some_lost": 1}
    assert inbox.rejected["wrong_sequence"] == 1 and inbox.lost == 1 and inbox.no_new_data == 0
    again = FrameInbox([motion])
    for i in (0, 2, 5):  # without receive times: no silent cycles either
        again.accept(motion.frame_id, False, frames[i])
    assert again.rejected["wrong_sequence"] == 1


def test_a_29_bit_frame_is_not_the_11_bit_message_of_the_same_number(codec):
    command = codec.by_name["ValveCommandFrame"]
    inbox = FrameInbox([command])
    impostor = command.encode({"ValveCommand": 100.0})  # valid CRC and counter
    assert inbox.accept(command.frame_id, True, impostor) is None
    assert inbox.foreign == 1 and inbox.accepted == 0 and sum(inbox.rejected.values()) == 0
    assert inbox.accept(command.frame_id, False, impostor) is not None
    assert (command.frame_id, True) not in codec.by_id and codec.by_id[command.frame_id, False] is command


def test_worst_case_frame_bits():
    # standard id: 47 + 8n fixed bits incl. 3-bit IFS, worst-case stuffing floor((34 + 8n - 1) / 4)
    assert frame_bits_worst_case(8) == 135
    assert frame_bits_worst_case(0) == 55
    assert frame_bits_worst_case(8, extended_id=True) == 160


def test_1khz_loop_fits_1mbit_with_room(codec):
    _, load_1m = bus_load(codec, 1_000_000)
    _, load_500k = bus_load(codec, 500_000)
    assert load_500k == pytest.approx(2 * load_1m)
    assert load_1m < 0.5
