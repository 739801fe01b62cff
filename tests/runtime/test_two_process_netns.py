"""Plant and controller as separate OS processes on python-can ``udp_multicast``.

Every process runs inside a private network namespace (only ``lo``, multicast routed to
it: no frame leaves the machine). Each hydrahil node is checked against a second,
minimal implementation of the other side that knows nothing but the DBC
(``tests/dbc_only``), then both hydrahil nodes against each other, then the plant's
fail-safe when its controller dies.

Each test starts the partner first, waits until its frames are heard, runs the node
under test for a fixed ``--duration`` and then stops the partner with SIGTERM (both
kinds of node print their summary on SIGTERM): start-up times of seconds under load
never cut the overlap short. Real time on a shared 2-core host: tolerances are wide,
but each assertion is about behaviour (convergence, E2E, cycle count, fail-safe).
"""
from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from netns import CHANNEL, node_env, popen_in, wait_for_frame

pytestmark = pytest.mark.netns

REPO = Path(__file__).resolve().parents[2]
DBC = REPO / "dbc" / "valve_cylinder.dbc"
MINIMAL = Path(__file__).resolve().parents[1] / "dbc_only"
BUS = ["-i", "udp_multicast", "-c", CHANNEL]
TARGET = 0.1          # m, the step every test commands
RUN_S = 3.0           # s, --duration of the node under test
CYCLE_S = 1e-3        # s, GenMsgCycleTime of the sensor and command messages
EXPECTED = round(RUN_S / CYCLE_S)
PARTNER_S = 60        # s, safety net only: partners are stopped with SIGTERM
STARTUP_S = 30.0      # s, longest wait for a node's first frame (the controller designs its law first)
VALVE_COMMAND, PLANT_MOTION, CONTROLLER_STATUS = 0x080, 0x100, 0x181
# Watchdogs in the convergence tests: 200 cycles instead of the default 3. A shared 2-core
# host (other jobs, a TCG QEMU) starves a Python process for tens of ms now and then, and
# what these tests check is that the partner kept the node alive for the whole run; a
# 0.2 s silence still trips them. The default 3 cycles is what the fail-safe test exercises.
PATIENT = 200


def _label(proc: subprocess.Popen) -> str:
    return " ".join(Path(str(a)).name for a in proc.args[4:8])


@pytest.fixture
def start(netns):
    """``start(kind, *args)`` runs ``hydrahil ...`` or a minimal node in the namespace."""
    procs: list[subprocess.Popen] = []

    def _start(kind: str, *args) -> subprocess.Popen:
        if kind == "hydrahil":
            argv = [sys.executable, "-m", "hydrahil", *args]
        else:
            argv = [sys.executable, str(MINIMAL / f"{kind}.py"), "--dbc", str(DBC), *args]
        proc = popen_in(netns, argv, cwd=REPO, env=node_env())
        procs.append(proc)
        return proc

    yield _start
    for proc in procs:  # only the processes this test started, each by its own pid
        if proc.poll() is None:
            proc.kill()
        try:
            proc.communicate(timeout=5)
        except (subprocess.TimeoutExpired, ValueError):
            pass


def on_bus(netns, proc: subprocess.Popen, frame_id: int) -> float:
    """Wait until ``proc``'s frame ``frame_id`` is heard; the seconds it took."""
    t0 = time.monotonic()
    if not wait_for_frame(netns, frame_id, timeout=STARTUP_S):
        err = proc.communicate(timeout=5)[1] if proc.poll() is not None else "(still running)"
        pytest.fail(f"{_label(proc)}: no frame 0x{frame_id:X} after {STARTUP_S} s:\n{err[-3000:]}")
    return time.monotonic() - t0


def summary(proc: subprocess.Popen, timeout: float = 30.0) -> dict:
    """The JSON summary a node prints as its last stdout line (it must exit with 0)."""
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, f"{_label(proc)} exited with {proc.returncode}:\n{err[-3000:]}"
    lines = [line for line in out.splitlines() if line.strip()]
    assert lines, f"no output from {_label(proc)}; stderr:\n{err[-3000:]}"
    return json.loads(lines[-1])


def stop(proc: subprocess.Popen) -> dict:
    """SIGTERM a partner after the node under test ended; its summary."""
    time.sleep(0.5)  # let its watchdog (PATIENT cycles) see the other side go
    proc.send_signal(signal.SIGTERM)
    return summary(proc)


def hydrahil_plant(start, *extra):
    return start("hydrahil", "plant", *BUS, "--duration", RUN_S, "--json", *extra)


def hydrahil_controller(start, *extra):
    return start("hydrahil", "controller", *BUS, "--reference", f"step:{TARGET}",
                 "--duration", PARTNER_S, "--json", "--stale-cycles", PATIENT, *extra)


def minimal_controller(start):
    return start("minimal_controller", *BUS, "--duration", PARTNER_S, "--reference", TARGET)


def assert_ran_full_time(node: dict) -> None:
    """Every deadline of the run was ticked or counted as skipped, and it kept ticking.

    On an idle host nearly all are ticked; with the host's 2 cores shared by other jobs
    a spinning Python node has seen 40 % of its deadlines skipped, hence the low bound.
    """
    total = node["cycles"] + node["skipped"]
    # upper slack: a stall across the end is counted whole (see the report on realtime.py)
    assert EXPECTED - 2 <= total <= 1.05 * EXPECTED, node
    assert node["cycles"] >= 0.1 * EXPECTED, node  # a starved host skips ticks, counted above


def assert_few_lost(node: dict) -> None:
    """Frames missed by alive-counter jumps: none on an idle host; a loopback socket
    buffer does overflow when the receiver is starved for tens of ms, so allow 5 %."""
    assert node["lost"] <= 0.05 * max(node["frames_accepted"], 1), node


def test_hydrahil_plant_with_minimal_controller(start, netns):
    ctrl = minimal_controller(start)
    on_bus(netns, ctrl, VALVE_COMMAND)
    p = summary(hydrahil_plant(start))
    c = stop(ctrl)
    print("plant:", json.dumps(p), "\nminimal controller:", json.dumps(c))

    assert_ran_full_time(p)
    assert p["rejected_total"] == 0, p["rejected"]
    assert_few_lost(p)
    assert p["frames_accepted"] >= 0.5 * p["cycles"], p       # commands came all along
    # (no sensor_saturations check: a plant starved for 0.1 s integrates the held 30 %
    # command over it and may push the piston far enough to pull PressureB below 0 bar)
    assert p["fault"] is None, p
    assert c["crc_failures"] == c["length_failures"] == c["counter_repeats"] == 0, c
    assert c["frames_by_message"]["PlantMotion"] >= 0.95 * p["cycles"], c
    assert c["frames_by_message"]["PlantPressure"] >= 0.95 * p["cycles"], c
    assert c["frames_by_message"]["PlantSpool"] >= 0.95 * p["cycles"], c
    assert c["frames_by_message"]["PlantStatus"] >= 0.09 * p["cycles"], c
    assert 1 in c["plant_states"], c                          # the plant reported Running
    assert c["last_plant_status"]["RejectedCrc"] == 0, c
    # P loop, time constant ~0.12 s: within 1 mm well before the plant's run ends
    assert c["final_position"] == pytest.approx(TARGET, abs=1e-3), c
    assert c["settled_after_s"] is not None and c["settled_after_s"] < 2.0, c


def test_minimal_plant_with_hydrahil_controller(start, netns):
    ctrl = hydrahil_controller(start)
    on_bus(netns, ctrl, CONTROLLER_STATUS)
    p = summary(start("minimal_plant", *BUS, "--duration", RUN_S, "--target", TARGET,
                      "--timeout-cycles", PATIENT))
    c = stop(ctrl)
    print("minimal plant:", json.dumps(p), "\ncontroller:", json.dumps(c))

    # event trigger: one law step per complete sensor set, i.e. per plant tick (minus losses)
    assert c["law_steps"] >= 0.8 * p["ticks"] and p["ticks"] >= 0.3 * EXPECTED, (c, p)
    assert c["rejected_total"] == 0, c["rejected"]
    assert_few_lost(c)
    assert p["crc_failures"] == p["length_failures"] == p["counter_repeats"] == 0, p
    assert p["commands_accepted"] >= 0.8 * p["ticks"], p
    assert p["heartbeats_accepted"] > 0 and 1 in p["controller_states"], p
    assert p["heartbeat_rejected"] == {"crc": 0, "counter": 0, "length": 0}, p
    assert p["fail_safe_entries"] == 0, p
    assert p["final_position"] == pytest.approx(TARGET, abs=2e-3), p
    # bounded overshoot (~15 % here; a starved controller holds its last command longer)
    assert p["max_position"] < 1.5 * TARGET, p
    assert math.isfinite(c["itse"]), c
    assert c["state"] == "stale" and c["stale_entries"] >= 1, c  # it noticed the plant leave


def test_hydrahil_plant_with_hydrahil_controller(start, netns):
    ctrl = hydrahil_controller(start)
    on_bus(netns, ctrl, CONTROLLER_STATUS)
    p = summary(hydrahil_plant(start, "--timeout-cycles", PATIENT))
    c = stop(ctrl)
    print("plant:", json.dumps(p), "\ncontroller:", json.dumps(c))

    assert_ran_full_time(p)
    assert p["rejected_total"] == 0 and c["rejected_total"] == 0, (p["rejected"], c["rejected"])
    assert_few_lost(p)
    assert_few_lost(c)
    assert p["fail_safe_entries"] == 0 and p["fault"] is None, p
    assert c["law_steps"] >= 0.8 * p["cycles"], c             # one law step per sensor set
    assert p["frames_accepted"] >= 0.8 * p["cycles"], p
    assert abs(c["final_error"]) < 1e-3, c
    assert math.isfinite(c["itse"]) and c["itse"] >= 0.0, c
    assert p["plant_round_trip_us"]["n"] >= 0.5 * p["cycles"], p
    assert p["plant_round_trip_us"]["p50"] < 1000.0, p["plant_round_trip_us"]  # answered within the cycle
    assert c["state"] == "stale" and c["stale_entries"] >= 1, c  # it noticed the plant leave


def test_plant_fails_safe_when_controller_process_dies(start, netns):
    ctrl = minimal_controller(start)
    on_bus(netns, ctrl, VALVE_COMMAND)
    t0 = time.monotonic()
    plant = hydrahil_plant(start)                              # default --timeout-cycles 3
    on_bus(netns, plant, PLANT_MOTION)
    time.sleep(1.0)                                            # ~1 s of closed loop
    assert ctrl.poll() is None and plant.poll() is None, "a node ended early"
    ctrl.kill()                # SIGKILL: no goodbye frame, the commands just stop
    ctrl.communicate(timeout=5)
    p = summary(plant)
    wall = time.monotonic() - t0
    print("plant:", json.dumps(p))

    assert p["fail_safe_entries"] >= 1, p
    assert p["state"] == "fail_safe", p                       # and it stayed there to the end
    assert_ran_full_time(p)                                   # kept running to --duration
    assert wall >= RUN_S, wall
    assert 200 <= p["frames_accepted"] <= EXPECTED - 800, p   # commands came, then stopped
    assert p["rejected_total"] == 0, p["rejected"]
