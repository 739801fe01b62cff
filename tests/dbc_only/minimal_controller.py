"""A second, minimal controller node that knows nothing but the DBC.

It imports nothing from hydrahil: python-can for the bus, cantools for the codec and
the AUTOSAR E2E profile-2 and profile-5 CRCs, and the CAN matrix given with ``--dbc``. Every 1 ms (on
absolute deadlines) it sends ``ValveCommandFrame`` with

    ValveCommand [%] = Kp * (reference - PistonPosition),  saturated at +-100 %

from the newest valid ``PlantMotion`` (0 % until the first one), protected in the E2E
profile its ``E2E_Profile`` attribute names (2 where none) with its ``E2E_DataID``
(cantools' CRCs, ``dbc_e2e.py``). Every frame it hears from the plant is checked
the same way. Its own transmissions, which a ``udp_multicast`` bus also delivers, are
filtered out by arbitration ID.

Kp = 300 %/m: the valve at 100 % of its rated opening moves the piston at about
2.8 m/s, so the loop gain is about 8.4 1/s (time constant ~0.12 s), far below the
hydraulic resonance (~550 rad/s, lightly damped) and with a delay margin of ~0.18 s.

At the end (``--duration`` or SIGTERM/SIGINT) it prints one JSON line with what it saw.
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import time

import can
import cantools
from dbc_e2e import Checker, frames_until, next_counter, protect, spin_until

COMMAND = "ValveCommandFrame"
MOTION = "PlantMotion"
STATUS = "PlantStatus"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dbc", required=True, help="CAN matrix (DBC)")
    parser.add_argument("-i", "--interface", default="udp_multicast")
    parser.add_argument("-c", "--channel", default="239.74.163.2")
    parser.add_argument("--duration", type=float, default=3.0, help="run time [s]")
    parser.add_argument("--reference", type=float, default=0.1, help="position reference [m]")
    parser.add_argument("--kp", type=float, default=300.0, help="gain [%%/m] (default: 300)")
    parser.add_argument("--tolerance", type=float, default=1e-3,
                        help="band for the reported settling time [m] (default: 1e-3)")
    args = parser.parse_args(argv)

    db = cantools.database.load_file(args.dbc, database_format="dbc", strict=True)
    command = db.get_message_by_name(COMMAND)
    counter = 0
    raw_signals = {s.name: 0 for s in command.signals}
    listened = {m.frame_id: Checker(m) for m in db.messages if "Plant" in m.senders}
    motion_id = db.get_message_by_name(MOTION).frame_id
    status_id = db.get_message_by_name(STATUS).frame_id

    stop = {"now": False}

    def on_signal(signum, frame):
        stop["now"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    rejected = {"crc": 0, "counter": 0, "length": 0}
    plant_states: set[int] = set()
    last_status = None
    position = None
    t_first = None
    t_out_of_band = t_last_motion = None
    max_gap = 0.0
    sent = send_errors = overruns = own_heard = foreign = 0
    max_command = 0.0

    bus = can.Bus(interface=args.interface, channel=args.channel)
    period = 1e-3
    start = time.perf_counter()
    end = start + args.duration
    k = 1
    ticks = skipped = 0
    try:
        while not stop["now"]:
            deadline = start + k * period
            if deadline > end:
                break
            for msg in frames_until(bus, deadline):
                checker = listened.get(msg.arbitration_id)
                if checker is None:
                    if msg.arbitration_id == command.frame_id:
                        own_heard += 1  # our own transmission, echoed by the bus
                    else:
                        foreign += 1
                    continue
                verdict = checker.check(msg.data)
                if verdict != "ok":
                    rejected[verdict] += 1
                    continue
                values = checker.message.decode(bytes(msg.data), decode_choices=False)
                if msg.arbitration_id == motion_id:
                    now = time.perf_counter()
                    if t_last_motion is not None:
                        max_gap = max(max_gap, now - t_last_motion)
                    t_last_motion = now
                    position = float(values["PistonPosition"])
                    if t_first is None:
                        t_first = now
                    if abs(args.reference - position) > args.tolerance:
                        t_out_of_band = now
                elif msg.arbitration_id == status_id:
                    plant_states.add(int(values["PlantState"]))
                    last_status = {k_: int(v) for k_, v in values.items()}
            late, missed = spin_until(deadline, period)
            if late > period / 2:
                overruns += 1
            if missed:  # whole periods lost: skip them (never send late in a burst)
                skipped += missed
                k += missed
            u = 0.0 if position is None else args.kp * (args.reference - position)
            u = min(max(u, -100.0), 100.0)
            max_command = max(max_command, abs(u))
            values = dict(raw_signals, ValveCommand=u)
            counter = next_counter(command, counter)
            payload = protect(bytearray(command.encode(values, strict=True)), counter, command)
            try:
                bus.send(can.Message(arbitration_id=command.frame_id, data=payload,
                                     is_extended_id=command.is_extended_frame))
                sent += 1
            except can.CanError:
                send_errors += 1
            ticks += 1
            k += 1
    finally:
        bus.shutdown()

    frames = {checker.message.name: checker.accepted for checker in listened.values()}
    settled = None
    if t_first is not None and position is not None and abs(args.reference - position) <= args.tolerance:
        settled = 0.0 if t_out_of_band is None else t_out_of_band - t_first
    print(json.dumps({
        "role": "minimal-controller",
        "reference": args.reference,
        "kp": args.kp,
        "final_position": position,
        "final_error": None if position is None else args.reference - position,
        "settled_after_s": settled,
        "frames_received": sum(frames.values()),
        "frames_by_message": frames,
        "max_motion_gap_ms": 1e3 * max_gap,
        "crc_failures": rejected["crc"],
        "counter_repeats": rejected["counter"],
        "length_failures": rejected["length"],
        "plant_states": sorted(plant_states),
        "last_plant_status": last_status,
        "commands_sent": sent,
        "send_errors": send_errors,
        "overruns": overruns,
        "max_abs_command": max_command,
        "own_frames_heard": own_heard,
        "foreign_frames": foreign,
        "ticks": ticks,
        "skipped": skipped,
    }))
    return 0


if __name__ == "__main__":
    sys.exit(main())
