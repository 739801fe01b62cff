"""The emulated machine in lockstep at 250 kbit/s: sections move the hydraulics, the bus reports them,
DM1 by BAM, Commanded Address, command timeout, the pump's limits and faults."""
import can
import cantools
import pytest

from hydrahil.bus import j1939_diagnostics as dm
from hydrahil.bus.j1939 import J1939Id, make_id
from hydrahil.bus.j1939_ecu import PGN_COMMANDED_ADDRESS
from hydrahil.bus.link import CanLink
from hydrahil.devices import aux_valve as av
from hydrahil.devices import pump_controller as pc
from hydrahil.errors import ConfigError
from hydrahil.machine.emulator import build_machine_emulator
from hydrahil.machine.emulator_commander import SectionCommander
from hydrahil.runtime.lockstep import drive_nodes

DB = cantools.database.load_file(str(av.DBC), strict=True)
START = {"boom": 0.5, "arm": 0.5, "bucket": 0.4}
TP_CM, TP_DT, BAM = 0xEC00, 0xEB00, 32


def _decoded(commander, name):
    message = DB.get_message_by_name(name)
    pgn, source = (message.frame_id >> 8) & 0x3FFFF, message.frame_id & 0xFF
    return [(m.time, message.decode(m.data, decode_choices=False)) for m in commander.from_source(pgn, source)]


def _run(emulator, commander, duration):
    frames = []

    class Recorder(can.Listener):
        def on_message_received(self, msg):
            frames.append(msg)

    drive_nodes({**emulator.nodes, "controller": commander}, CanLink(250_000), duration, logger=Recorder())
    return frames


class Recording:
    """Wraps a section's flow model: every reading it gives, with the plant's section status at that instant."""

    def __init__(self, flow):
        self.flow, self.readings = flow, []

    def __call__(self, command, floating, now):
        reading = self.flow(command, floating, now)
        self.readings.append((now, reading, self.flow.status(self.flow.hydraulics.flows())))
        return reading


def test_boom_follows_its_section_and_the_bus_reports_the_flows_of_section_status():
    emulator = build_machine_emulator("excavator", positions=START)
    recording = emulator.valves[0].flow = Recording(emulator.flows[0])
    commander = SectionCommander([(0.1, 0, 60.0), (1.1, 0, -40.0), (2.1, 0, 0.0)])
    _run(emulator, commander, 2.6)
    positions = _decoded(commander, "POS00")
    at = {round(t, 1): v["Position"] for t, v in positions}
    assert at[1.1] > 0.5 + 0.08 and at[2.1] < at[1.1] - 0.05            # up at +60 %, down at -40 %
    boom = emulator.plant.params.function("boom")
    rise = (at[1.1] - at[0.3]) / 0.8                                       # the speed 60 % of its rated flow gives
    assert rise == pytest.approx(0.6 * boom.flow_a / boom.area_a, rel=0.15)
    assert abs(at[2.6] - at[2.3]) < 5e-3                                   # blocked: it holds (oil spring)
    by_time = {round(now, 6): (reading, status) for now, reading, status in recording.readings}
    measured = _decoded(commander, "AV00MF")
    assert len(measured) >= 20
    for t, values in measured:
        sent_at = max(k for k in by_time if k <= t)             # the valve's tick that sent it
        reading, status = by_time[sent_at]
        rated = boom.flow_a if status.flow >= 0 else boom.flow_b
        assert reading.extend_flow_percent == pytest.approx(100 * status.flow / rated)
        assert abs(values["ExtendPortMeasuredFlow"] - reading.extend_flow_percent) <= 0.5 + 1e-9   # 1 %/bit
        assert abs(values["ExtendPortPressure"] - status.pressure_a / 1e3) <= 2.5 + 1e-9          # 5 kPa/bit
    mid_extend = next(v for t, v in measured if t > 0.8)
    assert mid_extend["ExtendPortMeasuredFlow"] == pytest.approx(60, abs=3)


def test_dm1_with_two_active_dtcs_goes_out_by_bam():
    emulator = build_machine_emulator("excavator", faults=["stuck-spool:boom", "leaking-compensator:0"])
    frames = _run(emulator, SectionCommander([], keep=False), 1.5)
    ids = [(J1939Id.parse(f.arbitration_id), f) for f in frames if f.is_extended_id]
    announce = [(i, f) for i, f in ids if i.source == 0x70 and i.pgn == TP_CM and f.data[0] == BAM]
    assert announce
    _, cm = announce[0]
    size, packets = cm.data[1] | cm.data[2] << 8, cm.data[3]
    assert int.from_bytes(bytes(cm.data[5:8]), "little") == dm.PGN_DM1 and size == 2 + 4 * 2 and packets == 2
    after = [f for i, f in ids if i.source == 0x70 and i.pgn == TP_DT and f.timestamp > cm.timestamp][:packets]
    assert [f.data[0] for f in after] == [1, 2]
    payload = b"".join(bytes(f.data[1:8]) for f in after)[:size]
    assert payload[0] & 0x0C == 0x04                                          # amber warning lamp on
    dtcs = {(payload[k] | payload[k + 1] << 8 | (payload[k + 2] >> 5) << 16, payload[k + 2] & 0x1F)
            for k in range(2, size, 4)}
    flow_spn = dm.section_spn(0, "flow")
    assert dtcs == {(flow_spn, 7), (flow_spn, 16)}                            # stuck spool, flow above normal
    assert emulator.valves[0].dm1_sent >= 2


class Mover(SectionCommander):
    """Commands the arm, and at ``at`` moves valve section 1 by Commanded Address."""

    def __init__(self, script, name, to, at):
        super().__init__(script)
        self.name, self.to, self.at, self.moved = name, to, at, False

    def device_tick(self, now):
        super().device_tick(now)
        if not self.moved and now >= self.at:
            self.moved = self.send_pg(PGN_COMMANDED_ADDRESS, self.name.to_bytes() + bytes([self.to]), now)


def test_commanded_address_moves_a_section_that_still_moves_its_function():
    emulator = build_machine_emulator("excavator", positions=START)
    valve = emulator.valves[1]
    commander = Mover([(0.1, 1, 50.0)], valve.claim.name, 0x91, at=0.5)
    _run(emulator, commander, 2.0)
    assert valve.address == 0x91 and valve.moves and 0.5 < valve.moves[0][0] < 0.8
    sources = {m.source for m in commander.heard if m.pgn == av.PGN_ESTIMATED + 1 and m.time > 1.0}
    assert sources == {0x91}
    assert emulator.plant.sensors()["ArmPosition"] > 0.5 + 0.2                 # still extending at 50 %
    assert valve.timeouts == 0


class Injector(SectionCommander):
    """Injects ``fault`` into the emulator at ``at``."""

    def __init__(self, script, emulator, fault, at):
        super().__init__(script)
        self.emulator, self.fault, self.at, self.done = emulator, fault, at, False

    def device_tick(self, now):
        super().device_tick(now)
        if not self.done and now >= self.at:
            self.done = bool(self.emulator.inject(self.fault))


def test_section_timeout_and_lost_command_take_the_fail_safe_and_hold_the_load():
    emulator = build_machine_emulator("excavator", positions=START)
    commander = Injector([(0.1, 0, 50.0), (1.0, 0, None), (0.1, 1, 50.0)], emulator, "lost-command:arm", at=1.0)
    _run(emulator, commander, 2.5)
    for section in (0, 1):
        valve = emulator.valves[section]
        assert valve.latched and valve.timeouts == 1
        estimated = _decoded(commander, f"AV{section:02d}EF")
        assert estimated[-1][1]["ExitReasonCode"] == av.REMOTE_COMMAND_TIMEOUT
        assert estimated[-1][1]["ValveState"] == av.BLOCK
        dm1 = [dm.parse_dm(m.data)[1] for m in commander.from_source(dm.PGN_DM1, 0x70 + section)]
        assert [d.key for d in dm1[-1]] == [dm.section_spn_fmi(section, dm.COMMAND_TIMEOUT_DTC)]
        position = [v["Position"] for t, v in _decoded(commander, f"POS{section:02d}") if t > 1.8]
        assert max(position) - min(position) < 2e-2      # blocked: it holds, rocking +-5 mm on its oil spring
    assert emulator.valves[1].commands_lost > 0 and emulator.valves[0].commands_lost == 0


def test_all_four_full_saturate_the_pump_and_share_its_flow():
    emulator = build_machine_emulator("excavator", positions=START)
    commander = SectionCommander([(0.1, n, 100.0) for n in range(4)])
    _run(emulator, commander, 1.0)
    pumps = [v for t, v in _decoded(commander, "PUMPS") if t > 0.6]
    max_flow = emulator.plant.params.pump.max_flow * 6e4
    assert all(v["FlowLimited"] == 1 for v in pumps)
    assert all(v["PumpFlow"] == pytest.approx(max_flow, rel=0.05) for v in pumps)
    shares = []
    for n in range(4):
        estimated = [v for t, v in _decoded(commander, f"AV{n:02d}EF") if t > 0.6]
        assert all(v["LimitStatus"] == av.LIMITED_HIGH for v in estimated)
        shares.append(_decoded(commander, f"AV{n:02d}MF")[-1][1]["ExtendPortMeasuredFlow"])
    demand = sum(f.flow_a for f in emulator.plant.params.functions) * 6e4
    assert all(share == pytest.approx(100 * max_flow / demand, abs=8) for share in shares)   # flow sharing


def test_pumpc_lowers_the_cut_off_and_pump_at_limit_cuts_the_flow():
    emulator = build_machine_emulator("excavator", positions=START)
    commander = SectionCommander([(0.1, 0, 100.0)], pump_limits=(150.0, 100.0))
    _run(emulator, commander, 1.0)
    assert emulator.pump.limits_taken >= 8 and emulator.pump.cutoff_pa == pytest.approx(150e5)
    limited = [v for t, v in _decoded(commander, "PUMPS") if t > 0.5]
    mean = sum(v["PumpPressure"] for v in limited) / len(limited)
    assert mean == pytest.approx(150.0, abs=8.0) and max(v["PumpPressure"] for v in limited) < 175.0
    assert sum(v["PressureLimited"] for v in limited) > len(limited) / 2

    emulator = build_machine_emulator("excavator", positions=START, faults=["pump-at-limit"])
    commander = SectionCommander([(0.1, n, 100.0) for n in range(4)])
    _run(emulator, commander, 1.2)
    flows = [v["PumpFlow"] for t, v in _decoded(commander, "PUMPS") if t > 0.7]
    max_flow = emulator.plant.params.pump.max_flow * 6e4                      # the cut pump's
    own = build_machine_emulator("excavator").plant.params.pump.max_flow * 6e4
    assert max_flow == pytest.approx(own * pc.AT_LIMIT_FLOW_FRACTION)
    assert all(f == pytest.approx(max_flow, rel=0.05) for f in flows)
    dm1 = [dm.parse_dm(m.data)[1] for m in commander.from_source(dm.PGN_DM1, pc.ADDRESS)]
    assert [d.key for d in dm1[-1]] == [pc.PUMP_FLOW_DTC]


class FakePump:
    def __init__(self):
        self.limits = []

    def pump_reading(self):
        return pc.PumpReading(200e5, 170e5, 5e-3, 0.75, False, False)

    def set_limits(self, cutoff_pa, flow_fraction):
        self.limits.append((cutoff_pa, flow_fraction))


def test_pump_limits_lapse_when_pumpc_stops_and_values_above_its_own_leave_them():
    pump = FakePump()
    node = pc.PumpControllerNode(pump)
    node.start(0.0, lambda msg: None)
    layout = node.limits_layout

    def pumpc(cutoff_raw, flow_raw, t):
        data = layout.pack({"PressureCutOff": cutoff_raw, "FlowLimit": flow_raw})
        node.on_frame(can.Message(arbitration_id=make_id(3, pc.PGN_PUMP_LIMITS, 0x27), data=data,
                                  is_extended_id=True), t)

    node.on_tick(0.01)
    pumpc(20000, 600, 0.05)                         # 200 bar, 60 %
    node.on_tick(0.06)
    pumpc(0xFFFF, 1023, 0.15)                       # not available: its own
    node.on_tick(0.16)
    node.on_tick(0.40)
    node.on_tick(0.50)                              # 350 ms since the last PUMPC
    assert pump.limits == [(None, 1.0), (pytest.approx(200e5), 0.6), (None, 1.0)]
    assert node.limits_taken == 2 and node.limits_lapsed == 1


def test_bad_faults_are_refused_with_one_line():
    for fault, words in (("sticky:boom", "no machine fault"), ("stuck-spool", "needs its section"),
                         ("stuck-spool:dipper", "no function"), ("pump-at-limit:boom", "the pump's"),
                         ("lost-command:7", "no section 7")):
        with pytest.raises(ConfigError, match=words):
            build_machine_emulator("excavator", faults=[fault])
    with pytest.raises(ConfigError, match="no machine preset"):
        build_machine_emulator("bulldozer")
