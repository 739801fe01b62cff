"""A scripted section commander: the machine controller's bus side, without any control law.

:class:`SectionCommander` claims the machine controller's address (0x27) and, from a
script of ``(time [s], section, signed flow [%])``, sends each section's AVnnC every
100 ms while it commands it (extend for a positive flow, retract for a negative one,
block at 0, with the fail-safe mode given), and optionally PUMPC. It keeps what it hears,
for tests and benches to read.
"""
from __future__ import annotations

from collections.abc import Iterable

from hydrahil.bus.j1939 import Name
from hydrahil.bus.j1939_ecu import J1939Ecu
from hydrahil.bus.j1939_transport import Received
from hydrahil.devices.aux_valve import BLOCK, EXTEND, FAILSAFE_BLOCK, PGN_COMMAND, RETRACT, RawLayout, matrix_messages
from hydrahil.devices.pump_controller import PGN_PUMP_LIMITS

ADDRESS = 0x27
PRIORITY = 3
COMMAND_PERIOD_S = 0.1


class SectionCommander(J1939Ecu):
    """Sends AVnnC per a script.

    Parameters
    ----------
    script : iterable of (float, int, float or None)
        From time [s], section, signed flow [%] (None: stop sending to that section).
    failsafe : int
        Fail-safe mode commanded (0 block, 1 float).
    pump_limits : (float, float) or None
        PUMPC's pressure cut-off [bar] and flow limit [%], sent every 100 ms; None: no PUMPC.
    keep : bool
        Keep every parameter group heard in :attr:`heard`.
    """

    def __init__(self, script: Iterable[tuple[float, int, float | None]], failsafe: int = FAILSAFE_BLOCK,
                 pump_limits: tuple[float, float] | None = None, keep: bool = True, address: int = ADDRESS):
        super().__init__(Name(identity_number=0x2700, function=128, industry_group=2), address, 0.01,
                         label="commander")
        self.script = sorted(script, key=lambda step: step[0])
        self.failsafe = failsafe
        self.pump_limits = pump_limits
        self.keep = keep
        self.listens = None if keep else frozenset()
        messages = matrix_messages()
        self.command_layouts = {n: RawLayout(messages[f"AV{n:02d}C"]) for n in range(4)}
        self._pack_commands = {n: layout.packer(("PortFlowCommand",), ("ResolutionMode", "ValveState", "FailSafeMode",
                                                                       "PortFlowCommandExtended"))
                               for n, layout in self.command_layouts.items()}
        self.limits_layout = RawLayout(messages["PUMPC"])
        self.commanding: dict[int, float | None] = {}
        self.heard: list[Received] = []
        self.sent = 0
        self._next_command = 0.0

    def device_tick(self, now: float) -> None:
        """Take the script's steps due; every 100 ms the commands (and PUMPC) held."""
        while self.script and self.script[0][0] <= now + 1e-9:
            _, section, percent = self.script.pop(0)
            self.commanding[section] = percent
            self._next_command = now   # a new command goes out at once
        if now + 1e-9 < self._next_command:
            return
        self._next_command = now + COMMAND_PERIOD_S
        for section, percent in self.commanding.items():
            if percent is not None:
                self.sent += self.send_pg(PGN_COMMAND + section, self.command(section, percent), now, priority=PRIORITY)
        if self.pump_limits is not None:
            layout = self.limits_layout
            cutoff, flow = self.pump_limits
            self.send_pg(PGN_PUMP_LIMITS, layout.pack({"PressureCutOff": layout.raw("PressureCutOff", cutoff),
                                                       "FlowLimit": layout.raw("FlowLimit", flow)}), now,
                         priority=PRIORITY)

    def command(self, section: int, percent: float) -> bytes:
        """AVnnC of ``section`` for a signed flow [%]."""
        state = BLOCK if percent == 0 else EXTEND if percent > 0 else RETRACT
        return self._pack_commands[section](abs(percent), 0, state, self.failsafe, 0xFFFF)

    def on_message(self, message: Received) -> None:
        """Keep what it hears (when asked to)."""
        if self.keep:
            self.heard.append(message)

    def from_source(self, pgn: int, source: int) -> list[Received]:
        """The groups of ``pgn`` heard from ``source``."""
        return [m for m in self.heard if m.pgn == pgn and m.source == source]
