"""The shipped CiA 402 drive EDS: imports cleanly with canopen, holds the profile's objects."""
from __future__ import annotations

import logging
import warnings

import canopen
import pytest

from hydrahil.devices.eds import eds_path

EDS = eds_path("cia402_drive")


@pytest.fixture
def od(caplog):
    with warnings.catch_warnings(), caplog.at_level(logging.WARNING):
        warnings.simplefilter("error")
        od = canopen.import_od(str(EDS), 32)
    assert [r.getMessage() for r in caplog.records] == []
    return od


def test_device_type_is_402(od):
    assert od[0x1000].default & 0xFFFF == 402


@pytest.mark.parametrize("index", [0x1001, 0x1003, 0x1005, 0x1008, 0x1014, 0x1016, 0x1017, 0x1018,
                                   *range(0x1400, 0x1404), *range(0x1600, 0x1604), *range(0x1800, 0x1804),
                                   *range(0x1A00, 0x1A04), 0x603F, 0x6040, 0x6041, 0x605A, 0x6060, 0x6061,
                                   0x6502, 0x60FF, 0x606C, 0x6083, 0x6084, 0x6085, 0x2101, 0x2102])
def test_object_present(od, index):
    assert index in od


def test_default_mapping_and_units(od):
    net = canopen.Network()
    node = canopen.RemoteNode(32, od)
    net.add_node(node)
    node.pdo.read(from_od=True)
    assert [(v.index, v.length) for v in node.rpdo[1]] == [(0x6040, 16), (0x60FF, 32)]
    assert [v.index for v in node.tpdo[1]] == [0x6041, 0x606C, 0x6061]
    assert [v.index for v in node.tpdo[2]] == [0x2101, 0x2102, 0x6078]
    assert node.tpdo[1].trans_type == node.tpdo[2].trans_type == 1
    assert node.rpdo[1].cob_id == 0x220 and node.tpdo[1].cob_id == 0x1A0
    assert not node.rpdo[2].enabled and not node.tpdo[3].enabled
    assert (od[0x606C].unit, od[0x606C].factor) == ("rpm", 0.1) == (od[0x60FF].unit, od[0x60FF].factor)
    assert od[0x6502].default == 0x04 and od[0x6060].default == 3  # profile velocity mode
