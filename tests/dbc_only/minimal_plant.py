"""A second, minimal plant emulator that knows nothing but the DBC.

It imports nothing from hydrahil: python-can for the bus, cantools for the codec and
the AUTOSAR E2E profile-2 and profile-5 CRCs, and the CAN matrix given with ``--dbc``.
Every 1 ms (on absolute deadlines) it advances a crude drive model with the newest valid
command held, then sends ``PlantMotion``, ``PlantPressure`` and ``PlantSpool`` (and
``PlantStatus`` every 10 ms), each protected in the E2E profile its ``E2E_Profile`` attribute names (2 where
none: CRC-8 in byte 0, counter mod 16 in the low nibble of byte 1; 5: CRC-16 in bytes
0-1, counter mod 256 in byte 2) with its ``E2E_DataID``. ``ValveCommandFrame`` is accepted
only with the right length, CRC and a new counter; with no valid command for 3 cycles
the valve closes (PlantState 2, FaultCommandTimeout). Its own transmissions, which a
``udp_multicast`` bus also delivers, are filtered out by arbitration ID.

Models (``--model``):

- ``integrator``: v = 2.8 m/s * ValveCommand / 100 (the flow of the rated opening at
  nominal supply pressure), x += v dt; pressures quasi-static,
  P_A,B = (Ps +- k x / A) / 2 (constant Ps/2 with ``--stiffness 0``).
- ``loadflow``: the book's 3-state load-flow form of the valve-controlled cylinder,
  Table 1 nominal values, ideal valve, RK4 with 5 substeps per cycle:

      dx/dt = v,   dv/dt = (A P_L - d v - k x) / m
      dP_L/dt = (A L + 2 V0) beta / (V1 V2) (Q - A v),  V1 = V0 + A x,  V2 = V0 + A (L - x)
      Q = Cd w xv sqrt(max(Ps - sign(xv) P_L, 0) / rho),  xv = 1 mm * ValveCommand / 100

At the end (``--duration`` or SIGTERM/SIGINT) it prints one JSON line with what it saw.
"""
from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time

import can
import cantools
from dbc_e2e import Checker, e2e_signals, frames_until, next_counter, protect, spin_until

COMMAND = "ValveCommandFrame"
SENSORS = ("PlantMotion", "PlantPressure", "PlantSpool")
STATUS = "PlantStatus"
CONTROLLER_STATUS = "ControllerStatus"

# Table 1 of the book's chapter 1 (nominal), SI units; 1 mm rated spool opening.
PS, MASS, DAMPING, BETA, STIFFNESS = 17e6, 12.3, 250.0, 689e6, 30e3
AREA, V0, RHO, CD, W, STROKE, XV_MAX = 6.33e-4, 88.7e-6, 847.0, 0.6, 20.75e-3, 0.5, 1e-3
RATED_SPEED = 2.8  # m/s at 100 % opening: Cd w xv_max sqrt(Ps / rho) / A


class Sender:
    """Encode, count and protect one message."""

    def __init__(self, message):
        self.message = message
        self.counter = 0
        self.sent = 0
        self.e2e = e2e_signals(message)

    def frame(self, values: dict) -> can.Message:
        data = {}
        for s in self.message.signals:
            if s.name in self.e2e:
                data[s.name] = 0
            else:  # saturate at the DBC range, never wrap
                value = float(values.get(s.name, 0))
                if s.minimum is not None:
                    value = max(value, s.minimum)
                if s.maximum is not None:
                    value = min(value, s.maximum)
                data[s.name] = value
        payload = bytearray(self.message.encode(data, strict=True))
        self.counter = next_counter(self.message, self.counter)
        payload = protect(payload, self.counter, self.message)
        self.sent += 1
        return can.Message(arbitration_id=self.message.frame_id, data=payload,
                           is_extended_id=self.message.is_extended_frame)


class IntegratorModel:
    def __init__(self, stiffness: float):
        self.x, self.v, self.stiffness = 0.0, 0.0, stiffness

    def advance(self, command_pct: float, dt: float) -> None:
        self.v = RATED_SPEED * command_pct / 100.0
        self.x += self.v * dt
        if not 0.0 <= self.x <= STROKE:
            self.x, self.v = min(max(self.x, 0.0), STROKE), 0.0

    def pressures(self) -> tuple[float, float]:
        pl = self.stiffness * self.x / AREA
        return (PS + pl) / 2.0, (PS - pl) / 2.0


class LoadFlowModel:
    SUBSTEPS = 5

    def __init__(self, stiffness: float):
        self.state = [0.0, 0.0, 0.0]  # x, v, P_L (rest at the retracted end, no load force)
        self.stiffness = stiffness

    def _f(self, s, xv):
        x, v, pl = s
        v1 = V0 + AREA * x
        v2 = V0 + AREA * (STROKE - x)
        drop = PS - pl if xv >= 0.0 else PS + pl
        q = CD * W * xv * math.sqrt(max(drop, 0.0) / RHO)
        return (v, (AREA * pl - DAMPING * v - self.stiffness * x) / MASS,
                (AREA * STROKE + 2.0 * V0) * BETA / (v1 * v2) * (q - AREA * v))

    def advance(self, command_pct: float, dt: float) -> None:
        xv = XV_MAX * min(max(command_pct, -100.0), 100.0) / 100.0
        h = dt / self.SUBSTEPS
        s = self.state
        for _ in range(self.SUBSTEPS):
            k1 = self._f(s, xv)
            k2 = self._f([a + h / 2 * b for a, b in zip(s, k1, strict=False)], xv)
            k3 = self._f([a + h / 2 * b for a, b in zip(s, k2, strict=False)], xv)
            k4 = self._f([a + h * b for a, b in zip(s, k3, strict=False)], xv)
            s = [a + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4, strict=False)]
            if not 0.0 <= s[0] <= STROKE:
                s[0], s[1] = min(max(s[0], 0.0), STROKE), 0.0
        self.state = s

    @property
    def x(self):
        return self.state[0]

    @property
    def v(self):
        return self.state[1]

    def pressures(self) -> tuple[float, float]:
        pl = self.state[2]
        return (PS + pl) / 2.0, (PS - pl) / 2.0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dbc", required=True, help="CAN matrix (DBC)")
    parser.add_argument("-i", "--interface", default="udp_multicast")
    parser.add_argument("-c", "--channel", default="239.74.163.2")
    parser.add_argument("--duration", type=float, default=3.0, help="run time [s]")
    parser.add_argument("--model", default="integrator", choices=("integrator", "loadflow"))
    parser.add_argument("--stiffness", type=float, default=STIFFNESS, help="load stiffness [N/m]")
    parser.add_argument("--timeout-cycles", type=int, default=3)
    parser.add_argument("--target", type=float, default=0.1,
                        help="position whose 1 mm band gives the reported settling time [m]")
    args = parser.parse_args(argv)

    db = cantools.database.load_file(args.dbc, database_format="dbc", strict=True)
    sensors = [Sender(db.get_message_by_name(n)) for n in SENSORS]
    status = Sender(db.get_message_by_name(STATUS))
    command = Checker(db.get_message_by_name(COMMAND))
    heartbeat = Checker(db.get_message_by_name(CONTROLLER_STATUS))
    own_ids = {s.message.frame_id for s in (*sensors, status)}
    model = (IntegratorModel if args.model == "integrator" else LoadFlowModel)(args.stiffness)

    stop = {"now": False}

    def on_signal(signum, frame):
        stop["now"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    rejected = {"crc": 0, "counter": 0, "length": 0}
    heartbeat_rejected = {"crc": 0, "counter": 0, "length": 0}
    controller_states: set[int] = set()
    state = 0  # 0 init, 1 running, 2 fail-safe
    held = 0.0
    pending = None
    since_command = 0
    fail_safe_entries = 0
    own_heard = foreign = send_errors = overruns = 0
    t_first_command = t_out_of_band = t_last_command = None
    max_gap = 0.0
    x_max = 0.0

    bus = can.Bus(interface=args.interface, channel=args.channel)
    period = 1e-3
    start = time.perf_counter()
    end = start + args.duration
    k = 1
    ticks = skipped = 0
    last_tick = start

    def send(msg):
        nonlocal send_errors
        try:
            bus.send(msg)
        except can.CanError:
            send_errors += 1

    try:
        while not stop["now"]:
            deadline = start + k * period
            if deadline > end:
                break
            for msg in frames_until(bus, deadline):
                fid = msg.arbitration_id
                if fid == command.message.frame_id:
                    verdict = command.check(msg.data)
                    if verdict == "ok":
                        pending = float(command.message.decode(bytes(msg.data))["ValveCommand"])
                        t_rx = time.perf_counter()
                        if t_last_command is not None:
                            max_gap = max(max_gap, t_rx - t_last_command)
                        t_last_command = t_rx
                    else:
                        rejected[verdict] += 1
                elif fid == heartbeat.message.frame_id:
                    verdict = heartbeat.check(msg.data)
                    if verdict == "ok":
                        values = heartbeat.message.decode(bytes(msg.data), decode_choices=False)
                        controller_states.add(int(values["ControllerState"]))
                    else:
                        heartbeat_rejected[verdict] += 1
                elif fid in own_ids:
                    own_heard += 1  # our own transmission, echoed by the bus
                else:
                    foreign += 1
            late, missed = spin_until(deadline, period)
            if late > period / 2:
                overruns += 1
            if missed:  # whole periods lost: skip them (never tick late in a burst)
                skipped += missed
                k += missed
                deadline += missed * period
            # integrate since the previous tick with the command held since then
            model.advance(held if state == 1 else 0.0, deadline - last_tick)
            last_tick = deadline
            x_max = max(x_max, model.x)
            now = time.perf_counter()
            if t_first_command is not None and abs(model.x - args.target) > 1e-3:
                t_out_of_band = now
            pa, pb = model.pressures()
            signals = {"PistonPosition": model.x, "PistonVelocity": model.v,
                       "PressureA": pa * 1e-5, "PressureB": pb * 1e-5,
                       "SpoolPosition": held if state == 1 else 0.0}
            for sender in sensors:
                send(sender.frame(signals))
            # take the newest valid command received before this tick (zero-order hold)
            if pending is not None:
                held, pending, since_command, state = pending, None, 0, 1
                if t_first_command is None:
                    t_first_command = now
            else:
                since_command += 1
                if since_command >= args.timeout_cycles and state == 1:
                    state, held = 2, 0.0
                    fail_safe_entries += 1
            if ticks % 10 == 0:
                send(status.frame({"PlantState": state, "FaultCommandTimeout": int(state == 2),
                                   "FaultNonFinite": 0, "FaultOverrun": 0, "FaultEndStop": 0,
                                   "RejectedCrc": min(rejected["crc"], 4095),
                                   "RejectedCounter": min(rejected["counter"], 4095),
                                   "RejectedLength": min(rejected["length"], 255),
                                   "Overruns": min(overruns, 255)}))
            ticks += 1
            k += 1
    finally:
        bus.shutdown()

    settled = None
    if t_first_command is not None and abs(model.x - args.target) <= 1e-3:
        settled = 0.0 if t_out_of_band is None else t_out_of_band - t_first_command
    print(json.dumps({
        "role": "minimal-plant",
        "model": args.model,
        "final_position": model.x,
        "max_position": x_max,
        "settled_after_s": settled,
        "state": state,
        "fail_safe_entries": fail_safe_entries,
        "commands_accepted": command.accepted,
        "max_command_gap_ms": 1e3 * max_gap,
        "crc_failures": rejected["crc"],
        "counter_repeats": rejected["counter"],
        "length_failures": rejected["length"],
        "heartbeats_accepted": heartbeat.accepted,
        "heartbeat_rejected": heartbeat_rejected,
        "controller_states": sorted(controller_states),
        "frames_sent": sum(s.sent for s in (*sensors, status)),
        "send_errors": send_errors,
        "ticks": ticks,
        "skipped": skipped,
        "overruns": overruns,
        "own_frames_heard": own_heard,
        "foreign_frames": foreign,
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
