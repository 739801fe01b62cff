"""The shipped CiA 408 valve EDS: imports cleanly with ``canopen`` and holds the contract's objects."""
from __future__ import annotations

import logging
import warnings
from pathlib import Path

import canopen
import pytest

EDS = Path(__file__).resolve().parents[2] / "hydrahil" / "devices" / "eds" / "cia408_valve.eds"
NODE_ID = 16


@pytest.fixture
def od(caplog):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with caplog.at_level(logging.WARNING):
            od = canopen.import_od(str(EDS), NODE_ID)
    assert not caplog.records, [r.getMessage() for r in caplog.records]
    return od


def test_device_type_is_cia408(od):
    assert od[0x1000].default & 0xFFFF == 408


@pytest.mark.parametrize("index", [0x1000, 0x1001, 0x1003, 0x1005, 0x1008, 0x1009, 0x100A, 0x1014, 0x1016,
                                   0x1017, 0x1018, *range(0x1400, 0x1404), *range(0x1600, 0x1604),
                                   *range(0x1800, 0x1804), *range(0x1A00, 0x1A04), 0x2101, 0x2102, 0x2103,
                                   0x6040, 0x6041, 0x6042, 0x6043, 0x6300, 0x6301, 0x6311, 0x6314, 0x6380,
                                   0x6381])
def test_object_present(od, index):
    assert index in od


def test_device_name_needs_a_segmented_transfer(od):
    assert len(od[0x1008].default.encode()) > 4


def test_cob_ids_follow_the_node_id(od):
    assert od[0x1014].default == 0x80 + NODE_ID
    assert od[0x1400][1].default == 0x200 + NODE_ID
    assert od[0x1800][1].default & 0x7FF == 0x180 + NODE_ID
    assert [od[0x1400 + n][1].default >> 31 for n in range(4)] == [0, 1, 1, 1]   # RPDO1 only valid
    assert [od[0x1800 + n][1].default >> 31 for n in range(4)] == [0, 1, 1, 1]   # TPDO1 only valid


def _mapping(record):
    count = record[0].default
    return [(record[i].default >> 16, (record[i].default >> 8) & 0xFF, record[i].default & 0xFF)
            for i in range(1, count + 1)]


def test_default_pdo_mapping(od):
    assert _mapping(od[0x1600]) == [(0x6040, 0, 16), (0x6300, 0, 16)]
    assert _mapping(od[0x1A00]) == [(0x6041, 0, 16), (0x6301, 0, 16), (0x2101, 0, 16), (0x2102, 0, 16)]
    assert od[0x1800][2].default == 1   # every SYNC


def test_mapped_objects_are_mappable_and_profile_values_are_int16(od):
    for index in (0x6040, 0x6041, 0x6300, 0x6301, 0x6380, 0x6381, 0x2101, 0x2102):
        assert od[index].pdo_mappable, hex(index)
    for index in (0x6042, 0x6043, 0x6311, 0x6314, 0x2103, 0x1017):
        assert not od[index].pdo_mappable, hex(index)
    for index in (0x6300, 0x6301, 0x6311, 0x6314, 0x6380, 0x6381, 0x2101, 0x2102):
        assert od[index].data_type == canopen.objectdictionary.INTEGER16, hex(index)
    assert od[0x6311].default == 16384


def test_names_of_the_contract(od):
    assert od["Port A pressure actual value"].index == 0x2101
    assert od["Port B pressure actual value"].index == 0x2102
    assert od["Control word"].index == 0x6040 and od["Status word"].index == 0x6041


def test_master_reads_the_default_pdo_layout_from_the_eds():
    network = canopen.Network()
    node = network.add_node(NODE_ID, str(EDS))
    node.tpdo.read(from_od=True)
    node.rpdo.read(from_od=True)
    tpdo1, rpdo1 = node.tpdo[1], node.rpdo[1]
    assert (tpdo1.cob_id, tpdo1.enabled, tpdo1.trans_type) == (0x180 + NODE_ID, True, 1)
    assert [v.index for v in tpdo1.map] == [0x6041, 0x6301, 0x2101, 0x2102]
    assert (rpdo1.cob_id, rpdo1.enabled) == (0x200 + NODE_ID, True)
    assert [v.index for v in rpdo1.map] == [0x6040, 0x6300]
