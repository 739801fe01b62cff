"""The DBC meets the CAN-matrix contract; broken or incomplete matrices are refused."""
import warnings

import cantools
import pytest

from hydrahil.drives import VALVE_CYLINDER
from hydrahil.errors import DbcError
from hydrahil.matrix.codec import MatrixCodec
from hydrahil.nodes.factory import load_matrix

TEXT = VALVE_CYLINDER.dbc.read_text()


def _variant(tmp_path, old, new, name="variant.dbc"):
    assert old in TEXT
    path = tmp_path / name
    path.write_text(TEXT.replace(old, new))
    return path


def test_dbc_loads_strict_without_warnings_and_round_trips(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        db = cantools.database.load_file(str(VALVE_CYLINDER.dbc), strict=True)
    again = tmp_path / "again.dbc"
    again.write_text(db.as_dbc_string())
    db2 = cantools.database.load_file(str(again), strict=True)
    assert [m.name for m in db.messages] == [m.name for m in db2.messages]
    for m1, m2 in zip(db.messages, db2.messages, strict=False):
        assert m1.cycle_time == m2.cycle_time
        assert m1.dbc.attributes["E2E_DataID"].value == m2.dbc.attributes["E2E_DataID"].value
        assert [(s.name, s.start, s.length, s.scale, s.unit) for s in m1.signals] == \
               [(s.name, s.start, s.length, s.scale, s.unit) for s in m2.signals]


def test_contract_signals_units_resolution_and_cycle_times():
    codec = load_matrix(VALVE_CYLINDER)
    sensors = [codec.by_name[n] for n in VALVE_CYLINDER.sensor_messages]
    assert all(c.cycle_s == pytest.approx(1e-3) for c in sensors)  # sensors at 1 ms
    assert codec.by_name["ValveCommandFrame"].signal_names == ("ValveCommand",)
    ids = {c.data_id for c in codec.by_name.values()}
    assert len(ids) == len(codec.by_name)  # one data ID per message


def test_missing_contract_signal_is_refused(tmp_path):
    path = _variant(tmp_path, " SG_ PressureB : 40|16@1+ (0.01,0) [0|600] \"bar\" Controller\n", "")
    with pytest.raises(DbcError, match="PressureB"):
        load_matrix(VALVE_CYLINDER, path)


def test_coarse_resolution_is_refused(tmp_path):
    path = _variant(tmp_path, "PistonPosition : 24|20@1+ (1e-06,0)", "PistonPosition : 24|20@1+ (1e-05,0)")
    with pytest.raises(DbcError, match="resolution"):
        load_matrix(VALVE_CYLINDER, path)


def test_wrong_unit_is_refused(tmp_path):
    path = _variant(tmp_path, '[0|600] "bar" Controller\n SG_ PressureB', '[0|600] "Pa" Controller\n SG_ PressureB')
    with pytest.raises(DbcError, match="unit"):
        load_matrix(VALVE_CYLINDER, path)


def test_command_sharing_its_message_is_refused(tmp_path):
    path = _variant(tmp_path, ' SG_ ValveCommand : 24|16@1- (0.01,0) [-100|100] "%" Plant\n',
                    ' SG_ ValveCommand : 24|16@1- (0.01,0) [-100|100] "%" Plant\n'
                    ' SG_ Enable : 40|1@1+ (1,0) [0|1] "" Plant\n')
    path.write_text(path.read_text().replace("ValveCommandFrame: 5", "ValveCommandFrame: 6"))
    with pytest.raises(DbcError, match="alone"):
        load_matrix(VALVE_CYLINDER, path)


def test_message_without_data_id_is_refused(tmp_path):
    path = _variant(tmp_path, 'BA_ "E2E_DataID" BO_ 257 33;\n', "")
    # the attribute default (0) still applies: remove the default too to make it absent
    text = path.read_text().replace('BA_DEF_DEF_ "E2E_DataID" 0;\n', "")
    text = text.replace('BA_DEF_ BO_ "E2E_DataID" INT 0 255;\n', "")
    path.write_text(text)
    with pytest.raises(DbcError, match="E2E_DataID"):
        MatrixCodec(path)


def test_missing_and_broken_files_give_one_line_errors(tmp_path):
    with pytest.raises(DbcError, match="not found"):
        MatrixCodec(tmp_path / "nope.dbc")
    broken = tmp_path / "broken.dbc"
    broken.write_text("BO_ this is not a dbc\n")
    with pytest.raises(DbcError, match="cannot load") as info:
        MatrixCodec(broken)
    assert "\n" not in str(info.value)


def _without_status_cycle_times(tmp_path):
    """The shipped matrix with the 10 ms status cycles given only as the DBC default."""
    path = _variant(tmp_path, 'BA_DEF_DEF_ "GenMsgCycleTime" 0;', 'BA_DEF_DEF_ "GenMsgCycleTime" 10;')
    text = path.read_text()
    for frame_id in (384, 385):
        line = f'BA_ "GenMsgCycleTime" BO_ {frame_id} 10;\n'
        assert line in text
        text = text.replace(line, "")
    path.write_text(text)
    return path


def test_a_cycle_time_given_only_as_the_dbc_default_is_the_cycle_time(tmp_path):
    from hydrahil.bus.busload import bus_load

    shipped = load_matrix(VALVE_CYLINDER)
    defaulted = load_matrix(VALVE_CYLINDER, _without_status_cycle_times(tmp_path))
    assert defaulted.by_name["PlantStatus"].cycle_s == defaulted.by_name["ControllerStatus"].cycle_s == 0.01
    assert {c.name: c.cycle_s for c in defaulted.by_name.values()} == {c.name: c.cycle_s for c in shipped.by_name.values()}
    assert bus_load(defaulted, 1_000_000)[1] == pytest.approx(0.497)  # 0.470 when the default was read as 0


def test_status_frames_follow_a_default_cycle_time_in_a_run(tmp_path):
    from faults_harness import FrameList

    from hydrahil.bus.link import CanLink
    from hydrahil.nodes.factory import build_controller_node, build_plant_node
    from hydrahil.runtime.lockstep import drive_nodes

    dbc = _without_status_cycle_times(tmp_path)
    nodes = {"plant": build_plant_node(dbc=dbc, record=False),
             "controller": build_controller_node(dbc=dbc, record=False)}
    frames = FrameList()
    drive_nodes(nodes, CanLink(1_000_000, seed=1), 0.5, logger=frames)
    sent = [m.arbitration_id for m in frames.frames]
    assert sent.count(0x180) == sent.count(0x181) == 50 and sent.count(0x100) >= 499  # not 499 each


def test_e2e_attributes_fall_back_to_the_dbc_defaults_then_to_the_code_defaults(tmp_path):
    from hydrahil.matrix.e2e import MAX_DELTA_COUNTER_INIT

    path = _variant(tmp_path, 'BA_ "E2E_DataID" BO_ 384 48;\n', 'BA_ "E2E_MaxDeltaCounterInit" BO_ 128 3;\n')
    path.write_text(path.read_text().replace('BA_DEF_DEF_ "E2E_DataID" 0;', 'BA_DEF_DEF_ "E2E_DataID" 99;'))
    codec = MatrixCodec(path)
    assert codec.by_name["PlantStatus"].data_id == 99 and codec.by_name["PlantMotion"].data_id == 32
    # profile 5 (command, sensors): MaxDeltaCounter is the profile-2 first window, MaxDeltaCounterInit + 1
    assert codec.by_name["ValveCommandFrame"].receiver().max_delta_counter_init == 3 + 1   # the message's value
    assert codec.by_name["PlantMotion"].receiver().max_delta_counter_init == 1 + 1         # the DBC's default
    assert codec.by_name["PlantStatus"].receiver().max_delta_counter_init == 1             # profile 2
    bare = _variant(tmp_path, 'BA_DEF_ BO_ "E2E_MaxDeltaCounterInit" INT 0 15;\n', "", name="bare.dbc")
    bare.write_text(bare.read_text().replace('BA_DEF_DEF_ "E2E_MaxDeltaCounterInit" 1;\n', ""))
    assert MatrixCodec(bare).by_name["PlantStatus"].receiver().max_delta_counter_init == MAX_DELTA_COUNTER_INIT
    assert MatrixCodec(bare).by_name["PlantMotion"].receiver().max_delta_counter_init == MAX_DELTA_COUNTER_INIT + 1


def test_a_counter_window_that_is_no_counter_step_is_refused(tmp_path):
    path = _variant(tmp_path, 'BA_DEF_ BO_ "E2E_MaxDeltaCounterInit" INT 0 15;', 'BA_DEF_ BO_ "E2E_MaxDeltaCounterInit" INT 0 99;')
    path.write_text(path.read_text().replace('BA_DEF_DEF_ "E2E_MaxDeltaCounterInit" 1;', 'BA_DEF_DEF_ "E2E_MaxDeltaCounterInit" 16;'))
    with pytest.raises(DbcError, match="E2E_MaxDeltaCounterInit 16"):
        MatrixCodec(path)


def test_status_counts_saturate_where_every_dbc_signal_ends():
    from hydrahil.drives import DBC_DIR
    from hydrahil.matrix.e2e import REJECTED_COUNT_LIMIT, SHORT_COUNT_LIMIT

    limits = {"RejectedCrc": REJECTED_COUNT_LIMIT, "RejectedCounter": REJECTED_COUNT_LIMIT,
              "RejectedLength": SHORT_COUNT_LIMIT, "Overruns": SHORT_COUNT_LIMIT}
    found = []
    for path in sorted(DBC_DIR.glob("*.dbc")):
        for message in cantools.database.load_file(str(path), strict=True).messages:
            for signal in message.signals:
                if signal.name in limits:
                    assert not signal.is_signed and signal.scale == 1 and signal.offset == 0, signal
                    assert (1 << signal.length) - 1 == limits[signal.name], (path.name, message.name, signal.name)
                    found.append(signal.name)
    assert sorted(set(found)) == sorted(limits) and len(found) >= 4 * 6
