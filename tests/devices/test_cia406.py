"""The CiA 406 encoder: its shipped EDS, its values, and its TPDO by event timer or SYNC."""
from __future__ import annotations

import itertools
import logging
import math
import os
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import canopen
import pytest
from canopen import objectdictionary as odt
from test_canopen_slave import SCRIPT, master_and_slave, run_scripted, wait_for

import hydrahil
from hydrahil.devices.canopen_slave import CanopenSlave
from hydrahil.devices.cia406 import EncoderNode
from hydrahil.devices.eds import eds_path, load_eds
from hydrahil.errors import ConfigError

NODE = 17


class Plant:
    """A piston at a settable position and velocity [m, m/s]; ``None`` samples while ``silent``."""

    def __init__(self, position=0.1234567, velocity=-0.05):
        self.position, self.velocity, self.silent = position, velocity, False

    def __call__(self, now):
        if self.silent:
            return None
        return {"PistonPosition": self.position, "PistonVelocity": self.velocity, "PressureA": 50.0}


def test_shipped_eds_imports_cleanly_with_the_profile_objects(caplog):
    with caplog.at_level(logging.DEBUG, logger="canopen"):
        od = canopen.import_od(str(eds_path("cia406_encoder")), NODE)
    assert [r for r in caplog.records if r.levelno >= logging.WARNING] == []
    assert od[0x1000].default & 0xFFFF == 406 and od[0x1000].default >> 16 == 8   # absolute linear
    assert len(od[0x1008].default) > 4 and od[0x1008].data_type == odt.VISIBLE_STRING
    assert [od[0x1018][k].data_type for k in range(1, 5)] == [odt.UNSIGNED32] * 4
    assert od[0x1800][1].default == 0x180 + NODE and od[0x1800][2].default == 254
    assert [od[0x1A00][k].default for k in range(3)] == [2, 0x60040020, 0x60300110]
    position, speed = od[0x6004], od[0x6030][1]
    assert (position.data_type, position.access_type, position.pdo_mappable) == (odt.UNSIGNED32, "ro", True)
    assert (speed.data_type, speed.pdo_mappable) == (odt.INTEGER16, True)
    assert od[0x6005][1].default == 1000


def test_unknown_eds_and_node_ids_are_config_errors():
    with pytest.raises(ConfigError, match=r"unknown EDS 'cia999'.*cia406_encoder"):
        load_eds("cia999")
    with pytest.raises(ConfigError, match="unknown EDS"):
        eds_path("../eds/cia406_encoder")
    with pytest.raises(ConfigError, match="out of range"):
        load_eds("cia406_encoder", 128)
    with pytest.raises(ConfigError, match="resolved for node ID 3"):
        CanopenSlave(load_eds("cia406_encoder", 3), 4, 0.001)


def test_shipped_eds_loads_from_a_zipped_package(tmp_path):
    package = Path(hydrahil.__file__).parent
    archive = tmp_path / "hydrahil.zip"
    with zipfile.ZipFile(archive, "w") as zipped:
        for path in package.rglob("*"):
            if path.is_file() and "__pycache__" not in path.parts:
                zipped.write(path, path.relative_to(package.parent))
    code = ("import hydrahil.devices.eds as e; od = e.load_eds('cia406_encoder', 9); "
            f"print(e.__file__.startswith({str(archive)!r}), hex(od[0x1800][1].default))")
    out = subprocess.run([sys.executable, "-c", code], env={**os.environ, "PYTHONPATH": str(archive)},
                         cwd=tmp_path, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "0x189"]


def test_master_reads_position_and_speed_from_the_event_driven_tpdo():
    plant = Plant()
    encoder = EncoderNode(plant, NODE, 0.002)
    with master_and_slave(encoder, canopen.import_od(str(eds_path("cia406_encoder")), NODE)) as (_, node, frames):
        assert node.sdo[0x1800][5].raw == 2      # the event timer is the encoder's cycle [ms]
        node.tpdo.read()
        node.nmt.state = "OPERATIONAL"
        tpdo = node.tpdo[1]
        assert tpdo.wait_for_reception(1.0) is not None
        assert [var.raw for var in tpdo] == [123457, -500]   # 1 um steps, 0.1 mm/s
        node.sdo[0x6005][1].raw = 10_000                    # 10 um steps
        wait_for(lambda: node.sdo[0x6004].raw == 12346)
        node.sdo[0x6003].raw = 1000                         # preset: the position reads 1000 here
        wait_for(lambda: node.sdo[0x6004].raw == 1000)
        plant.position += 0.001
        wait_for(lambda: node.sdo[0x6004].raw == 1100)
        wait_for(lambda: bytes(frames.with_id(0x180 + NODE)[-1].data) == struct.pack("<Lh", 1100, -500))


def test_invalid_samples_keep_the_last_values():
    plant = Plant(position=0.5, velocity=0.01)
    encoder = EncoderNode(plant, NODE, 0.001)
    encoder.start(0.0, lambda msg: None)
    encoder.on_tick(0.001)
    plant.position = math.nan
    encoder.on_tick(0.002)
    plant.silent = True
    encoder.on_tick(0.003)
    assert encoder.value(0x6004) == 500_000 and encoder.value(0x6030, 1) == 100
    assert encoder.summary()["invalid_samples"] == 1


def test_out_of_range_samples_saturate():
    encoder = EncoderNode(Plant(position=-0.01, velocity=10.0), NODE, 0.001)
    encoder.start(0.0, lambda msg: None)
    encoder.on_tick(0.001)
    assert encoder.value(0x6004) == 0 and encoder.value(0x6030, 1) == 2**15 - 1


def _sdo_write(index, subindex, raw: bytes):
    command = 0x23 | (4 - len(raw)) << 2
    return bytes([command]) + struct.pack("<HB", index, subindex) + raw.ljust(4, b"\x00")


def test_lockstep_event_timer_is_the_cycle_and_a_master_can_map_it_to_sync():
    tpdo = 0x180 + NODE
    script = [(0.010, 0x000, bytes([0x01, NODE]))]
    _, _, sent = run_scripted(script, 0.05, EncoderNode(Plant(), NODE, 0.002))
    times = [t for t, i, _ in sent if i == tpdo]
    assert len(times) == 20 and {round(b - a, 6) for a, b in itertools.pairwise(times)} == {0.002}
    assert {d for t, i, d in sent if i == tpdo} == {struct.pack("<Lh", 123457, -500)}
    sync_script = [(0.005, 0x600 + NODE, _sdo_write(0x1800, 2, b"\x01")), *script,
                   *((0.021 + 0.005 * k, 0x080, b"") for k in range(4))]
    _, _, sent = run_scripted(sync_script, 0.05, EncoderNode(Plant(), NODE, 0.002))
    times = [t for t, i, _ in sent if i == tpdo]
    assert len(times) == 4 and {round(b - a, 6) for a, b in itertools.pairwise(times)} == {0.005}


def test_lockstep_runs_of_a_moving_encoder_are_identical():
    def moving(now):
        return {"PistonPosition": 0.05 + 0.02 * math.sin(40 * now), "PistonVelocity": 0.8 * math.cos(40 * now)}

    script = [(t, i if i != 0x605 else 0x600 + NODE, d) for t, i, d in SCRIPT if i in (0x000, 0x080, 0x605)]
    script = [(t, i, bytes([d[0], NODE]) if i == 0 and d[1] else d) for t, i, d in script]
    _, frames, sent = run_scripted(script, 0.2, EncoderNode(moving, NODE, 0.001))
    _, again, _ = run_scripted(script, 0.2, EncoderNode(moving, NODE, 0.001))
    assert frames == again
    positions = {struct.unpack_from("<L", d)[0] for _, i, d in sent if i == 0x180 + NODE}
    assert len(positions) > 20   # it moved, from one TPDO to the next (every 5 ms, as SCRIPT maps it)
