"""The modelled link keeps each J1939 node's filter answers per identifier: a node that moves by
Commanded Address is asked anew, so frames to its new address reach it."""
from hydrahil.bus.j1939 import PGN_REQUEST
from hydrahil.bus.j1939_diagnostics import PGN_DM1
from hydrahil.bus.j1939_ecu import PGN_COMMANDED_ADDRESS
from hydrahil.bus.link import CanLink
from hydrahil.machine.emulator import build_machine_emulator
from hydrahil.machine.emulator_commander import SectionCommander
from hydrahil.runtime.lockstep import drive_nodes

NEW_ADDRESS = 0x91


class RequestsAroundAMove(SectionCommander):
    """Requests DM1 from ``NEW_ADDRESS`` at 0.3 s (nobody there yet), moves the section named
    ``name`` there at 0.5 s, and requests DM1 from it again at 1.0 s."""

    def __init__(self, name):
        super().__init__([(0.1, 1, 50.0)])
        self.name, self.done = name, set()

    def device_tick(self, now):
        super().device_tick(now)
        request = PGN_DM1.to_bytes(3, "little")
        for at, pgn, data in ((0.3, PGN_REQUEST, request), (1.0, PGN_REQUEST, request),
                              (0.5, PGN_COMMANDED_ADDRESS, self.name.to_bytes() + bytes([NEW_ADDRESS]))):
            if at not in self.done and now >= at:
                destination = NEW_ADDRESS if pgn == PGN_REQUEST else 0xFF
                if self.send_pg(pgn, data, now, destination, priority=6):
                    self.done.add(at)


def test_a_moved_section_answers_a_request_to_its_new_address():
    emulator = build_machine_emulator("excavator")
    valve = emulator.valves[1]
    commander = RequestsAroundAMove(valve.claim.name)
    drive_nodes({**emulator.nodes, "controller": commander}, CanLink(250_000), 1.5)
    assert valve.address == NEW_ADDRESS and len(valve.moves) == 1
    assert commander.done == {0.3, 0.5, 1.0}
    assert valve.requests_answered == 1                    # the request after the move, not the one before
    answers = [m for m in commander.heard if m.pgn == PGN_DM1 and m.source == NEW_ADDRESS and m.time > 1.0]
    assert answers and answers[0].time < 1.01
