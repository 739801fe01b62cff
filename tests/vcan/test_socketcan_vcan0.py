"""python-can and hydrahil's nodes on a real SocketCAN ``vcan0``.

Run with ``bash tests/vcan/run``, which boots a kernel with vcan0 under QEMU (TCG) and
runs these tests there; elsewhere they are skipped. TCG makes the guest's Python several
times slower than the host's: at the matrix's 1 ms cycles the checks are functional
(frames arrive intact, in order, E2E-valid); the two nodes' closed loop, tracking
included, is judged on a variant of the matrix with 20 ms cycles and a plant the guest
integrates in real time (``slow_matrix.py``). Nothing here claims real-time performance.
"""
from __future__ import annotations

import itertools
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import can
import cantools
import pytest
from slow_matrix import FINAL_ERROR_M, OVERSHOOT_PCT, SETTLING_S, plant_param_args, write_slow_matrix

pytestmark = pytest.mark.vcan

CHANNEL = "vcan0"
REPO = Path(__file__).resolve().parents[2]
DBC = REPO / "dbc" / "valve_cylinder.dbc"
#: Generous bounds for the guest under TCG: a node's imports and set-up take a minute
#: there ('hydrahil plant --duration 0.1' 54 to 70 s from start to exit, '--help' 39 s),
#: twice that on a slower host. START: until a node's first frame; EXIT: from then until
#: its summary; a node started without waiting for its first frame gets both.
START_TIMEOUT_S = 600.0
EXIT_TIMEOUT_S = 120.0
UNSEEN_START_TIMEOUT_S = START_TIMEOUT_S + EXIT_TIMEOUT_S
#: The plant's run in the closed-loop test: 200 cycles of 20 ms.
SLOW_PLANT_S = 4.0
#: Watchdogs of the closed-loop test (--timeout-cycles, --stale-cycles): 25 cycles (0.5 s)
#: instead of the default 3. The emulated guest on a shared host stalls a Python process
#: for tens to hundreds of ms; what is checked is that each node kept the other alive all
#: along and the step was tracked, not how fast a node reacts.
SLOW_PATIENCE = "25"


def open_bus(**kwargs) -> can.BusABC:
    bus = can.Bus(interface="socketcan", channel=CHANNEL, **kwargs)
    # A large receive buffer, so a slow (emulated) reader drops no 1 kHz traffic: as root
    # past net.core.rmem_max (SO_RCVBUFFORCE), else as far as that limit allows.
    try:
        bus.socket.setsockopt(socket.SOL_SOCKET, getattr(socket, "SO_RCVBUFFORCE", 33), 8 << 20)
    except OSError:
        bus.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
    return bus


@pytest.fixture
def bus_pair():
    a, b = open_bus(), open_bus()
    try:
        yield a, b
    finally:
        a.shutdown()
        b.shutdown()


@pytest.fixture(scope="module")
def db():
    return cantools.database.load_file(str(DBC))


def drain(bus: can.BusABC) -> None:
    while bus.recv(timeout=0) is not None:
        pass


# --- python-can alone ------------------------------------------------------------------

def test_back_to_back_frame(bus_pair):
    a, b = bus_pair
    assert a.channel_info.startswith("socketcan") or CHANNEL in a.channel_info
    sent = [can.Message(arbitration_id=0x123, data=bytes([1, 2, 3, 4, 5, 6, 7, 8]), is_extended_id=False),
            can.Message(arbitration_id=0x1ABCDE0, data=b"\xff\x00", is_extended_id=True),
            can.Message(arbitration_id=0x7FF, data=b"", is_extended_id=False)]
    for msg in sent:
        a.send(msg)
    for msg in sent:
        got = b.recv(timeout=5.0)
        assert got is not None, f"no frame on {CHANNEL}"
        assert got.channel == CHANNEL
        assert (got.arbitration_id, got.is_extended_id, bytes(got.data)) == \
               (msg.arbitration_id, msg.is_extended_id, bytes(msg.data))
        assert not got.is_error_frame and not got.is_remote_frame
    # A socket does not hear its own frames unless asked to (receive_own_messages).
    assert a.recv(timeout=0.2) is None


def test_echo_round_trip(bus_pair):
    a, b = bus_pair
    stop = threading.Event()

    def echo():
        while not stop.is_set():
            msg = b.recv(timeout=0.1)
            if msg is not None and msg.arbitration_id == 0x100:
                b.send(can.Message(arbitration_id=0x101, is_extended_id=False,
                                   data=bytes(x ^ 0xFF for x in msg.data)))

    thread = threading.Thread(target=echo, daemon=True)
    thread.start()
    try:
        for i in range(200):
            payload = i.to_bytes(2, "little") + bytes(range(6))
            a.send(can.Message(arbitration_id=0x100, is_extended_id=False, data=payload))
            reply = a.recv(timeout=5.0)
            assert reply is not None, f"no echo for round trip {i}"
            assert reply.arbitration_id == 0x101
            assert bytes(reply.data) == bytes(x ^ 0xFF for x in payload)
    finally:
        stop.set()
        thread.join(timeout=5)


def test_send_periodic_uses_kernel_bcm(bus_pair):
    a, b = bus_pair
    drain(b)
    zeros, fives = bytes(8), b"\x5a" * 8
    task = a.send_periodic(can.Message(arbitration_id=0x321, data=zeros, is_extended_id=False), 0.001)
    try:
        # The kernel broadcast manager, not python-can's thread-based fallback.
        from can.interfaces.socketcan.socketcan import CyclicSendTask
        assert isinstance(task, CyclicSendTask), type(task)
        time.sleep(1.0)  # the frames queue up in b's socket; nothing here must keep pace
        # New data on the fly: the kernel sends it from its next cycle on.
        task.modify_data(can.Message(arbitration_id=0x321, data=fives, is_extended_id=False))
        time.sleep(0.2)
    finally:
        task.stop()
    time.sleep(0.05)
    frames = []
    while (msg := b.recv(timeout=1.0)) is not None:
        frames.append(msg)
    assert frames and all(f.arbitration_id == 0x321 for f in frames)
    data = [bytes(f.data) for f in frames]
    switch = data.index(fives) if fives in data else len(data)
    assert set(data[:switch]) == {zeros} and set(data[switch:]) == {fives}, "data not switched once"
    assert len(data) - switch >= 20, "modified data never or hardly sent"
    assert b.recv(timeout=0.3) is None, "frames after task.stop()"
    # About 1 kHz by the kernel's receive timestamps. The BCM re-arms its hrtimer from
    # the moment its handler runs, so each spacing is 1 ms plus the timer latency: a few
    # us on hardware, about 0.2 ms seen under TCG. A guest descheduled by a busy host
    # misses cycles as well, so the count is bounded loosely.
    stamps = [f.timestamp for f in frames[:switch]]
    spacing = sorted(t1 - t0 for t0, t1 in itertools.pairwise(stamps))
    median = spacing[len(spacing) // 2]
    assert 0.9e-3 <= median <= 1.5e-3, f"median spacing {median * 1e3:.3f} ms"
    assert 250 <= len(stamps) <= 1100, f"{len(stamps)} frames in about 1 s"


# --- hydrahil's nodes ------------------------------------------------------------------

def hydrahil(*args: str) -> subprocess.Popen:
    """``python -m hydrahil ARGS`` on vcan0, from the repository root."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    return subprocess.Popen([sys.executable, "-m", "hydrahil", *args, "-i", "socketcan", "-c", CHANNEL],
                            cwd=REPO, env=env, stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def summary_of(proc: subprocess.Popen, name: str, timeout: float = EXIT_TIMEOUT_S) -> dict:
    """The JSON summary (last stdout line) of a finished node; fails on a non-zero exit."""
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"{name} did not exit within {timeout:.0f} s\nstderr:\n{err}")
    assert proc.returncode == 0, f"{name} exited {proc.returncode}\nstdout:\n{out}\nstderr:\n{err}"
    lines = out.strip().splitlines()
    assert lines, f"{name} printed nothing\nstderr:\n{err}"
    return json.loads(lines[-1])


def wait_for_frame(bus: can.BusABC, frame_id: int, proc: subprocess.Popen, name: str) -> can.Message:
    """The first frame ``frame_id`` on ``bus``; fails when ``proc`` exits first or on timeout."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        msg = bus.recv(timeout=0.2)
        if msg is not None and msg.arbitration_id == frame_id:
            return msg
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"{name} exited {proc.returncode} before sending 0x{frame_id:X}\n{out}\n{err}")
    proc.kill()
    pytest.fail(f"{name} sent no 0x{frame_id:X} within {START_TIMEOUT_S:.0f} s")


def test_plant_publishes_on_vcan0(db):
    """The plant alone: its sensor and status frames, E2E-valid and in order, decoded by cantools."""
    sent = [db.get_message_by_name(n) for n in ("PlantMotion", "PlantPressure", "PlantSpool", "PlantStatus")]
    motion, status = sent[0], sent[-1]
    ids = {m.frame_id for m in sent}
    profile_5 = {m.frame_id for m in sent if "E2E_Profile" in m.dbc.attributes
                 and m.dbc.attributes["E2E_Profile"].value == 5}
    assert profile_5 == ids - {status.frame_id}   # the sensor messages; the status in profile 2
    bus = open_bus(can_filters=[{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in ids])
    try:
        plant = hydrahil("plant", "--duration", "3", "--json")
        frames = [wait_for_frame(bus, motion.frame_id, plant, "plant")]
        while plant.poll() is None:
            msg = bus.recv(timeout=0.2)
            if msg is not None:
                frames.append(msg)
        while (msg := bus.recv(timeout=0.2)) is not None:
            frames.append(msg)
        summary = summary_of(plant, "plant")
    finally:
        bus.shutdown()

    assert summary["role"] == "plant" and summary["fault"] is None
    assert summary["state"] == "init"  # no command ever came: spool held closed
    assert summary["rejected_total"] == 0 and summary["send_errors"] == 0
    # Every frame the plant sent after the first PlantMotion we saw reached this socket.
    assert summary["frames_sent"] - len(frames) < 3, (summary["frames_sent"], len(frames))

    by_id = {i: [f for f in frames if f.arbitration_id == i] for i in ids}
    for frame_id, seen in by_id.items():
        five = frame_id in profile_5  # E2E profile 5: counter in byte 2, mod 256; profile 2: low nibble of byte 1
        counters = [f.data[2] if five else f.data[1] & 0x0F for f in seen]
        jumps = sum((b - a) % (256 if five else 16) != 1 for a, b in itertools.pairwise(counters))
        assert jumps == 0, f"0x{frame_id:X}: {jumps} alive-counter jumps (frames lost or reordered)"
    for f in by_id[motion.frame_id]:
        values = motion.decode(f.data)
        assert values["PistonPosition"] == pytest.approx(0.0, abs=1e-6)  # x0, spool closed
        assert abs(values["PistonVelocity"]) < 1e-3
    for f in by_id[status.frame_id]:
        values = status.decode(f.data, decode_choices=False)
        assert values["PlantState"] == 0 and values["FaultNonFinite"] == 0

    # PlantMotion is due every 1 ms (GenMsgCycleTime). Under TCG on a shared 2-core host
    # the plant misses most deadlines and skips those ticks (counted, never run late in a
    # burst): seen from 3000 ticks down to 7 of 3000. Functional bounds only: every
    # deadline is accounted for, the node kept ticking, and it never ran faster than its
    # cycle.
    assert 3000 - 2 <= summary["cycles"] + summary["skipped"] <= 3150, summary
    assert summary["cycles"] >= 5, summary   # seen down to 7 when the host is loaded
    stamps = [f.timestamp for f in by_id[motion.frame_id]]
    assert len(stamps) >= 5
    rate = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    assert rate <= 1100, f"PlantMotion at {rate:.0f} Hz"


# --- the closed loop at a cycle the guest keeps ------------------------------------------

def close_the_loop(controller_args: list[str], plant_args: list[str], command_id: int) -> tuple[dict, dict]:
    """Run a controller and then a plant on vcan0; their JSON summaries ``(plant, controller)``.

    The controller starts first and is stopped (SIGTERM, which still prints its summary)
    only after the plant has finished its ``--duration``: had the controller stopped
    first, the plant would correctly time out into fail-safe in its last cycles. The
    controller's ``--duration`` is only a safety cap; both processes' start-up (imports)
    takes seconds under TCG, so their start times cannot be lined up otherwise.
    """
    watch = open_bus(can_filters=[{"can_id": command_id, "can_mask": 0x7FF, "extended": False}])
    controller = plant = None
    try:
        controller = hydrahil("controller", "--reference", "step:0.1", "--duration", "900", "--json",
                              *controller_args)
        # The controller sends zero commands until it hears the plant: it is up.
        wait_for_frame(watch, command_id, controller, "controller")
        watch.shutdown()
        plant = hydrahil("plant", "--json", *plant_args)
        plant_summary = summary_of(plant, "plant", timeout=UNSEEN_START_TIMEOUT_S)
        controller.send_signal(signal.SIGTERM)
        controller_summary = summary_of(controller, "controller")
    finally:
        watch.shutdown()  # (idempotent)
        for proc in (controller, plant):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
    print(f"\nplant: {json.dumps(plant_summary)}\ncontroller: {json.dumps(controller_summary)}")
    return plant_summary, controller_summary


@pytest.fixture(scope="module")
def slow_dbc(tmp_path_factory) -> Path:
    return write_slow_matrix(tmp_path_factory.mktemp("dbc") / "valve_cylinder_slow.dbc")


def test_closed_loop_tracks_a_step_at_20ms_cycles(slow_dbc):
    """Two processes on vcan0 with 20 ms sensor and command cycles: the step is tracked.

    ``robust-pi`` designs its gains for the 20 ms command cycle of the matrix (on the
    host: ``tests/vcan/run`` fills the design cache); the plant's oil is softer so that
    the guest integrates it in real time (see ``slow_matrix.py``, whose bounds
    ``test_slow_matrix.py`` checks in lockstep on the host). Here the plant must keep
    every tick, each node hear the other on every cycle with clean E2E, and the step
    settle as in lockstep.
    """
    slow = cantools.database.load_file(str(slow_dbc))
    cycle_s = slow.get_message_by_name("PlantMotion").cycle_time * 1e-3
    assert cycle_s == pytest.approx(20e-3) and slow.get_message_by_name("ValveCommandFrame").cycle_time == 20
    p, c = close_the_loop(
        ["--dbc", str(slow_dbc), "--stale-cycles", SLOW_PATIENCE],
        ["--dbc", str(slow_dbc), *plant_param_args(), "--duration", str(SLOW_PLANT_S),
         "--timeout-cycles", SLOW_PATIENCE],
        slow.get_message_by_name("ValveCommandFrame").frame_id)
    report = f"\nplant: {json.dumps(p)}\ncontroller: {json.dumps(c)}"
    due = round(SLOW_PLANT_S / cycle_s)
    assert due - 2 <= p["cycles"] + p["skipped"] <= due + 5, report
    # The guest keeps this cycle: (nearly) every tick ran, and each one heard its command.
    assert p["cycles"] >= 0.95 * due, report
    assert p["frames_accepted"] >= 0.9 * p["cycles"], report
    assert c["law_steps"] >= 0.9 * p["cycles"], report
    assert p["rejected_total"] == 0 and c["rejected_total"] == 0, report
    assert p["fault"] is None and p["state"] == "running" and p["fail_safe_entries"] == 0, report
    # Tracking, as in lockstep: settled inside the 2 % band, little overshoot, at rest
    # on the setpoint at the end.
    assert c["settling_time_s"] <= SETTLING_S, report
    assert c["overshoot_pct"] < OVERSHOOT_PCT, report
    assert abs(c["final_error"]) < FINAL_ERROR_M, report
