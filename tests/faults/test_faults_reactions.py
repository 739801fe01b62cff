"""Every fault class is followed by its safety reaction, measured in plant cycles (lockstep).

Each case runs plant and controller in lockstep with one fault opening at t = 0.1 s and
checks the table of docs/safety.md: every expected reaction happened (or, for a
``never`` entry, did not) and took exactly the cycles written here. N = S = 3.
"""
import can
import pytest
from faults_harness import reactions, run_faulted

from hydrahil.drives import VALVE_CYLINDER
from hydrahil.errors import ConfigError
from hydrahil.faults.reactions import ReactionMonitor
from hydrahil.nodes.factory import build_plant_node, load_matrix
from hydrahil.nodes.plant_node import PlantState

N = S = 3
NEVER = None  # a "never" watch: judged ok when the thing never happened
FAIL_SAFE = {"fail-safe": N, "recovers": 1}
STALE = {"controller stale, zero command": S, "recovers": 0}
UNDISTURBED = {"applied": 0, "no fail-safe": NEVER, "controller not stale": NEVER}

CASES = {
    # sensor faults: published as faulty readings, the loop keeps running
    "stuck:0.1:0.05:signal=PistonPosition": UNDISTURBED,
    "offset:0.1:0.05:signal=PistonPosition,value=0.002": UNDISTURBED,
    "drift:0.1:0.05:signal=PressureA,rate=100": UNDISTURBED,
    "noise:0.1:0.05:signal=PressureB,sigma=2,seed=4": UNDISTURBED,
    "saturation:0.1:0.05:signal=PistonVelocity,low=-0.01,high=0.01": UNDISTURBED,
    "dropout:0.1:0.05:signal=PressureA": {"applied": 0, **STALE},
    # frame faults on the commands: the plant holds, then fails safe after N cycles
    "drop:0.1:0.05:sender=controller": {"applied": 0, **FAIL_SAFE},
    "drop:0.1:0.002:sender=controller": {"holds the last command (no fail-safe)": NEVER},
    "drop:0.1:0.003:sender=controller": {"fail-safe": N},
    "delay:0.1:0.05:sender=controller,ms=1.5": {"holds the last command (no fail-safe)": NEVER},
    "delay:0.1:0.05:sender=controller,ms=5": {"fail-safe": N, "recovers": 0},
    "duplicate:0.1:0.05:sender=controller": {"rejected (counter) at the plant": 0, "no fail-safe": NEVER},
    "freeze-counter:0.1:0.05:sender=controller": {"rejected (counter) at the plant": 0, **FAIL_SAFE},
    "bad-crc:0.1:0.05:sender=controller": {"rejected (crc) at the plant": 0, **FAIL_SAFE},
    "wrong-dlc:0.1:0.05:sender=controller": {"rejected (length) at the plant": 0, **FAIL_SAFE},
    "bus-off:0.1:0.05:sender=controller,error=enobufs": {"send errors counted": 0, **FAIL_SAFE},
    "drop:0.1:0.05:sender=controller,message=ControllerStatus": {"no fail-safe": NEVER},
    # frame faults on the sensors: the controller goes stale and sends zero
    "drop:0.1:0.05": {"applied": 0, **STALE},
    "delay:0.1:0.05:ms=1.5": {"controller holds (not stale)": NEVER},
    "duplicate:0.1:0.05": {"rejected (counter) at the controller": 0, "controller not stale": NEVER},
    "freeze-counter:0.1:0.05": {"rejected (counter) at the controller": 0, **STALE},
    "bad-crc:0.1:0.05": {"rejected (crc) at the controller": 0, **STALE},
    "wrong-dlc:0.1:0.05": {"rejected (length) at the controller": 0, **STALE},
    "bus-off:0.1:0.05": {"send errors counted": 0, **STALE},
    # a babbling node at ID 0: starves the loop at full load, harmless at half
    "flood:0.1:0.05": {"fail-safe": N, "controller stale, zero command": S, "recovers": 3},
    "flood:0.1:0.05:load=0.5": UNDISTURBED,
    # actuator and plant faults: applied at once, the loop keeps running
    "stuck-spool:0.1:0.05": UNDISTURBED,
    "leakage:0.1:0.05:Cl=1e-11": UNDISTURBED,
    "supply-drop:0.1:0.05:Ps=8e6": UNDISTURBED,
    "load-step:0.1:0.05:F0=2000": UNDISTURBED,
    "non-finite:0.1:0.05": {"FAULT": 0, "FaultNonFinite in status": 1, "stays FAULT": NEVER,
                            "controller stale, zero command": S},
}


@pytest.mark.parametrize("fault", CASES)
def test_fault_is_followed_by_its_reaction(fault):
    session, link, _ = run_faulted(fault)
    measured = reactions(session)
    failed = [row for row in session.monitor.rows() if row["verdict"] != "ok"]
    assert not failed, failed
    for reaction, cycles in CASES[fault].items():
        assert reaction in measured, f"{reaction!r} not expected of {fault}: {sorted(measured)}"
        assert measured[reaction][0] == cycles, (reaction, measured[reaction])
    assert not session.monitor.violations
    assert session.frame_accounting(link)["balanced"]


def test_random_partial_loss_is_counted_and_never_held_past_n():
    session, _link, _ = run_faulted("drop:0.1:0.1:sender=controller,rate=0.3,seed=2")
    (watch,) = [w for w in session.monitor.watches if w.reaction.startswith("loss counted")]
    assert watch.verdict == "ok"
    assert session.plant.inbox.lost > 0 and not session.monitor.violations  # held at most N cycles


@pytest.mark.parametrize("window_ms, fails_safe", [(4, False), (5, True)])
def test_fail_safe_comes_after_exactly_n_silent_cycles(window_ms, fails_safe):
    session, _, _ = run_faulted(f"drop:0.1:{window_ms / 1000}:sender=controller", timeout_cycles=5)
    assert session.plant.fail_safe_entries == int(fails_safe)
    expected = {"fail-safe": (5, "ok")} if fails_safe else {"holds the last command (no fail-safe)": (None, "ok")}
    assert expected.items() <= reactions(session).items()


@pytest.mark.parametrize("window_ms, goes_stale", [(4, False), (5, True)])
def test_controller_goes_stale_after_exactly_s_silent_cycles(window_ms, goes_stale):
    session, _, _ = run_faulted(f"drop:0.1:{window_ms / 1000}", stale_cycles=5, timeout_cycles=10)
    assert session.controller.stale_entries == int(goes_stale)
    assert all(row["verdict"] == "ok" for row in session.monitor.rows())


def test_a_slow_stale_check_leaves_the_plant_to_fail_safe_first():
    # S = 5 > N = 3: an event-triggered controller that hears nothing sends nothing
    session, _, _ = run_faulted("drop:0.1:0.05", stale_cycles=5)
    measured = reactions(session)
    assert measured["fail-safe"] == (3, "ok") and measured["controller stale, zero command"] == (5, "ok")


def test_cycle_triggered_controller_keeps_the_plant_fed_while_stale():
    session, _, _ = run_faulted("drop:0.1:0.05", trigger="cycle")
    assert reactions(session)["controller stale, zero command"] == (S, "ok")
    assert session.plant.fail_safe_entries == 0  # last values, then zero commands, every cycle


def _status_frames(frames):
    status = load_matrix(VALVE_CYLINDER).by_name["PlantStatus"]
    return [(m.timestamp, status.decode(m.data)) for m in frames if m.arbitration_id == status.frame_id]


def test_a_short_fail_safe_between_two_status_frames_still_reaches_the_bus():
    session, _, frames = run_faulted("drop:0.1:0.003:sender=controller", duration=0.15)
    after = [values for t, values in _status_frames(frames.frames) if t > 0.104]  # fail-safe from 0.103 to 0.104
    assert after[0]["FaultCommandTimeout"] == 1 and after[0]["PlantState"] == int(PlantState.RUNNING)
    assert after[1]["FaultCommandTimeout"] == 0  # reported once, then cleared
    assert session.plant.fail_safe_entries == 1


def test_non_finite_plant_faults_with_a_clear_message_and_keeps_reporting():
    session, _, frames = run_faulted("non-finite:0.1:0.05:state=p1", duration=0.2)
    plant = session.plant
    assert plant.state is PlantState.FAULT
    assert "not finite" in plant.fault_message and "p1=nan" in plant.fault_message
    status = [(t, v) for t, v in _status_frames(frames.frames) if t > 0.102]
    assert len(status) >= 9 and all(v["PlantState"] == 3 and v["FaultNonFinite"] == 1 for _, v in status)
    motion = plant.codec.by_name["PlantMotion"].frame_id
    assert not [m for m in frames.frames if m.arbitration_id == motion and m.timestamp > 0.102]


def test_faults_overlapping_leave_their_quiet_checks_unjudged():
    session, _, _ = run_faulted("noise:0.1:0.05:signal=PressureA,sigma=1", "drop:0.12:0.05:sender=controller")
    verdicts = {(w.kind, w.reaction): w.verdict for w in session.monitor.watches}
    assert verdicts[("noise", "no fail-safe")] == "void"  # the drop opened inside its window
    assert verdicts[("drop", "fail-safe")] == "ok"


def test_a_bus_refusing_frames_in_real_time_is_counted_and_survived():
    from hydrahil.nodes.factory import build_controller_node, build_plant_node
    from hydrahil.runtime.inprocess import run_pair

    plant, controller = build_plant_node(), build_controller_node(reference="step:0.05")
    refusing = {"until": 0.0}
    original_start = plant.start

    def start_behind_a_failing_bus(now, send, clock=None):
        def send_or_refuse(msg):
            if refusing["from"] <= clock() - now < refusing["until"]:
                raise can.CanOperationError("Transmit buffer full", error_code=105)
            send(msg)
        refusing.update({"from": 0.3, "until": 0.5})
        original_start(now, send_or_refuse, clock)

    plant.start = start_behind_a_failing_bus
    plant_stats, _ = run_pair(plant, controller, duration=1.0)
    assert plant.send_errors >= 150  # about 200 ms of frames refused, counted, not fatal
    assert plant_stats.ticks + plant_stats.skipped == pytest.approx(1000, abs=2)
    assert controller.stale_entries >= 1  # it noticed
    assert controller.trace.time.max() > 0.6  # and ran the law again afterwards
    assert plant.plant.state[0] == pytest.approx(0.05, abs=2e-3)


def test_a_plant_without_a_status_message_is_refused_before_the_run():
    plant = build_plant_node(record=False)
    plant.status_codec = None   # a matrix whose plant sends no status
    with pytest.raises(ConfigError, match="judged from the plant's status message, and valve-cylinder sends none"):
        ReactionMonitor(plant)
