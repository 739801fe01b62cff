"""A third node on the bus that knows only the DBC: random payloads and 29-bit impostors.

The babbler (``tests/dbc_only/babbler.py``, measured by ``python -m bench.babbler``) sends
2500 frames/s on the matrix's own IDs with random bytes. With every message in profile 2
about one frame in 256 passed the 8-bit CRC by chance and 2 of 16 counter values passed
the check after it: 10 seeded 2 s runs moved the piston 0.002-13.8 mm off its setpoint,
5 of them by more than 0.1 mm (1.4, 3.7, 3.7, 13.8, 13.8 mm). With the command and the
sensor messages in profile 5 (CRC-16: one random frame in 65536) all 10 stay at the 3.3 um
of the run without babbler.
"""
import re

import can
import cantools

from bench.babbler import babbler_class, run_babbler, run_with
from hydrahil.drives import VALVE_CYLINDER
from hydrahil.metrics.recording import read_recording
from hydrahil.nodes.plant_node import PlantState

SEEDS = 10
BOUND_M = 1e-4  # largest deviation a babbler may cause [m]
#: Messages of the matrix the babbler spreads its frames over; one of them is the plant's command.
MESSAGES = len(cantools.database.load_file(str(VALVE_CYLINDER.dbc)).messages)


def test_random_payloads_on_the_matrix_ids_do_not_move_the_piston():
    quiet = run_babbler(None)
    assert quiet.deviation_m < 1e-5
    for seed in range(SEEDS):
        run = run_babbler(seed, duration_s=2.0, rate_hz=2500.0)
        assert run.plant_rejected > 0.8 * run.sent / MESSAGES and run.controller_rejected > 1800, run  # it babbled
        assert run.fail_safe_entries == 0 and run.stale_entries == 0, run       # and the loop kept running
        assert run.deviation_m < BOUND_M, run


def test_a_29_bit_impostor_of_the_command_is_foreign_to_the_plant_and_to_analyze(tmp_path):
    # well-formed ValveCommandFrame payloads (valid CRC and counter, +100 %) under ID 0x80 extended
    matrix = cantools.database.load_file(str(VALVE_CYLINDER.dbc))
    impostor = babbler_class()(matrix, 1000.0, impostor="ValveCommandFrame")
    path = tmp_path / "impostor.log"
    logger = can.Logger(str(path))
    try:
        deviation, plant, _ = run_with(impostor, duration_s=1.0, logger=logger)
    finally:
        logger.stop()
    assert impostor.sent >= 999
    assert deviation < 1e-5 and plant.state is PlantState.RUNNING  # without the ID format: the end stop
    assert sum(plant.inbox.rejected.values()) == 0
    recording = read_recording(path, plant.codec)
    assert impostor.sent - 1 <= recording.foreign <= impostor.sent  # the last one may still be on the wire
    assert plant.inbox.foreign >= recording.foreign  # (and the controller's heartbeats)
    assert len(recording.tracks["ValveCommandFrame"].times) == plant.inbox.accepted
    assert sum(recording.rejected.values()) == 0



def test_replayed_old_frames_do_not_move_the_piston():
    # every 0.4 ms one of the matrix's frames heard 100 ms or more before, sent again: valid CRC,
    # stale counter (profile 2 everywhere: 6.1 and 6.6 mm, 78 and 97 fail-safe entries; now 0.003 mm, none)
    matrix = cantools.database.load_file(str(VALVE_CYLINDER.dbc))
    for seed in range(2):
        replayer = babbler_class()(matrix, 2500.0, seed, replay_s=0.1)
        deviation, plant, _ = run_with(replayer, duration_s=2.0)
        assert replayer.sent > 4500 and plant.inbox.rejected["wrong_sequence"] > 1000  # it did replay
        assert deviation < BOUND_M, deviation


def test_random_payloads_on_another_id_range_are_foreign_and_harmless(tmp_path):
    """The babbler on the matrix's messages moved 0x400 up (0x480..0x581): nothing is checked, nothing moves."""
    def moved(line):   # the message number in BO_, CM_ BO_/SG_, BA_ ... BO_ and VAL_ lines
        return re.sub(r"(^(?:BO_|CM_ BO_|CM_ SG_|VAL_) |BO_ )(\d+)", lambda m: f"{m[1]}{int(m[2]) + 0x400}", line)

    text = "\n".join(moved(line) for line in VALVE_CYLINDER.dbc.read_text().splitlines())
    path = tmp_path / "elsewhere.dbc"
    path.write_text(text)
    elsewhere = cantools.database.load_file(str(path))
    assert min(m.frame_id for m in elsewhere.messages) == 0x480
    babbler = babbler_class()(elsewhere, 2500.0, 0)
    deviation, plant, controller = run_with(babbler, duration_s=2.0)
    assert babbler.sent > 4500 and plant.inbox.foreign + controller.inbox.foreign >= babbler.sent
    assert sum(plant.inbox.rejected.values()) == sum(controller.inbox.rejected.values()) == 0
    assert deviation < 1e-5 and plant.fail_safe_entries == 0, deviation
