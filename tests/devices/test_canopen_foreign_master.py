"""hydrahil's CiA 408 valve and its CiA 406 encoder driven by a master nobody on the team wrote.

``tests/canopen_only_master.py`` knows nothing but ``canopen``, python-can and the two
EDS files hydrahil ships; here it runs in this process, the valve-cylinder's CANopen
nodes in threads of their own on a python-can ``virtual`` bus (real time). What it saw
(one JSON summary) is checked item by item against CiA 301, CiA 408 and the EDS:
:func:`assert_master_saw_a_cia408_valve` is shared with the ``udp_multicast`` and the
vcan0 tests, which run the same master and ``hydrahil plant --device cia408`` as two
processes.
"""
from __future__ import annotations

import ast
import itertools
import json
import os
import sys
import threading
import time
from pathlib import Path

import canopen
import pytest

TESTS = Path(__file__).resolve().parents[1]
MASTER = TESTS / "canopen_only_master.py"
EDS_DIR = TESTS.parent / "hydrahil" / "devices" / "eds"
VALVE_EDS, ENCODER_EDS = EDS_DIR / "cia408_valve.eds", EDS_DIR / "cia406_encoder.eds"
NODE_ID, ENCODER_NODE_ID = 16, 17
#: 0x2103, the valve's command timeout [ms] (manufacturer object of its EDS; default 50 ms):
#: long enough that a Python master stalled by a busy host does not trip it while it
#: sends its RPDOs, short enough for a quick test of the EMCY it raises.
COMMAND_TIMEOUT_MS = 500
#: EMCY code of the command timeout (the EDS's comment on 0x2103).
COMMAND_TIMEOUT_EMCY = 0x8250
#: Increments of the encoder's 0x6004: 1000 nm = 1 um each (0x6005 sub 1 default).
INCREMENTS_PER_M = 1e6
_channels = itertools.count()


def master_args(interface: str, channel: str, *extra: str, command_timeout_ms: int = COMMAND_TIMEOUT_MS,
                node_id: int = NODE_ID, encoder_node_id: int = ENCODER_NODE_ID) -> list[str]:
    """The foreign master's command line for the valve at ``node_id`` on ``interface``/``channel``."""
    return ["-i", interface, "-c", channel, "--node-id", str(node_id), "--encoder-node-id", str(encoder_node_id),
            "--eds", str(VALVE_EDS), "--encoder-eds", str(ENCODER_EDS),
            "--set", f"0x2103={command_timeout_ms}", *extra]


def mapping(entries) -> list[tuple[int, int, int]]:
    return [tuple(e) for e in entries]


def assert_master_saw_a_cia408_valve(s: dict, period_range: tuple[float, float] = (0.8, 1.2),
                                     command_timeout_ms: int = COMMAND_TIMEOUT_MS, emcy_late_s: float = 1.0,
                                     node_id: int = NODE_ID, encoder_node_id: int = ENCODER_NODE_ID) -> None:
    """Every item of the foreign master's summary ``s``, against CiA 301/408/406 and the EDS.

    ``period_range`` bounds the medians of the heartbeat and event-timer periods (factors of
    the configured ones);
    ``emcy_late_s`` [s] how much later than 0x2103 after the last RPDO the EMCY may come.
    """
    valve_od = canopen.import_od(str(VALVE_EDS), node_id)
    encoder_od = canopen.import_od(str(ENCODER_EDS), encoder_node_id)
    assert (s["node_id"], s["encoder_node_id"]) == (node_id, encoder_node_id), s
    assert s["errors"] == [], s["errors"]     # no phase ended in an exception

    # Boot-up of both nodes, heard before anything was asked of them.
    assert s["boot_up"] == {"valve": True, "encoder": True, "after_reset_node": False}, s["boot_up"]

    # Identity over SDO, as the EDS declares it; 0x1008 needs a segmented upload.
    for label, od in (("valve", valve_od), ("encoder", encoder_od)):
        ident = s["identity"][label]
        assert ident["device_type"] == od[0x1000].default, ident
        assert ident["device_name"] == od[0x1008].default and ident["device_name_bytes"] > 4, ident
        assert [ident[k] for k in ("vendor_id", "product_code", "revision", "serial")] == \
               [od[0x1018][sub].default for sub in (1, 2, 3, 4)], ident
    assert s["identity"]["valve"]["profile"] == 408 and s["identity"]["encoder"]["profile"] == 406

    # Heartbeat producer on both, consumer (the master's node 1) on the valve.
    hb = s["heartbeat_config"]
    assert hb["valve_readback"] == hb["encoder_readback"] == hb["producer_ms"], hb
    assert hb["consumer"] >> 16 == 1, hb

    # PDOs as found: the EDS's defaults (RPDO1 control word + setpoint, TPDO1 on every SYNC).
    found = s["pdo"]["as_found"]
    assert mapping(found["valve_rpdo1"]["map"]) == [(0x6040, 0, 16), (0x6300, 0, 16)], found
    assert found["valve_rpdo1"]["cob_id"] == 0x200 + node_id
    assert mapping(found["valve_tpdo1"]["map"]) == [(0x6041, 0, 16), (0x6301, 0, 16), (0x2101, 0, 16),
                                                    (0x2102, 0, 16)], found
    assert found["valve_tpdo1"]["cob_id"] == 0x180 + node_id and found["valve_tpdo1"]["trans_type"] == 1
    assert {k for k in found if k.startswith("valve_")} == {"valve_rpdo1", "valve_tpdo1"}, found  # the rest disabled
    enc = found["encoder_tpdo1"]
    assert enc["cob_id"] == 0x180 + encoder_node_id and (0x6004, 0, 32) in mapping(enc["map"]), enc
    assert enc["trans_type"] >= 254 and enc["event_timer"] == 1, enc   # asynchronous, every 1 ms
    assert s["pdo"]["device_mode"] == 1 and s["pdo"]["control_mode"] == 1, s["pdo"]
    assert s["pdo"]["written"] == {"0x2103:0": command_timeout_ms}, s["pdo"]

    # NMT start; the device state machine starts in INIT.
    assert s["nmt_start"] == {"valve": "OPERATIONAL", "encoder": "OPERATIONAL",
                              "initial_status_word": s["nmt_start"]["initial_status_word"],
                              "initial_state": "INIT"}, s["nmt_start"]

    # SYNC: one TPDO1 from each node per SYNC; heartbeat and event timer at their periods.
    sync = s["sync"]
    assert sync["syncs"] >= 20 and 0.9 * sync["syncs"] <= sync["tpdo1"] <= sync["syncs"], sync
    assert 0.9 * sync["syncs"] <= sync["encoder_tpdo1"] <= sync["syncs"], sync
    low, high = period_range
    for key, period_ms in (("valve_heartbeat", hb["producer_ms"]), ("encoder_heartbeat", hb["producer_ms"]),
                           ("tpdo2_event", s["pdo"]["mapped"]["valve_tpdo2"]["event_timer_ms"])):
        assert sync[key]["n"] >= 3, sync
        assert low * period_ms <= sync[key]["median_ms"] <= high * period_ms, (key, sync)

    # The CiA 408 state machine by control word, each state in the status word's RMHD bits;
    # the spool closed in DISABLED, at the hold setpoint in HOLD, at 0x6300 in ACTIVE.
    st = s["states"]
    assert st["disabled"]["status_word"] & 0xF == 0b1001 and st["disabled"]["spool"] == pytest.approx(0, abs=164)
    hold = s["pdo"]["hold_setpoint"]
    assert st["hold"]["status_word"] & 0xF == 0b1011 and st["hold"]["spool"] == pytest.approx(hold, abs=164), st
    assert st["active"]["status_word"] & 0xF == 0b1111, st
    assert st["active"]["spool"] == pytest.approx(1638, abs=164) and st["active"]["spool_sdo"] == pytest.approx(
        1638, abs=164), st
    # 10 % of the rated opening for a few tenths of a second: the piston travels centimetres.
    assert st["encoder"]["moved"] > 0.01 * INCREMENTS_PER_M, st["encoder"]
    assert st["encoder"]["tpdo_position"] is not None

    # Command timeout: EMCY 0x8250, not before the timeout; a fault state closes the spool;
    # ACTIVE without a fault reset is refused; a rising reset bit leaves the fault.
    ct = s["command_timeout"]
    assert ct["code"] == COMMAND_TIMEOUT_EMCY and ct["register"] & 0x01, ct   # error register: generic error bit
    # The timeout is a time [ms], however many of its ticks a busy host let the device keep.
    assert 0.9 * command_timeout_ms * 1e-3 <= ct["emcy_after_s"] <= command_timeout_ms * 1e-3 + emcy_late_s, ct
    assert ct["fault_state"] in ("FAULT_HOLD", "FAULT_DISABLED") and ct["fault_spool"] == pytest.approx(0, abs=164), ct
    assert ct["forbidden"]["from"] == ct["fault_state"] and ct["forbidden"]["to"] == ct["fault_state"], ct
    assert ct["reset"]["state"] == "DISABLED" and ct["reset"]["error_reset_emcy"], ct
    # Error register 0x1001 (generic + communication) and history 0x1003 while the fault lasts.
    assert ct["error_register"] == ct["register"] and ct["error_history"][0] & 0xFFFF == COMMAND_TIMEOUT_EMCY, ct
    assert ct["reset"]["error_register"] == 0, ct

    # The valve's heartbeat consumer: this master's heartbeat stops in ACTIVE -> EMCY 0x8130
    # after the consumer time, a fault state; an RPDO shorter than its mapping -> EMCY 0x8210,
    # not applied.
    sup = s["supervision"]
    # Counted from the last heartbeat, up to one heartbeat period before the master stopped.
    consumer_s, period_s = (hb["consumer"] & 0xFFFF) * 1e-3, hb["producer_ms"] * 1e-3
    assert consumer_s - 2 * period_s <= sup["heartbeat_lost"]["emcy_after_s"] <= consumer_s + emcy_late_s, sup
    assert sup["heartbeat_lost"]["state"] in ("FAULT_HOLD", "FAULT_DISABLED"), sup
    assert sup["heartbeat_lost"]["reset"] == "DISABLED", sup
    assert sup["short_rpdo"] == {"emcy": True, "state_before": "DISABLED", "state_after": "DISABLED"}, sup
    codes = [e["code"] for e in s["emcys"]]
    assert codes == ["0x8250", "0x0000", "0x8130", "0x0000", "0x8210"], s["emcys"]

    # NMT STOPPED: heartbeat only; PRE-OPERATIONAL: SDO but no PDO.
    assert s["nmt"]["STOPPED"] == {"heartbeat": "STOPPED", "tpdo1_during_syncs": 0, "sdo": "no answer"}, s["nmt"]
    assert s["nmt"]["PRE-OPERATIONAL"] == {"heartbeat": "PRE-OPERATIONAL", "tpdo1_during_syncs": 0,
                                           "sdo": "answered"}, s["nmt"]

    # Bad SDO requests: CiA 301 abort codes; truncated frames do not stop the server.
    assert s["bad_sdo"]["codes"] == {"no_object": "0x06020000", "no_subindex": "0x06090011",
                                     "read_only": "0x06010002", "wrong_length": "0x06070010",
                                     "unknown_command": "0x05040001", "toggle_bit": "0x05030000",
                                     "value_too_high": "0x06090031", "value_too_low": "0x06090032",
                                     "history_nonzero": "0x06090030", "valid_cob_id_change": "0x06090030",
                                     "not_mappable": "0x06040041", "pdo_too_long": "0x06040042"}, s["bad_sdo"]
    assert s["bad_sdo"]["device_type_after"] == valve_od[0x1000].default, s["bad_sdo"]
    assert s["bad_sdo"]["segmented_download"] == -500 and s["bad_sdo"]["history_after_clear"] == 0, s["bad_sdo"]

    # Reset communication: 0x1017 back to its default, 0x6314 kept; reset node: both defaults.
    r = s["resets"]
    assert r["defaults"] == {"heartbeat_ms": valve_od[0x1017].default, "hold_setpoint": valve_od[0x6314].default}
    assert r["reset_communication"]["boot_up"] and r["reset_node"]["boot_up"], r
    assert r["reset_communication"]["heartbeat_ms"] == r["reset_node"]["heartbeat_ms"] == valve_od[0x1017].default
    assert r["reset_communication"]["hold_setpoint"] == hold != valve_od[0x6314].default, r
    assert r["reset_node"]["hold_setpoint"] == valve_od[0x6314].default, r
    assert r["reset_node"]["status_word"] & 0xF == 0b1000, r
    shipped_tpdo2 = [valve_od[0x1801][1].default, valve_od[0x1801][5].default, valve_od[0x1A01][0].default]
    assert r["reset_communication"]["tpdo2"] == r["reset_node"]["tpdo2"] == shipped_tpdo2, r
    assert r["heartbeats_with_0x1017_0"] == 0, r
    # And every check the master made itself.
    assert s["failed"] == [], s["failed"]


def assert_devices_counted(devices: dict, node_id: int = NODE_ID, encoder_node_id: int = ENCODER_NODE_ID) -> None:
    """The devices' own summaries (name -> summary) after the foreign master's run: the twelve
    bad SDO requests aborted, the two truncated ones and the short RPDO counted as malformed,
    the five EMCYs (command timeout, heartbeat lost, short RPDO, two error resets), the
    forbidden control word refused."""
    valve, encoder = devices["valve"], devices["encoder"]
    assert (valve["node_id"], encoder["node_id"]) == (node_id, encoder_node_id), devices
    assert valve["sdo_aborts"] == 12 and valve["malformed"] == 3, valve
    assert valve["emcy"] == 5 and valve["emcy_by_fault"] == {"command_timeout": 1}, valve
    assert valve["heartbeats_lost"] == 1, valve
    assert valve["control_words_refused"] >= 1 and valve["fault"] is None, valve
    assert valve["boot_ups"] == 3 and encoder["boot_ups"] == 1, devices   # power-on, reset communication, reset node
    assert encoder["sdo_aborts"] == 0 and encoder["malformed"] == 0 and encoder["emcy"] == 0, encoder


def imported_roots(path: Path) -> set[str]:
    """Top-level names of every module the file ``path`` imports."""
    roots = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            roots |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"relative import in {path.name}"
            roots.add(node.module.split(".")[0])
        elif isinstance(node, ast.Name):
            assert node.id != "__import__", f"__import__ in {path.name}"
    return roots


def test_the_master_imports_only_canopen_python_can_and_the_standard_library():
    roots = imported_roots(MASTER)
    foreign = roots - set(sys.stdlib_module_names) - {"__future__"}
    assert foreign == {"canopen", "can"}, foreign
    assert "importlib" not in roots and "runpy" not in roots


def run_master_beside_the_devices(capsys, devices: dict, *extra: str) -> tuple[int, dict, dict]:
    """The foreign master in this thread, ``devices`` on a fresh ``virtual`` channel in another.

    The devices start once the master listens, so it hears their boot-ups. Returns the
    master's exit code, its summary and the devices' tick statistics.
    """
    import canopen_only_master

    from hydrahil.runtime.inprocess import run_nodes

    channel = f"foreign-master-{os.getpid()}-{next(_channels)}"
    stop, results = threading.Event(), {}

    def devices_thread():
        try:
            results["stats"] = run_nodes(devices, None, "virtual", channel, stop=stop)
        except BaseException as exc:  # surfaced below
            results["error"] = exc

    thread = threading.Thread(target=devices_thread, name="cia408-devices")
    try:
        code = canopen_only_master.main(master_args("virtual", channel, *extra), on_ready=thread.start)
    finally:
        stop.set()
        if thread.ident is not None:
            thread.join(timeout=30)
    assert "error" not in results, results
    out = capsys.readouterr().out
    return code, json.loads(out.strip().splitlines()[-1]), results["stats"]


def test_foreign_master_drives_the_cia408_valve_and_reads_its_encoder(capsys):
    from hydrahil.run_spec import RunSpec

    devices = RunSpec(device="cia408", node_id=NODE_ID, encoder_node_id=ENCODER_NODE_ID).canopen_devices()
    code, seen, stats = run_master_beside_the_devices(capsys, devices)
    assert_master_saw_a_cia408_valve(seen)
    assert code == 0
    assert list(devices) == ["valve", "encoder"]
    assert_devices_counted({name: node.summary() for name, node in devices.items()})
    assert all(stats[name].ticks > 0 for name in devices), stats


class SlowTicks:
    """``node`` with every tick ``extra_s`` [s] longer (a sleep): a host that leaves it only
    some of its deadlines, which the real-time loop then skips and counts."""

    def __init__(self, node, extra_s: float):
        self._node, self._extra_s = node, extra_s

    def __getattr__(self, name):
        return getattr(self._node, name)

    def on_tick(self, now: float) -> None:
        self._node.on_tick(now)
        time.sleep(self._extra_s)


def test_the_command_timeout_is_a_time_when_the_valve_loses_ticks(capsys):
    """The valve keeps about one 1 ms deadline in five; 0x2103 still means milliseconds."""
    from hydrahil.run_spec import RunSpec

    devices = RunSpec(device="cia408", node_id=NODE_ID, encoder_node_id=ENCODER_NODE_ID).canopen_devices()
    slow = {"valve": SlowTicks(devices["valve"], 4e-3), "encoder": devices["encoder"]}
    code, seen, stats = run_master_beside_the_devices(capsys, slow)
    kept = stats["valve"].ticks / (stats["valve"].ticks + stats["valve"].skipped)
    assert kept < 0.5, kept
    assert_master_saw_a_cia408_valve(seen)
    assert code == 0
