"""A machine controller that knows nothing but the DBC: commands the four sections of a machine.

It imports nothing from hydrahil: python-can for the bus, cantools for the matrix, the
``j1939`` package (can-j1939) for the J1939 stack (address claim, its threads and timers,
the transport protocol that reassembles multi-packet DM1, DM1 parsing). It claims its
address, sends each commanded section's AVnnC every 100 ms, and keeps the latest
POSnn, AVnnEF, AVnnMF, PUMPS and PRESS (decoded by the DBC, with their source) and every
DM1 it hears.
"""
from __future__ import annotations

import threading
import time

import cantools
import j1939
from j1939.diagnostic_messages import Dm1

COMMAND_PERIOD_S = 0.1
READ = ("POS", "AV", "PUMPS", "PRESS")


class MachineCommander:
    """The machine controller at J1939 address ``address`` on python-can ``interface``/``channel``."""

    def __init__(self, dbc_path: str, channel: str, address: int = 0x27, interface: str = "virtual"):
        database = cantools.database.load_file(dbc_path, strict=True)
        self.commands = {int(m.name[2:4]): m for m in database.messages if m.name.endswith("C") and
                         m.name.startswith("AV")}
        self.readable = {(m.frame_id >> 8) & 0x3FFFF: m for m in database.messages
                         if m.name.startswith(READ) and not m.name.endswith("C")}
        self.lock = threading.Lock()
        self.latest: dict[str, tuple[float, dict]] = {}
        self.history: dict[str, list[tuple[float, dict]]] = {}
        self.sources: dict[str, int] = {}
        self.dm1: list[tuple[int, list[tuple[int, int]]]] = []
        self.sent = 0
        self._commanding: dict[int, dict] = {}
        self.ecu = j1939.ElectronicControlUnit()
        self.ecu.connect(interface=interface, channel=channel)
        name = j1939.Name(arbitrary_address_capable=0, industry_group=2, vehicle_system_instance=0, vehicle_system=0,
                          function=0x83, function_instance=0, ecu_instance=0, manufacturer_code=0, identity_number=78)
        self.ca = j1939.ControllerApplication(name, address)
        self.ecu.add_ca(controller_application=self.ca)
        self.ca.subscribe(self._on_message)
        Dm1(self.ca).subscribe(self._on_dm1)
        self.ca.add_timer(COMMAND_PERIOD_S, self._send)
        self.ca.start()

    def claimed(self) -> bool:
        """Whether its address claim has gone through."""
        return self.ca.state == j1939.ControllerApplication.State.NORMAL

    def command(self, section: int, percent: float, failsafe: str = "Block") -> None:
        """Command ``section`` at a signed flow [%] (extend > 0, retract < 0, block at 0) every 100 ms."""
        state = "Block" if percent == 0 else "Extend" if percent > 0 else "Retract"
        with self.lock:
            self._commanding[section] = {"PortFlowCommand": abs(percent), "ResolutionMode": 0, "ValveState": state,
                                         "FailSafeMode": failsafe, "PortFlowCommandExtended": 0}

    def _send(self, cookie) -> bool:
        with self.lock:
            commanding = dict(self._commanding)
        if self.claimed():
            for section, values in commanding.items():
                message = self.commands[section]
                pgn = (message.frame_id >> 8) & 0x3FFFF
                self.ca.send_pgn(0, pgn >> 8, pgn & 0xFF, 3, list(message.encode(values)))
                self.sent += 1
        return True

    def _on_message(self, priority, pgn, source, timestamp, data) -> None:
        message = self.readable.get(pgn)
        if message is not None and len(data) == 8:
            decoded = message.decode(bytes(data), decode_choices=False)
            now = time.monotonic()
            with self.lock:
                self.latest[message.name] = (now, decoded)
                self.history.setdefault(message.name, []).append((now, decoded))
                self.sources[message.name] = source

    def _on_dm1(self, source, lamps, dtcs, timestamp) -> None:
        with self.lock:
            self.dm1.append((source, sorted((d["spn"], d["fmi"]) for d in dtcs)))

    def read(self, name: str) -> dict:
        """The latest message ``name`` decoded (empty before the first)."""
        with self.lock:
            return dict(self.latest.get(name, (0.0, {}))[1])

    def close(self) -> None:
        """Leave the bus: timers and the ECU's thread first, then the bus."""
        self.ca.remove_timer(self._send)
        self.ca.stop()
        self.ecu.stop()
        self.ecu.disconnect()
