"""hydrahil's master with a valve's own EDS (``--eds``): a foreign-style valve (other names and
identity, no port pressures, two TPDOs) configured and driven in lockstep; EDS files that
are missing, damaged, mislabelled or lack what the master or the law needs are refused
before any frame, in one ``error:`` line."""
import os
import subprocess
import sys
from dataclasses import replace

import pytest

from hydrahil.devices.canopen_master import MasterState
from hydrahil.devices.canopen_slave import CanopenSlave
from hydrahil.devices.cia406 import EncoderNode
from hydrahil.devices.config_exchange import DirectExchange
from hydrahil.devices.eds_check import read_eds
from hydrahil.drives import VALVE_CYLINDER
from hydrahil.errors import BusError, ConfigError, EdsError
from hydrahil.metrics.report import tracking_summary
from hydrahil.run_spec import LinkSpec, RunSpec
from hydrahil.runtime.lockstep import drive_nodes

U8, I8, I16, U16, U32, TEXT = 0x5, 0x2, 0x3, 0x6, 0x7, 0x9
VALVE, ENCODER = 16, 17
VENDOR, PRODUCT = 0x000004D2, 0x00A40801


def variable(section, name, data_type, access, default, mappable=0):
    return (f"[{section}]\nParameterName={name}\nObjectType=0x7\nDataType=0x{data_type:04X}\n"
            f"AccessType={access}\nDefaultValue={default}\nPDOMapping={mappable}\n\n")


def record(index, name, entries):
    """An EDS record: ``entries`` are (subindex, name, data type, access, default)."""
    head = f"[{index:04X}]\nParameterName={name}\nObjectType=0x9\nSubNumber={len(entries)}\n\n"
    return head + "".join(variable(f"{index:04X}sub{sub}", *entry) for sub, *entry in entries)


def pdo_records(number, rpdo):
    comm, mapping = (0x1400, 0x1600) if rpdo else (0x1800, 0x1A00)
    cob = (0x200 if rpdo else 0x180) + 0x100 * number
    kind = "Empfangs" if rpdo else "Sende"
    return (record(comm + number, f"{kind}-PDO {number + 1} Kommunikation",
                   [(0, "Anzahl", U8, "const", 5), (1, "COB-ID", U32, "rw", f"$NODEID+0x{cob:X}"),
                    (2, "Uebertragungsart", U8, "rw", 0xFF), (3, "Sperrzeit", U16, "rw", 0),
                    (5, "Ereignis-Timer", U16, "rw", 0)])
            + record(mapping + number, f"{kind}-PDO {number + 1} Abbildung",
                     [(0, "Anzahl", U8, "rw", 0), *((k, f"Objekt {k}", U32, "rw", 0) for k in range(1, 5))]))


def foreign_valve_eds(drop=(), device_type=0x00020198, spool_type=I16, status_mappable=1, tpdos=2):
    """A CiA 408 valve's EDS as its maker might write it: German names, its own identity, a
    manufacturer object 0x2101 that is no pressure, no 0x6381, two RPDOs and ``tpdos`` TPDOs."""
    objects = {
        0x1000: variable("1000", "Geraetetyp", U32, "ro", f"0x{device_type:08X}"),
        0x1001: variable("1001", "Fehlerregister", U8, "ro", 0, 1),
        0x1008: variable("1008", "Herstellergeraetename", TEXT, "const", "PV-408"),
        0x1017: variable("1017", "Heartbeat-Erzeugerzeit", U16, "rw", 0),
        0x1018: record(0x1018, "Identitaet", [(0, "Anzahl", U8, "const", 4),
                                              (1, "Hersteller-ID", U32, "ro", f"0x{VENDOR:08X}"),
                                              (2, "Produktcode", U32, "ro", f"0x{PRODUCT:08X}"),
                                              (3, "Revision", U32, "ro", "0x00020003"),
                                              (4, "Seriennummer", U32, "ro", "0x00000815")]),
        0x2101: variable("2101", "Ditherfrequenz", U16, "rw", 120),
        0x6040: variable("6040", "Steuerwort", U16, "rw", 0, 1),
        0x6041: variable("6041", "Statuswort", U16, "ro", 0, status_mappable),
        0x6042: variable("6042", "Betriebsart", I8, "rw", 1),
        0x6043: variable("6043", "Regelungsart", I8, "rw", 1),
        0x6300: variable("6300", "Sollwert Schieberposition", spool_type, "rw", 0, 1),
        0x6301: variable("6301", "Istwert Schieberposition", I16, "ro", 0, 1),
        0x6311: variable("6311", "Referenzwert Schieberposition", I16, "const", 16384),
    }
    pdos = "".join(pdo_records(n, rpdo=True) for n in range(2)) + "".join(pdo_records(n, False) for n in range(tpdos))
    body = "".join(text for index, text in sorted(objects.items()) if index not in drop)
    return ("[FileInfo]\nFileName=acme_pv408.eds\nFileVersion=2\nEDSVersion=4.0\nCreatedBy=ACME Hydraulik\n\n"
            f"[DeviceInfo]\nVendorName=ACME Hydraulik GmbH\nVendorNumber=0x{VENDOR:08X}\n"
            f"ProductName=PV-408 Proportionalventil\nProductNumber=0x{PRODUCT:08X}\nRevisionNumber=0x00020003\n"
            f"NrOfRXPDO=2\nNrOfTXPDO={tpdos}\nSimpleBootUpSlave=1\nGranularity=8\n\n" + body + pdos)


class ForeignValve(CanopenSlave):
    """A CanopenSlave with the foreign EDS: a plain CiA 408 state walk (status D H M R = the
    control word's, R set), the spool follows 0x6300 in ACTIVE only; it moves the valve-cylinder."""

    def __init__(self, od, node_id):
        super().__init__(od, node_id, 1e-3, "acme valve")
        self.plant = VALVE_CYLINDER.make_plant()
        self.last = None

    def device_tick(self, now):
        if self.last is not None:
            self.plant.advance(now - self.last)
        self.last = now
        word = self.value(0x6040) & 0b0111
        status = 0b1000 | (word if word in (0b000, 0b001, 0b011, 0b111) else 0)
        setpoint = self.value(0x6300) if status == 0b1111 else 0
        self.plant.apply_command({"ValveCommand": 100.0 * setpoint / 16384})
        self.set_value(0x6301, 0, round(self.plant.sensors()["SpoolPosition"] / 100.0 * 16384))
        self.set_value(0x6041, 0, status)

    def sample(self, now):
        return self.plant.sensors()


@pytest.fixture()
def foreign_eds(tmp_path):
    path = tmp_path / "ACME_PV408.EDS"
    path.write_text(foreign_valve_eds(), encoding="ascii")
    return str(path)


def foreign_devices(eds):
    valve = ForeignValve(read_eds(eds, VALVE), VALVE)
    return {"valve": valve, "encoder": EncoderNode(valve.sample, ENCODER, 1e-3, name="encoder")}


def spec(eds, **fields):
    return RunSpec(device="cia408", clock="virtual", duration_s=1.0, reference="step:0.1",
                   link=LinkSpec(1_000_000), eds=eds, **fields)


def test_the_master_configures_and_drives_a_foreign_valve_from_its_own_eds(foreign_eds):
    exchange = DirectExchange()
    devices = exchange.attach(foreign_devices(foreign_eds))
    master = spec(foreign_eds).canopen_master(exchange)
    drive_nodes({**devices, "controller": master}, spec(foreign_eds).link.build(), 1.0)
    valve = devices["valve"]
    assert master.state is MasterState.RUNNING and master.fault_reactions == 0, master.reactions
    assert master.pdo_layout() == ["valve RPDO1 0x210 type 255: 0x6040:00, 0x6300:00",
                                   "valve TPDO1 0x190 type 1: 0x6041:00, 0x6301:00",   # no pressures
                                   "encoder TPDO1 0x191 type 1: 0x6004:00, 0x6030:01"]
    assert valve.value(0x6042) == 1 and valve.value(0x6043) == 2 and valve.value(0x1017) == 50
    assert valve.value(0x2101) == 120                       # the maker's dither frequency left alone
    assert valve.value(0x1A01) == 0 and valve.value(0x1801, 1) >> 31 == 1   # TPDO2 disabled
    assert valve.value(0x6041) == 0b1111                    # ACTIVE
    assert abs(tracking_summary(master, horizon_s=1.0)["final_error"]) < 2e-3
    assert valve.plant.sensors()["PistonPosition"] == pytest.approx(0.1, abs=2e-3)


def test_a_law_that_needs_pressure_is_refused_naming_the_object(foreign_eds, tmp_path):
    with pytest.raises(ConfigError, match=r"law robust-pi-printed reads LoadPressure, and .*ACME_PV408.EDS has no "
                                          r"object 0x6381 \(pressure actual value\) or 0x2101 / 0x2102"):
        spec(foreign_eds, law="robust-pi-printed").canopen_master()
    with_load = tmp_path / "with_load.eds"   # with 0x6381 the same law runs on the load pressure
    with_load.write_text(foreign_valve_eds().replace(
        "[6040]", variable("6381", "Istwert Druck", I16, "ro", 0, 1) + "[6040]"))
    master = spec(str(with_load), law="robust-pi-printed").canopen_master()
    assert master.profile.pressure == "load"


@pytest.mark.parametrize("change, error, fragment", [
    (dict(drop=(0x6300,)), EdsError, "it has no 0x6300 (spool position setpoint)"),
    (dict(drop=(0x6041, 0x1017)), EdsError, "no 0x6041 (status word); no 0x1017 (producer heartbeat time)"),
    (dict(spool_type=U16), EdsError, "0x6300 (spool position setpoint) as UNSIGNED16, not INTEGER16"),
    (dict(status_mappable=0), EdsError, "0x6041 (status word) not PDO-mappable"),
    (dict(device_type=0x00080196), EdsError, "describes a CiA 406 device (0x1000), not the CiA 408 valve"),
    (dict(tpdos=0), EdsError, "has no TPDO (communication 0x1800, mapping 0x1A00)"),
])
def test_an_eds_without_what_the_master_needs_is_refused(tmp_path, change, error, fragment):
    path = tmp_path / "valve.eds"
    path.write_text(foreign_valve_eds(**change))
    with pytest.raises(error) as caught:
        spec(str(path)).canopen_master()
    assert fragment in str(caught.value) and str(path) in str(caught.value)


def test_an_eds_of_another_device_is_found_out_by_its_identity(foreign_eds):
    """The foreign EDS against hydrahil's own emulated valve: vendor ID and product code differ."""
    run_spec = spec(foreign_eds)
    exchange = DirectExchange()
    taps = exchange.attach(replace(run_spec, eds=None).canopen_devices())   # hydrahil's own valve
    master = run_spec.canopen_master(exchange)
    for tap in taps.values():
        tap.start(0.0, lambda msg: None)
    with pytest.raises(BusError, match=f"node 16 has vendor ID 0x00000000, and {foreign_eds} describes "
                                       f"0x{VENDOR:08X}: the EDS is not that device's"):
        master.start(0.0, lambda msg: None)


def hydrahil(*args):
    env = {**os.environ, "COLUMNS": "400"}
    return subprocess.run([sys.executable, "-m", "hydrahil", *args], capture_output=True, text=True,
                          timeout=120, env=env)


def controller(*args):
    return hydrahil("controller", "--device", "cia408", "-i", "virtual", "--duration", "0.1", *args)


def assert_one_line_error(result, fragment, code):
    assert result.returncode == code, (result.returncode, result.stderr)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in result.stderr, result.stderr
    assert fragment in lines[0], lines[0]


def test_bad_eds_files_on_the_command_line_are_one_error_line(tmp_path):
    damaged = tmp_path / "damaged.eds"
    damaged.write_text(foreign_valve_eds()[:1500] + "\n[6040\nParameterName=Steuer")
    truncated = tmp_path / "truncated.eds"
    truncated.write_text(foreign_valve_eds().replace("DataType=0x0006\n", "DataType=0xZZ\n", 1))
    binary = tmp_path / "binary.eds"
    binary.write_bytes(bytes(range(256)) * 4)
    empty = tmp_path / "empty.eds"
    empty.write_text("")
    mislabelled = tmp_path / "encoder_as_valve.eds"
    from hydrahil.devices.eds import eds_path
    mislabelled.write_bytes(eds_path("cia406_encoder").read_bytes())
    assert_one_line_error(controller("--eds", str(tmp_path / "none.eds")), "No such file or directory", 1)
    assert_one_line_error(controller("--eds", str(tmp_path)), f"EDS {tmp_path}:", 1)
    assert_one_line_error(controller("--eds", str(damaged)), f"EDS {damaged}: does not import as an EDS", 1)
    assert_one_line_error(controller("--eds", str(truncated)), f"EDS {truncated}: does not import as an EDS", 1)
    assert_one_line_error(controller("--eds", str(binary)), f"EDS {binary}: does not import as an EDS", 1)
    assert_one_line_error(controller("--eds", str(empty)), f"{empty} is no valve the master can drive", 1)
    assert_one_line_error(controller("--eds", str(mislabelled)), "describes a CiA 406 device (0x1000), not the "
                                                                 "CiA 408 valve", 1)
    assert_one_line_error(controller("--encoder-eds", str(eds_path("cia408_valve"))),
                          "describes a CiA 408 device (0x1000), not the CiA 406 encoder", 1)


def test_eds_options_fit_the_device_and_the_law(foreign_eds):
    assert_one_line_error(hydrahil("controller", "--eds", foreign_eds, "--duration", "0.1"),
                          "--eds describes a CANopen device or its encoder: give --device cia408 or cia402", 2)
    assert_one_line_error(hydrahil("controller", "--device", "cia402", "--encoder-eds", foreign_eds),
                          "describes a CiA 408 device (0x1000), not the CiA 406 encoder", 1)
    assert_one_line_error(controller("--eds", foreign_eds, "--law", "robust-pi-printed"),
                          "law robust-pi-printed reads LoadPressure", 2)
    assert "--eds FILE" in hydrahil("controller", "--help").stdout


def test_manufacturer_objects_count_as_port_pressures_only_when_named_so(tmp_path):
    from hydrahil.devices.cia408_master import pressure_source

    def od_with(name_a, name_b):
        path = tmp_path / "ports.eds"
        path.write_text(foreign_valve_eds(drop=(0x2101,)).replace(
            "[6040]", variable("2101", name_a, I16, "ro", 0, 1) + variable("2102", name_b, I16, "ro", 0, 1) + "[6040]"))
        return read_eds(str(path), VALVE)
    assert pressure_source(od_with("Port A pressure", "Port B pressure"), ports_first=True) == "ports"
    assert pressure_source(od_with("Rampenzeit auf", "Rampenzeit ab"), ports_first=True) is None


def test_the_readme_names_every_object_the_master_checks():
    from pathlib import Path

    from hydrahil.devices import cia408_master as m
    readme = " ".join((Path(__file__).resolve().parents[2] / "README.md").read_text().split())
    start = readme.index("Before any frame is sent the master checks")
    checks = readme[start:readme.index("tests/devices/test_canopen_real_valve.py", start)]
    for need in (*m.VALVE_COMMANDS, *m.VALVE_ACTUALS, *m.VALVE_SETTINGS, *m.ENCODER_POSITION, m.ENCODER_SPEED,
                 *m.PORT_PRESSURES, m.LOAD_PRESSURE_NEED, m.SPOOL_REFERENCE_NEED, m.MEASURING_STEP_NEED):
        assert f"0x{need.index:04X}" in checks, need
