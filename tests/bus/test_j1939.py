"""The J1939 matrix at 250 kbit/s: contract, identifiers, bus load, closed loop, address claim.

The address-claim contention runs against the ``can-j1939`` package (an independent
J1939-81 implementation) on python-can's in-process bus, in real time: the package
runs on wall-clock timers (0.5 s before its first claim, 250 ms veto).
"""
import itertools
import os
import time

import can
import pytest

from hydrahil.bus import j1939
from hydrahil.bus.busload import bus_load
from hydrahil.bus.j1939 import ClaimingNode, ClaimState, J1939Id, Name
from hydrahil.bus.link import CanLink
from hydrahil.bus.transport import open_bus
from hydrahil.drives import DBC_DIR, VALVE_CYLINDER, get_drive
from hydrahil.jit import resolve_kernels
from hydrahil.matrix.codec import MatrixCodec
from hydrahil.matrix.contract import check_contract
from hydrahil.metrics import performance
from hydrahil.nodes.factory import build_controller_node, build_plant_node
from hydrahil.runtime.lockstep import drive_nodes
from hydrahil.runtime.realtime import run_realtime

DBC = DBC_DIR / "valve_cylinder_j1939.dbc"
PLANT_SA, CONTROLLER_SA = 0x30, 0x27
#: message -> (priority, PGN, source address, destination address) as the DBC declares them
DECLARED = {"ValveCommandFrame": (3, 0xEF00, CONTROLLER_SA, PLANT_SA),
            "PlantMotion": (3, 0xFF10, PLANT_SA, 0xFF),
            "PlantPressure": (3, 0xFF11, PLANT_SA, 0xFF),
            "PlantSpool": (3, 0xFF12, PLANT_SA, 0xFF),
            "PlantStatus": (6, 0xFF20, PLANT_SA, 0xFF),
            "ControllerStatus": (6, 0xFF21, CONTROLLER_SA, 0xFF)}
_channels = itertools.count()


def test_j1939_matrix_meets_the_valve_cylinder_contract_with_declared_identifiers():
    codec = MatrixCodec(DBC)   # strict cantools load; a warning would be an error
    check_contract(codec, VALVE_CYLINDER.contract, VALVE_CYLINDER.exclusive)
    assert get_drive("valve-cylinder-j1939").dbc == DBC
    for name, (priority, pgn, source, destination) in DECLARED.items():
        message = codec.by_name[name]
        assert message.is_extended_id and message.message.protocol == "j1939"
        assert J1939Id.parse(message.frame_id) == J1939Id(priority, pgn, source, destination)
        assert j1939.make_id(priority, pgn, source, destination) == message.frame_id
    for native in MatrixCodec(VALVE_CYLINDER.dbc).by_name.values():  # same E2E data IDs and layout
        assert codec.by_name[native.name].data_id == native.data_id
        assert codec.by_name[native.name].signal_names == native.signal_names


def test_j1939_matrix_fits_250_kbit_with_margin_where_the_native_one_does_not():
    _, j1939_load = bus_load(MatrixCodec(DBC), 250_000)
    _, native_load = bus_load(MatrixCodec(VALVE_CYLINDER.dbc), 250_000)
    assert 0.50 < j1939_load < 0.60      # 58.3 % worst case: 4 ms cycles, 29-bit IDs, E2E profile 5
    assert native_load > 1.5             # 199 %: the 1 kHz matrix does not fit


def _recorded_frames():
    frames = []

    class Recorder(can.Listener):
        def on_message_received(self, msg):
            frames.append(msg)

    return frames, Recorder()


def test_lockstep_at_250_kbit_claims_addresses_then_tracks_the_step():
    plant = build_plant_node("valve-cylinder-j1939")
    controller = build_controller_node("valve-cylinder-j1939")
    assert controller.law.cycle_s == pytest.approx(0.004)   # robust-pi designed for the 4 ms cycle
    frames, recorder = _recorded_frames()
    link = CanLink(250_000)
    drive_nodes({"plant": j1939.claiming(plant), "controller": j1939.claiming(controller)}, link, 1.5,
                 logger=recorder)
    t, x = controller.trace.time, controller.trace["PistonPosition"]
    assert performance.settling_time(t, x, 0.1) < 0.4
    assert abs(0.1 - x[-1]) < 5e-6
    assert plant.inbox.accepted > 300 and controller.inbox.accepted > 700
    assert all(f.is_extended_id for f in frames)
    ids = [J1939Id.parse(f.arbitration_id) for f in frames]
    sent = {(i.pgn, i.source) for i in ids}
    assert sent == {(pgn, source) for _, pgn, source, _ in DECLARED.values()} | {
        (j1939.PGN_ADDRESS_CLAIMED, PLANT_SA), (j1939.PGN_ADDRESS_CLAIMED, CONTROLLER_SA)}
    for source in (PLANT_SA, CONTROLLER_SA):   # each node's first frame is its claim, with its NAME
        first = next(f for f, i in zip(frames, ids, strict=False) if i.source == source)
        assert J1939Id.parse(first.arbitration_id).pgn == j1939.PGN_ADDRESS_CLAIMED
        assert Name.from_bytes(first.data) == Name(identity_number=source)


def test_name_layout_is_the_one_of_can_j1939():
    lib = pytest.importorskip("j1939")
    ours = Name(identity_number=0x1ABCDE, manufacturer_code=0x5A5, ecu_instance=5, function_instance=19,
                function=0x81, vehicle_system=0x55, vehicle_system_instance=9, industry_group=2,
                arbitrary_address_capable=True)
    theirs = lib.Name(identity_number=0x1ABCDE, manufacturer_code=0x5A5, ecu_instance=5, function_instance=19,
                      function=0x81, vehicle_system=0x55, vehicle_system_instance=9, industry_group=2,
                      arbitrary_address_capable=1)
    assert ours.to_bytes() == bytes(theirs.bytes)
    assert Name.from_bytes(bytes(theirs.bytes)) == ours


def _plant_next_to_peer(peer_name, peer_address: int, duration: float = 1.2):
    """Run the claiming plant node in real time next to a can-j1939 controller application."""
    lib = pytest.importorskip("j1939")
    channel = f"hydrahil-j1939-{os.getpid()}-{next(_channels)}"
    ecu = lib.ElectronicControlUnit()
    ecu.connect(interface="virtual", channel=channel)
    peer = lib.ControllerApplication(peer_name, peer_address)
    ecu.add_ca(controller_application=peer)
    watch, bus = open_bus("virtual", channel), open_bus("virtual", channel)
    node = ClaimingNode(build_plant_node("valve-cylinder-j1939", record=False))
    resolve_kernels()   # numba's load (~0.4 s) here, not between the peer's start and ours
    try:
        peer.start()   # its claim comes 0.5 s later, after ours
        run_realtime(node, bus, duration)
        time.sleep(0.3)   # the peer's veto time
        frames = []
        while (msg := watch.recv(0)) is not None:
            frames.append(msg)
    finally:
        ecu.disconnect()
        bus.shutdown()
        watch.shutdown()
    return node, peer, frames


def _peer_name(lib, identity: int, arbitrary: bool):
    return lib.Name(arbitrary_address_capable=int(arbitrary), industry_group=0, vehicle_system_instance=0,
                    vehicle_system=0, function=0xFF, function_instance=0, ecu_instance=0,
                    manufacturer_code=0, identity_number=identity)


def test_contender_with_a_lower_name_takes_the_address_and_the_plant_falls_silent():
    lib = pytest.importorskip("j1939")
    node, peer, frames = _plant_next_to_peer(_peer_name(lib, 1, arbitrary=False), PLANT_SA)
    assert node.claim.state == ClaimState.LOST
    assert peer.state == peer.State.NORMAL and peer.device_address == PLANT_SA
    ids = [J1939Id.parse(f.arbitration_id) for f in frames]
    lost_at = next(k for k, i in enumerate(ids) if i.pgn == j1939.PGN_ADDRESS_CLAIMED
                   and i.source == j1939.NULL_ADDRESS)   # cannot claim, with our NAME
    assert Name.from_bytes(frames[lost_at].data) == node.claim.name
    assert any(i.source == PLANT_SA and i.pgn == 0xFF10 for i in ids[:lost_at])   # talked before
    assert not any(i.source == PLANT_SA and i.pgn != j1939.PGN_ADDRESS_CLAIMED for i in ids[lost_at:])
    assert node.held_back > 0


def test_contender_with_a_higher_name_yields_and_moves_to_another_address():
    lib = pytest.importorskip("j1939")
    node, peer, frames = _plant_next_to_peer(_peer_name(lib, 0x1FFFFF, arbitrary=True), PLANT_SA)
    assert node.claim.state == ClaimState.CLAIMED and node.claim.contentions_won == 1
    assert peer.state == peer.State.NORMAL and peer.device_address == PLANT_SA + 1
    claims = [J1939Id.parse(f.arbitration_id).source for f in frames
              if J1939Id.parse(f.arbitration_id).pgn == j1939.PGN_ADDRESS_CLAIMED]
    assert claims.count(PLANT_SA) == 3   # ours, the contender's, ours again
    assert node.held_back == 0


def test_request_for_address_claimed_is_answered_and_other_frames_go_to_the_node():
    claim = j1939.AddressClaim(Name(identity_number=7), PLANT_SA)
    assert claim.start(0.0).arbitration_id == 0x18EEFF30
    request = can.Message(arbitration_id=j1939.make_id(6, j1939.PGN_REQUEST, 0x80, PLANT_SA),
                          data=bytes([0x00, 0xEE, 0x00]), is_extended_id=True)
    answer = claim.on_frame(request, 0.01)
    assert answer is not None and answer.arbitration_id == 0x18EEFF30 and answer.data == claim.name.to_bytes()
    other = can.Message(arbitration_id=j1939.make_id(6, j1939.PGN_REQUEST, 0x80, 0x31),
                        data=bytes([0x00, 0xEE, 0x00]), is_extended_id=True)
    assert claim.on_frame(other, 0.01) is None
    assert claim.may_talk(0.0)   # address below 128: talks right after its claim
    late = j1939.AddressClaim(Name(identity_number=8), 0x90)
    late.start(0.0)
    assert not late.may_talk(0.2) and late.may_talk(0.25)   # 128..247: after the 250 ms veto


def test_study_prices_the_j1939_matrix_against_ideal_and_native_loops():
    from concurrent.futures import ThreadPoolExecutor

    from hydrahil import study
    points = [study.StudyPoint(250_000, 4.0, 1.0, str(DBC), study.study_spec(duration_s=1.0)),
              study.StudyPoint(250_000, 4.0, 1.0, base=study.study_spec(duration_s=1.0)),
              study.StudyPoint(1_000_000, 1.0, 1.0, base=study.study_spec(duration_s=1.0))]
    with ThreadPoolExecutor(max_workers=1) as pool:
        j1939_250k, native_250k, native_1m = study.run_study(points, executor=pool)
    assert j1939_250k.stable and 1.0 < j1939_250k.itse_ratio < 1.4 and j1939_250k.bus_load < 0.6
    assert not native_250k.stable and "exceeds the bus" in native_250k.note
    assert native_1m.stable and j1939_250k.itse_can < 1.3 * native_1m.itse_can
    table = study.format_table([j1939_250k, native_1m])
    assert "valve_cylinder_j1939.dbc" in table and "valve_cylinder.dbc" in table and "UNSTABLE" not in table


def test_robust_pi_designed_for_the_4_ms_cycle_is_stable_over_the_grid():
    import dataclasses

    from hydrahil.controllers.robust_pi import RobustPI
    from hydrahil.tuning.robustness import sampled_robustness
    designed = RobustPI(cycle_s=0.004).gains   # the J1939 matrix's command cycle
    verdict = sampled_robustness(designed, delay_cycles=1)
    assert len(verdict.points) == 864 and verdict.stable and verdict.worst_radius < 0.97   # 0.965
    reused = sampled_robustness(dataclasses.replace(RobustPI(cycle_s=0.001).gains, cycle_s=0.004))
    assert verdict.worst_radius < reused.worst_radius   # 0.995: the 1 ms gains, slower at 4 ms


def test_real_time_loop_on_the_in_process_bus_claims_then_tracks_the_step():
    from hydrahil.run_spec import RunSpec
    from hydrahil.runtime.inprocess import run_pair
    spec = RunSpec(model="valve-cylinder-j1939", duration_s=1.5)
    plant, controller = spec.nodes()
    assert isinstance(plant, ClaimingNode) and isinstance(controller, ClaimingNode)
    run_pair(plant, controller, 1.5)
    assert plant.claim.state == controller.claim.state == ClaimState.CLAIMED
    assert plant.held_back == controller.held_back == 0
    t, x = controller.trace.time, controller.trace["PistonPosition"]
    assert performance.settling_time(t, x, 0.1) < 0.6 and abs(0.1 - x[-1]) < 1e-4
    assert sum(plant.inbox.rejected.values()) == sum(controller.inbox.rejected.values()) == 0
