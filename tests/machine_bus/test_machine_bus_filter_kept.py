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


def _filtered_traffic(filtered: bool) -> list:
    """Three senders under jitter to receivers of which two filter (one kept, one asked each time),
    three more attached on the way (filtering, kept): every delivery, in order."""
    import can

    def odd(can_id, extended, remote):
        return can_id % 2 == 1

    def low(can_id, extended, remote):
        return can_id < 0x104

    link = CanLink(500_000, seed=7, latency_s=1e-4, jitter_s=4e-4)
    link.add_node("odd", accepts=odd if filtered else None, accepts_kept=True)
    link.add_node("low", accepts=low if filtered else None)
    out = []
    for k in range(600):
        if k in (150, 300, 450):
            link.add_node(f"late{k}", accepts=odd if filtered else None, accepts_kept=True)
        t = k * 2e-4
        for sender, can_id in (("a", 0x100 + k % 7), ("b", 0x101 + 2 * (k % 3)), ("odd", 0x0F0 + k % 5)):
            link.submit(sender, can.Message(arbitration_id=can_id, is_extended_id=False, data=bytes([k & 0xFF] * 4)), t)
        out += link.advance((k + 1) * 2e-4)
    out += link.advance(1.0)
    return [(d.receiver, d.sender, d.msg.arbitration_id, bytes(d.msg.data), d.tx_start, d.time) for d in out]


def test_filtered_receivers_get_their_frames_at_the_times_and_in_the_order_of_an_unfiltered_link():
    takes = {"odd": lambda can_id: can_id % 2 == 1, "low": lambda can_id: can_id < 0x104,
             **{f"late{k}": lambda can_id: can_id % 2 == 1 for k in (150, 300, 450)}}
    unfiltered = _filtered_traffic(False)
    for receiver in {row[0] for row in unfiltered}:   # a receiver's arrivals keep the bus order
        starts = [row[4] for row in unfiltered if row[0] == receiver]
        assert starts == sorted(starts)
    expected = [row for row in unfiltered if row[0] not in takes or takes[row[0]](row[2])]
    assert len(expected) < len(unfiltered) and {row[0] for row in expected} >= set(takes)
    assert _filtered_traffic(True) == expected


def test_a_node_attached_late_waits_for_no_arrival_before_it_came():
    import can

    link = CanLink(500_000, latency_s=10e-3)
    link.add_node("a")
    link.add_node("b", accepts=lambda can_id, extended, remote: True, accepts_kept=True)
    link.submit("a", can.Message(arbitration_id=0x100, is_extended_id=False, data=b"1"), 0.0)
    link.advance(1e-3)            # on the wire, arriving at b 10 ms later
    link.latency_s = 0.0
    link.add_node("c", accepts=lambda can_id, extended, remote: True, accepts_kept=True)
    link.submit("a", can.Message(arbitration_id=0x100, is_extended_id=False, data=b"2"), 2e-3)
    arrivals = {(d.receiver, bytes(d.msg.data)): d.time for d in link.advance(1.0)}
    assert arrivals[("b", b"2")] == arrivals[("b", b"1")] > 10e-3      # b keeps the bus order
    assert arrivals[("c", b"2")] < 3e-3                                   # c had heard nothing before
