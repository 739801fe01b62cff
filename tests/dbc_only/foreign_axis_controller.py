"""A position controller that knows nothing but a foreign axis matrix (no E2E, 29-bit IDs, mm).

It imports nothing from hydrahil: python-can for the bus, cantools for the matrix. Every
``period_s`` (by default ``VALVE_CMD``'s cycle time in the DBC) it sends ``VALVE_CMD`` with

    SpoolSetpoint [%] = kp * (reference - Position),  saturated at +-100 %,  Enable = 1

from the newest ``CYL_POS`` frame (0 % until the first one). kp = 0.3 %/mm (300 %/m):
a loop time constant of about 0.12 s with the valve-cylinder drive, far below its
hydraulic resonance.

Use it in a thread (:class:`AxisController`) or as a process (``main``: until
``--duration`` or SIGTERM, then one JSON line with what it saw).
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time

import can
import cantools


class AxisController:
    """P position control on the foreign matrix, in a thread of its own.

    Parameters
    ----------
    dbc : str
        The foreign matrix.
    interface, channel : str
        python-can bus.
    reference_mm : float
        Position reference [mm].
    period_s : float, optional
        Command cycle [s]; default: ``VALVE_CMD``'s ``GenMsgCycleTime`` in the DBC.
    """

    def __init__(self, dbc: str, interface: str, channel: str, reference_mm: float = 100.0,
                 kp: float = 0.3, period_s: float | None = None):
        db = cantools.database.load_file(dbc, database_format="dbc", strict=True)
        self.position_message = db.get_message_by_name("CYL_POS")
        self.command = db.get_message_by_name("VALVE_CMD")
        if period_s is None:
            period_s = self.command.cycle_time * 1e-3
        self.bus = can.Bus(interface=interface, channel=channel)
        self.reference_mm, self.kp, self.period_s = reference_mm, kp, period_s
        self.position_mm: float | None = None
        self.positions_heard = 0
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="foreign-axis-controller")

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()
        self.bus.shutdown()

    def _run(self) -> None:
        deadline = time.perf_counter()
        while not self._stop.is_set():
            deadline += self.period_s
            while True:
                msg = self.bus.recv(timeout=max(0.0, deadline - time.perf_counter()))
                if msg is None:
                    break
                if msg.is_extended_id and msg.arbitration_id == self.position_message.frame_id:
                    self.position_mm = float(self.position_message.decode(bytes(msg.data))["Position"])
                    self.positions_heard += 1
            u = 0.0 if self.position_mm is None else self.kp * (self.reference_mm - self.position_mm)
            u = min(max(u, -100.0), 100.0)
            data = self.command.encode({"SpoolSetpoint": u, "Enable": 1}, strict=True)
            self.bus.send(can.Message(arbitration_id=self.command.frame_id, is_extended_id=True, data=data))
            self.sent += 1
            if time.perf_counter() > deadline + 10 * self.period_s:
                deadline = time.perf_counter()  # fell behind: skip, never send in a burst


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dbc", required=True)
    parser.add_argument("-i", "--interface", default="udp_multicast")
    parser.add_argument("-c", "--channel", default="239.74.163.2")
    parser.add_argument("--duration", type=float, default=10.0, help="run time [s]")
    parser.add_argument("--reference-mm", type=float, default=100.0)
    args = parser.parse_args(argv)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    controller = AxisController(args.dbc, args.interface, args.channel, args.reference_mm)
    controller.start()
    done.wait(args.duration)
    controller.stop()
    print(json.dumps({"role": "foreign-axis-controller", "period_s": controller.period_s,
                      "position_mm": controller.position_mm,
                      "positions_heard": controller.positions_heard, "commands_sent": controller.sent}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
