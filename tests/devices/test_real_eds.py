"""Every real maker's EDS/DCF file on both sides of the bus: emulated with ``--eds`` and driven
by hydrahil's master and by canopen's own ``BaseNode402`` to OPERATION ENABLED, moving the
axis - or refused with one error that names what the file lacks.

The files come from ``../shared/real-devices/eds`` (:mod:`real_files`) and from canopen's
sdist (:mod:`sdist_files`); none is copied into the repository. :data:`EXPECTED` says what
each known file gives; a file not listed there is held to the same rules without it.
"""
from __future__ import annotations

import threading
import time
import uuid
from dataclasses import replace
from pathlib import Path

import canopen
import pytest
from canopen.profiles.p402 import BaseNode402
from real_files import real_files

from hydrahil.devices.cia402 import DriveDevice, build_drive_devices, drive_od
from hydrahil.devices.cia402_master import drive_layout
from hydrahil.devices.eds_check import read_eds
from hydrahil.drives import get_drive
from hydrahil.errors import BusError, EdsError
from hydrahil.lockstep_run import run_canopen
from hydrahil.metrics.report import tracking_summary
from hydrahil.run_spec import LinkSpec, RunSpec
from hydrahil.runtime.inprocess import run_nodes

DRIVE_ID, ENCODER_ID = 32, 33
SPEC = RunSpec(model="pump-cylinder", clock="virtual", duration_s=1.0, reference="step:0.05", law="pid",
               link=LinkSpec(1_000_000), device="cia402")
#: What each known file gives: "runs", or a fragment of the one refusal.
EXPECTED = {
    "elmo_gold_drive.dcf": "runs",
    "elmo_whistle_gold_V002.dcf": "runs",
    "faulhaber_CC_605.3150.51-V-EK-2-60.eds": "0x60FF (target velocity) not PDO-mappable",
    "faulhaber_MCDC-CF_605.3150.73-A-EK-2-60.eds": "0x60FF (target velocity) not PDO-mappable",
    "kacanopen_cia402_sample.eds": "runs",
    "kacanopen_cia406_sample.eds": "0x6040 (control word) as UNSIGNED8, not UNSIGNED16; no 0x6041 (status word); "
                                   "no 0x6060 (modes of operation); no 0x6061 (modes of operation display); "
                                   "no 0x60FF (target velocity); no 0x606C (velocity actual value)",
    "pilz_prbt.dcf": "no 0x6040 (control word); no 0x6041 (status word)",
    "python-canopen_e35_example.eds": "runs",
    "schunk_PRL120.eds": "no 0x60FF (target velocity)",
    "schunk_vector_scanned.eds": "no 0x60FF (target velocity)",
    "systec_IoX1_16DI_8DO.eds": "describes a CiA 401 device (0x1000), not a CiA 402 drive",
    "technosoft_IDM_ISCM_ISD860.eds": "runs",
    "technosoft_iPOS.eds": "runs",
    "yiyou_euservo_V1.4.dcfgen.eds": "describes a CiA 2065 device (0x1000), not a CiA 402 drive",
}
#: ITSE of the loop over a maker's drive against the shipped drive's: the same law on the
#: same plant, the drive's units and PDO layout its own (velocity resolution may differ).
ITSE_RATIO = (0.95, 1.05)


def eds_files() -> list[Path]:
    return real_files("eds", ".eds", ".dcf")


def eds_params(running_only: bool = False) -> list:
    """The real files as test parameters (those :data:`EXPECTED` to run, if ``running_only``);
    where the folder is missing, one parameter that skips with the reason."""
    try:
        files = eds_files()
    except pytest.skip.Exception as exc:
        return [pytest.param(None, marks=pytest.mark.skip(reason=str(exc)))]
    return [pytest.param(p, id=p.name) for p in files if not running_only or EXPECTED.get(p.name, "runs") == "runs"]


def emulated(path: Path) -> bool:
    """Whether the file gives an emulated drive; a refusal is one line naming what is missing."""
    try:
        drive_od(str(path), DRIVE_ID)
    except EdsError as exc:
        text = str(exc)
        assert "\n" not in text and str(path) in text and "0x" in text, text
        expected = EXPECTED.get(path.name)
        assert expected != "runs", f"{path.name} was expected to run: {text}"
        if expected is not None:
            assert expected in text, text
        return False
    assert EXPECTED.get(path.name, "runs") == "runs", f"{path.name} was expected to be refused"
    return True


@pytest.fixture(scope="module")
def shipped_itse() -> float:
    return tracking_summary(run_canopen(SPEC).master, SPEC.duration_s)["itse"]


@pytest.mark.parametrize("path", eds_params())
def test_each_real_file_is_emulated_and_driven_by_hydrahils_master_or_refused(path, shipped_itse):
    if not emulated(path):
        with pytest.raises(EdsError):
            run_canopen(replace(SPEC, eds=str(path)))
        return
    run = run_canopen(replace(SPEC, eds=str(path)))
    master, drive = run.master, run.devices["drive"]
    assert master.fault is None and master.state.name == "RUNNING", master.summary()
    assert list(master.phase_reached) == ["OPERATIONAL", "first complete set of TPDOs", "OPERATION ENABLED"]
    assert master.steps > 900                                  # one law step per SYNC once enabled
    assert drive.profile.state.value == "OPERATION ENABLED" and drive.counts["sdo_aborts"] == 0
    assert drive.profile.mode in (3, 9)                        # a velocity mode its 0x6502 lists
    figures = tracking_summary(master, SPEC.duration_s)
    assert figures["final_error"] == pytest.approx(0.0, abs=2e-3), figures   # the piston went to 50 mm
    ratio = figures["itse"] / shipped_itse
    print(f"{path.name}: ITSE {figures['itse']:.4e} ({ratio:.4f} x shipped), mode {drive.profile.mode}, "
          f"units {drive.units}")
    assert ITSE_RATIO[0] < ratio < ITSE_RATIO[1], ratio


def test_at_least_the_known_drives_run():
    """Six of the real files are drives hydrahil emulates; a change that refuses them all fails here."""
    running = [p.name for p in eds_files() if emulated(p)]
    assert len(running) >= sum(1 for outcome in EXPECTED.values() if outcome == "runs"), running


@pytest.mark.parametrize("path", eds_params(running_only=True))
def test_emulated_drive_answers_as_the_file_says(path):
    """Identity, device type, device name, limits and manufacturer objects over SDO, by canopen's client."""
    made = drive_od(str(path), DRIVE_ID)
    file_od = read_eds(str(path), DRIVE_ID)
    drive = get_drive("pump-cylinder")
    devices = build_drive_devices(drive, drive.make_plant(), DRIVE_ID, od=made.od, record=False)
    channel = f"real-eds-{uuid.uuid4().hex}"
    network = canopen.Network()
    network.connect(interface="virtual", channel=channel, receive_own_messages=False)
    node = network.add_node(canopen.RemoteNode(DRIVE_ID, read_eds(str(path), DRIVE_ID)))
    node.sdo.RESPONSE_TIMEOUT = 5.0
    stop = threading.Event()
    runner = threading.Thread(target=run_nodes, args=(devices, None, "virtual", channel), kwargs={"stop": stop})
    runner.start()
    try:
        deadline = time.monotonic() + 10
        while devices["drive"].nmt_state != "PRE-OPERATIONAL" and time.monotonic() < deadline:
            time.sleep(0.01)
        device_type = file_od[0x1000].value or file_od[0x1000].default
        assert node.sdo[0x1000].raw == (device_type or 0x00020192)
        for sub in (1, 2, 3):
            if 0x1018 in file_od and sub in file_od[0x1018]:
                entry = file_od[0x1018][sub]
                given = entry.value if entry.value is not None else entry.default
                info = (file_od.device_information.vendor_number, file_od.device_information.product_number,
                        file_od.device_information.revision_number)[sub - 1]
                assert node.sdo[0x1018][sub].raw == (given if given is not None else info or 0)
        if 0x1008 in file_od and file_od[0x1008].default:
            assert node.sdo[0x1008].raw == file_od[0x1008].default
        manufacturer = [var for index, entry in file_od.items() if 0x2000 <= index < 0x6000
                        and isinstance(entry, canopen.objectdictionary.ODVariable)
                        for var in [entry] if var.access_type == "rw" and var.data_type in
                        canopen.objectdictionary.INTEGER_TYPES]
        if manufacturer:   # stored, read back as written
            var = manufacturer[0]
            value = var.max if var.max is not None else 1
            node.sdo[var.index].raw = value
            assert node.sdo[var.index].raw == value
            if var.max is not None and var.max < (1 << (len(var) - (var.data_type in canopen.objectdictionary.SIGNED_TYPES))) - 1:
                with pytest.raises(canopen.SdoAbortedError):
                    node.sdo[var.index].raw = var.max + 1   # the file's HighLimit holds
    finally:
        stop.set()
        runner.join()
        network.disconnect()


@pytest.mark.parametrize("path", eds_params(running_only=True))
def test_canopens_base_node_402_enables_the_emulated_drive_and_moves_the_axis(path):
    """canopen's own CiA 402 master, with nothing of hydrahil's: set up from the maker's file,
    it takes the drive to OPERATION ENABLED in a velocity mode the file lists and the piston moves."""
    made = drive_od(str(path), DRIVE_ID)
    drive = get_drive("pump-cylinder")
    devices = build_drive_devices(drive, drive.make_plant(), DRIVE_ID, od=made.od, record=False)
    channel = f"real-402-{uuid.uuid4().hex}"
    network = canopen.Network()
    network.connect(interface="virtual", channel=channel, receive_own_messages=False)
    node = BaseNode402(DRIVE_ID, read_eds(str(path), DRIVE_ID))
    for name in ("TIMEOUT_SWITCH_STATE_FINAL", "TIMEOUT_SWITCH_STATE_SINGLE", "TIMEOUT_CHECK_TPDO"):
        setattr(node, name, 5.0)  # a loaded host; no timing is judged here
    node.sdo.RESPONSE_TIMEOUT = 5.0
    network.add_node(node)
    stop = threading.Event()
    runner = threading.Thread(target=run_nodes, args=(devices, None, "virtual", channel), kwargs={"stop": stop})
    runner.start()
    device: DriveDevice = devices["drive"]
    try:
        deadline = time.monotonic() + 10
        while device.nmt_state != "PRE-OPERATIONAL" and time.monotonic() < deadline:
            time.sleep(0.01)
        node.nmt.state = "PRE-OPERATIONAL"
        file_od = read_eds(str(path), DRIVE_ID)
        for pdos in (node.tpdo, node.rpdo):   # the mappings the file gives, read back by SDO
            pdos.read()
            for number, pdo in pdos.map.items():
                mapping = file_od[pdo.map_array.od.index] if hasattr(pdo, "map_array") else None
                if mapping is None:
                    continue
                count = mapping[0].value if mapping[0].value is not None else mapping[0].default
                assert len(pdo.map) == (count or 0), (number, pdo.map)
        # canopen's own PDO setup: control word and target velocity in, status word and
        # velocity actual out, over as many PDOs as their mapping entries take
        layout = drive_layout(file_od, str(path), [(0x6040, 0), (0x60FF, 0)], [(0x6041, 0), (0x606C, 0)])
        for kind, pdos in (("rpdo", node.rpdo), ("tpdo", node.tpdo)):
            for number, pdo in pdos.map.items():
                pdo.clear()
                pdo.enabled = number in layout[kind]
                if pdo.enabled:
                    objects, pdo.trans_type = layout[kind][number]
                    for index, subindex in objects:
                        pdo.add_variable(index, subindex)
                pdo.save()
        node.setup_402_state_machine(read_pdos=False)
        for index, rpm in ((0x607F, 1500.0), (0x6083, 1e5), (0x6084, 1e5)):   # the file's defaults may be 0
            var = file_od.get(index)
            if var is not None and var.access_type in ("rw", "rww", "wo"):
                node.sdo[index].raw = min(round(rpm / device.units.rpm), var.max or 2**31 - 1)
        node.nmt.state = "OPERATIONAL"
        network.sync.start(0.01)
        for pdo in node.rpdo.map.values():   # every cycle: a drive may watch its RPDOs' event timer (0x1400 sub 5)
            if pdo.enabled:
                pdo.start(0.01)
        mode = next(m for m in ("PROFILED VELOCITY", "CYCLIC SYNCHRONOUS VELOCITY") if node.is_op_mode_supported(m))
        node.op_mode = mode
        assert node.op_mode == mode
        node.state = "OPERATION ENABLED"
        assert device.profile.state.value == "OPERATION ENABLED"
        before = device.plant.state[0]
        target = round(300.0 / device.units.rpm)   # 300 rpm in the drive's own unit
        if 0x60FF in node.rpdo_pointers:   # by its RPDO, which would overwrite an SDO write
            node.rpdo_pointers[0x60FF].raw = target
            if not node.rpdo_pointers[0x60FF].pdo_parent.is_periodic:
                node.rpdo_pointers[0x60FF].pdo_parent.transmit()
        else:
            node.sdo[0x60FF].raw = target
        deadline = time.monotonic() + 10
        while device.plant.state[0] - before < 1e-3 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert device.plant.state[0] - before >= 1e-3, "the piston did not move out 1 mm"
        assert node.sdo[0x606C].raw * device.units.rpm == pytest.approx(300.0, abs=5.0), str(device.summary())
        node.state = "SWITCH ON DISABLED"
        assert device.profile.state.value == "SWITCH ON DISABLED"
    finally:
        network.sync.stop()
        for pdo in node.rpdo.map.values():
            pdo.stop()
        stop.set()
        runner.join()
        network.disconnect()


def test_node_guarding_where_the_drive_has_it():
    """A drive watched by node guarding (0x100C/0x100D) instead of heartbeat: guard requests
    answered every period, the law runs; without requests the drive's life guarding trips."""
    path = next((p for p in eds_files() if p.name == "technosoft_iPOS.eds"), None)
    if path is None:
        pytest.skip("technosoft_iPOS.eds not among the real files")
    run = run_canopen(replace(SPEC, eds=str(path), error_control="guarding"))
    master, drive = run.master, run.devices["drive"]
    assert master.error_control == {DRIVE_ID: "guarding", ENCODER_ID: "heartbeat"}   # the flag is for the drive
    assert master.fault is None and master.steps > 900
    assert drive.counts["guard_requests"] >= 19 and drive.counts["heartbeats"] == 0   # one per 50 ms
    assert drive.counts["life_guarding_events"] == 0


def test_life_guarding_trips_when_the_master_stops_guarding():
    made = drive_od(str(next(p for p in eds_files() if p.name == "technosoft_iPOS.eds")), DRIVE_ID)
    drive = get_drive("pump-cylinder")
    device = build_drive_devices(drive, drive.make_plant(), DRIVE_ID, od=made.od, record=False)["drive"]
    sent = []
    device.start(0.0, sent.append)
    device.set_value(0x100C, 0, 50)
    device.set_value(0x100D, 0, 3)
    import can
    device.on_frame(can.Message(arbitration_id=0x700 + DRIVE_ID, is_remote_frame=True, is_extended_id=False), 0.01)
    device.on_frame(can.Message(arbitration_id=0x700 + DRIVE_ID, is_remote_frame=True, is_extended_id=False), 0.06)
    answers = [m.data[0] for m in sent if m.arbitration_id == 0x700 + DRIVE_ID][1:]   # after the boot-up
    assert answers == [0x7F, 0xFF]                       # PRE-OPERATIONAL, toggle bit alternating
    for k in range(1, 200):
        device.on_tick(0.06 + k * 1e-3)
    assert device.counts["life_guarding_events"] == 1    # 150 ms after the last request, once
    assert any(m.arbitration_id == 0x80 + DRIVE_ID and m.data[:2] == b"\x30\x81" for m in sent)   # EMCY 0x8130


def test_a_drive_that_never_sends_its_tpdos_is_one_phase_error(monkeypatch):
    """Configured, started and OPERATIONAL, the drive sends no TPDO: the master names the phase
    it waited for and what it saw, instead of running on."""
    from hydrahil.devices.slave.pdo import Pdos

    send = Pdos.send
    monkeypatch.setattr(Pdos, "send", lambda self, pdo: None if self.store.local.id == DRIVE_ID else send(self, pdo))
    with pytest.raises(BusError, match=r"CANopen phase first complete set of TPDOs: not reached within 2 s of "
                                       r"OPERATIONAL; last seen: no status word; TPDOs since the last complete "
                                       r"set: (none|encoder TPDO1); waiting for drive TPDO1"):
        run_canopen(replace(SPEC, duration_s=3.0))


def test_canopens_own_example_eds_files(pytestconfig):
    """The EDS files of canopen's sdist: each emulated and driven, or refused in one line."""
    from sdist_files import sdist_files

    folder = sdist_files(pytestconfig, "canopen", canopen.__version__,
                         lambda name: name.lower().endswith((".eds", ".dcf")), lambda name: name.replace("/", "__"))
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in (".eds", ".dcf"))
    assert files, folder
    ran = []
    for path in files:
        if emulated(path):
            run = run_canopen(replace(SPEC, eds=str(path), duration_s=0.5))
            assert run.master.fault is None and run.master.steps > 400, (path.name, run.master.summary())
            ran.append(path.name)
    assert any("e35" in name for name in ran), ran


def test_plant_command_warns_for_what_the_file_leaves_out_and_refuses_in_one_line():
    from test_canopen_cli import assert_one_line_error, hydrahil

    files = {p.name: p for p in eds_files()}
    generic = hydrahil("plant", "--device", "cia402", "--eds", str(files["kacanopen_cia402_sample.eds"]),
                       "-i", "virtual", "-c", f"plant-{uuid.uuid4().hex}", "--duration", "0.2", "--json", "--quiet")
    assert generic.returncode == 0, generic.stderr
    lines = [line for line in generic.stderr.splitlines() if line.strip()]
    assert all(line.startswith("warning:") for line in lines) and len(lines) == 2, lines   # one per value taken
    assert "0x1000 (device type) has 0; the emulated CiA 402 drive answers the profile's 0x00020192" in lines[1]
    assert "0x6502 (Supported Drive Modes) has no default; the emulated CiA 402 drive answers 0x00000104" in lines[0]
    assert_one_line_error(hydrahil("plant", "--device", "cia402", "--eds", str(files["pilz_prbt.dcf"]),
                                   "-i", "virtual", "--duration", "0.2"),
                          "cannot be emulated as a CiA 402 drive: it has no 0x6040 (control word)", 1)


class PressureNode:
    """A :class:`~hydrahil.devices.signal_sources.SignalSource` for a test-written pressure
    transducer: its process value 0x7130 sub 1 (INTEGER16, 0.01 bar) in TPDO1 on every SYNC."""

    profile = 404

    def __init__(self, name, node_id, od, signal):
        self.name, self.node_id, self.od, self.signals = name, node_id, od, (signal,)
        self.tpdos = {1: ([(0x7130, 1)], 1)}

    def configure(self, node):
        pass

    def decode(self, node):
        return {self.signals[0]: node.tpdo[1].map[0].raw * 0.01}


def transducer_eds(serial):
    from test_canopen_real_valve import I16, U8, U16, U32, pdo_records, record, variable

    objects = (variable("1000", "Device type", U32, "ro", "0x00020194")
               + variable("1017", "Producer heartbeat time", U16, "rw", 0)
               + record(0x1018, "Identity", [(0, "Entries", U8, "const", 4), (1, "Vendor", U32, "ro", "0x0000ABCD"),
                                             (2, "Product", U32, "ro", "0x00000404"), (3, "Revision", U32, "ro", 1),
                                             (4, "Serial", U32, "ro", serial)])
               + record(0x7130, "AI process value", [(0, "Entries", U8, "const", 1),
                                                     (1, "AI 1", I16, "ro", 0, 1)]))
    return ("[FileInfo]\nFileName=p404.eds\nEDSVersion=4.0\n\n[DeviceInfo]\nVendorNumber=0x0000ABCD\n"
            "ProductNumber=0x00000404\nNrOfRXPDO=1\nNrOfTXPDO=1\n\n" + objects + pdo_records(0, True)
            + pdo_records(0, False))


def test_pressures_of_other_nodes_feed_a_law_the_makers_drive_alone_cannot(tmp_path):
    """The NDC law needs port pressures a maker's drive does not have: two pressure nodes on the
    bus give them by TPDO (sources of the master), and the loop closes."""
    from hydrahil.controllers import make_law
    from hydrahil.controllers.references import parse_reference
    from hydrahil.devices.canopen_master import CanopenMaster
    from hydrahil.devices.canopen_slave import CanopenSlave
    from hydrahil.devices.cia402_master import Drive402Master
    from hydrahil.devices.config_exchange import DirectExchange
    from hydrahil.errors import ConfigError
    from hydrahil.runtime.lockstep import drive_nodes

    path = str(next(p for p in eds_files() if p.name == "technosoft_iPOS.eds"))
    spec = replace(SPEC, eds=path, law="ndc")
    with pytest.raises(ConfigError, match="law ndc reads PressureA, PressureB, and no node gives them"):
        spec.canopen_master()
    exchange = DirectExchange()
    devices = spec.canopen_devices()
    drive = devices["drive"]

    class Transducer(CanopenSlave):
        def __init__(self, od, node_id, signal):
            super().__init__(od, node_id, 1e-3, f"p-{node_id}")
            self.signal = signal

        def device_tick(self, now):
            signals = drive.sample(now)
            if signals is not None:
                self.set_value(0x7130, 1, round(signals[self.signal] * 100))

    sources, nodes = [], {}
    for name, node_id, signal, serial in (("pressure_a", 40, "PressureA", 1), ("pressure_b", 41, "PressureB", 2)):
        eds = tmp_path / f"{name}.eds"
        eds.write_text(transducer_eds(serial))
        sources.append(PressureNode(name, node_id, read_eds(str(eds), node_id), signal))
        nodes[name] = Transducer(read_eds(str(eds), node_id), node_id, signal)
    taps = exchange.attach({**devices, **nodes})
    law = make_law("ndc", spec.drive, spec.law_cycle_s(), **spec.law_options())
    profile = Drive402Master(DRIVE_ID, ENCODER_ID, eds=path, law=law, sources=sources)
    master = CanopenMaster(spec.drive, profile, law, parse_reference("step:0.05"), exchange)
    drive_nodes({**taps, "controller": master}, spec.link.build(), 1.0)
    assert master.fault is None and master.steps > 900, master.summary()
    assert [name for name in master.nodes] == ["drive", "encoder", "pressure_a", "pressure_b"]
    assert any(line.startswith("pressure_a TPDO1") and "0x7130:01" in line for line in master.pdo_layout())
    assert abs(tracking_summary(master, 1.0)["final_error"]) < 2e-3


def test_a_makers_valve_is_emulated_and_driven_from_its_own_eds(tmp_path):
    """No public CiA 408 valve EDS exists: a maker-style one written in the test (German names,
    its own identity, a manufacturer 0x2101 that is no pressure) is emulated with ``--eds`` and
    driven by hydrahil's master from the same file; without a spool setpoint it is refused."""
    from test_canopen_real_valve import foreign_valve_eds

    path = tmp_path / "ACME_PV408.EDS"
    path.write_text(foreign_valve_eds(), encoding="cp1252")
    spec = RunSpec(device="cia408", clock="virtual", duration_s=1.0, reference="step:0.1",
                   link=LinkSpec(1_000_000), eds=str(path))
    run = run_canopen(spec)
    master, valve = run.master, run.devices["valve"]
    assert master.fault is None and master.steps > 900, master.summary()
    assert list(master.phase_reached) == ["OPERATIONAL", "first complete set of TPDOs", "ACTIVE"]
    assert valve.value(0x2101) == 120 and valve.counts["sdo_aborts"] == 0   # the maker's dither frequency, stored
    assert abs(tracking_summary(master, 1.0)["final_error"]) < 2e-3
    broken = tmp_path / "no_setpoint.eds"
    broken.write_text(foreign_valve_eds(drop=(0x6300, 0x1017)))
    with pytest.raises(EdsError, match=r"cannot be emulated as a CiA 408 valve: it has no 0x6300 \(spool position "
                                       r"setpoint\); no NMT error control \(0x1017 or 0x100C and 0x100D\)"):
        run_canopen(replace(spec, eds=str(broken)))


@pytest.mark.parametrize("phase_timeout, fragment", [
    ("0.3", "error: CANopen phase first complete set of TPDOs: not reached within 0.3 s of OPERATIONAL"),
    ("600", "error: the law never ran: the devices never gave a complete set of signals (reached: OPERATIONAL)"),
])
def test_the_controller_command_never_exits_0_when_the_law_did_not_run(monkeypatch, capsys, phase_timeout,
                                                                      fragment):
    """Against a drive that takes its configuration but sends no TPDO: a phase error, or with
    phases given all the time, the run ends without a law step and says so; exit 1 either way."""
    from hydrahil.cli import main
    from hydrahil.devices.slave.pdo import Pdos

    path = str(next(p for p in eds_files() if p.name == "technosoft_iPOS.eds"))
    send = Pdos.send
    monkeypatch.setattr(Pdos, "send", lambda self, pdo: None if self.store.local.id == DRIVE_ID else send(self, pdo))
    devices, stop = RunSpec(device="cia402", eds=path, record=False).canopen_devices(), threading.Event()
    channel = f"never-ran-{uuid.uuid4().hex}"
    thread = threading.Thread(target=run_nodes, args=(devices, None), kwargs={"channel": channel, "stop": stop})
    thread.start()
    try:
        code = main(["controller", "--device", "cia402", "--eds", path, "--law", "pid", "-i", "virtual", "-c",
                     channel, "--duration", "1.5", "--phase-timeout", phase_timeout, "--heartbeat-ms", "200", "--quiet"])
    finally:
        stop.set()
        thread.join()
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 1 and len(lines) == 1 and lines[0].startswith(fragment), err


def test_the_master_waits_boot_timeout_for_the_boot_ups_and_names_the_silent_node(capsys):
    """No device on the bus: after ``--boot-timeout`` the controller names the first silent node
    and exits 1, in one line."""
    from hydrahil.cli import main

    path = str(next(p for p in eds_files() if p.name == "technosoft_iPOS.eds"))
    started = time.monotonic()
    code = main(["controller", "--device", "cia402", "--eds", path, "--law", "pid", "-i", "virtual", "-c",
                 f"silent-{uuid.uuid4().hex}", "--duration", "1", "--boot-timeout", "0.4", "--quiet"])
    waited = time.monotonic() - started
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert code == 1 and len(lines) == 1, lines
    assert lines[0].startswith(f"error: no boot-up from CANopen node {DRIVE_ID}") and "within 0.4 s" in lines[0], lines
    assert waited >= 0.4, waited
