"""A machine controller that knows nothing but the DBC: commands one ISO 11783-7 valve section.

It imports nothing from hydrahil: python-can for the bus, cantools for the matrix, the
``j1939`` package (can-j1939) for the J1939 stack (its ECU's threads and timers, the
transport protocol, DM1 parsing). It sends AVnnC every 100 ms while commanding, and
keeps the latest AVnnEF and AVnnMF (decoded by the DBC) and every DM1 it hears.
"""
from __future__ import annotations

import threading

import cantools
import j1939
from j1939.diagnostic_messages import Dm1

COMMAND_PERIOD_S = 0.1


class ValveCommander:
    """The commanding side of valve section ``section`` at J1939 address ``address``."""

    def __init__(self, dbc_path: str, channel: str, section: int, address: int = 0x27, interface: str = "virtual"):
        database = cantools.database.load_file(dbc_path, strict=True)
        self.command_message = database.get_message_by_name(f"AV{section:02d}C")
        self.status = {(m.frame_id >> 8) & 0x3FFFF: m for m in database.messages
                       if m.name in (f"AV{section:02d}EF", f"AV{section:02d}MF")}
        self.lock = threading.Lock()
        self.latest: dict[str, dict] = {}
        self.sources: set[int] = set()
        self.dm1: list[tuple[int, list[tuple[int, int]]]] = []
        self.sent = 0
        self._command: dict | None = None
        self.ecu = j1939.ElectronicControlUnit()
        self.ecu.connect(interface=interface, channel=channel)
        name = j1939.Name(arbitrary_address_capable=0, industry_group=2, vehicle_system_instance=0, vehicle_system=0,
                          function=0x83, function_instance=0, ecu_instance=0, manufacturer_code=0, identity_number=77)
        self.ca = j1939.ControllerApplication(name, address, bypass_address_claim=True)
        self.ecu.add_ca(controller_application=self.ca)
        self.ca.subscribe(self._on_message)
        Dm1(self.ca).subscribe(self._on_dm1)
        self.ca.add_timer(COMMAND_PERIOD_S, self._send)

    def command(self, flow_percent: float, state: str, failsafe: str = "Block") -> None:
        """Command ``flow_percent`` in ``state`` (Block, Extend, Retract, Float) every 100 ms from now on."""
        with self.lock:
            self._command = {"PortFlowCommand": flow_percent, "ResolutionMode": 0, "ValveState": state,
                             "FailSafeMode": failsafe, "PortFlowCommandExtended": 0}

    def silence(self) -> None:
        """Stop sending commands (as a controller that died)."""
        with self.lock:
            self._command = None

    def _send(self, cookie) -> bool:
        with self.lock:
            command = self._command
        if command is not None:
            data = self.command_message.encode(command)
            pgn = (self.command_message.frame_id >> 8) & 0x3FFFF
            self.ca.send_pgn(0, pgn >> 8, pgn & 0xFF, 3, list(data))
            self.sent += 1
        return True

    def _on_message(self, priority, pgn, source, timestamp, data) -> None:
        message = self.status.get(pgn)
        if message is not None and len(data) == 8:
            with self.lock:
                self.latest[message.name[4:]] = message.decode(bytes(data), decode_choices=True)
                self.sources.add(source)

    def _on_dm1(self, source, lamps, dtcs, timestamp) -> None:
        with self.lock:
            self.dm1.append((source, sorted((d["spn"], d["fmi"]) for d in dtcs)))

    def read(self, kind: str) -> dict:
        """The latest ``EF`` or ``MF`` message decoded (empty before the first)."""
        with self.lock:
            return dict(self.latest.get(kind, {}))

    def close(self) -> None:
        """Leave the bus."""
        self.ecu.disconnect()
