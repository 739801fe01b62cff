"""The hydraulics' coming ticks integrated ahead give the plant one call per tick gives, bit for bit."""
import numpy as np

from hydrahil.machine.emulator_ahead import TicksAhead
from hydrahil.plants.machine.plant import MachinePlant
from hydrahil.plants.machine.presets import preset

PHASE, PERIOD = 0.7e-3, 1e-3 * (1 + 23e-6)


def _tick_times(count):
    return [PHASE + n * PERIOD for n in range(count)]


def _plants():
    return MachinePlant(preset("excavator")), MachinePlant(preset("excavator"))


def _same(a, b):
    assert a.state == b.state and a.t == b.t and a.substeps_used == b.substeps_used and a.end_stop == b.end_stop
    assert np.array_equal(a.flows(), b.flows()) and a.sensors() == b.sensors()


def test_reads_between_ticks_and_a_command_change_give_the_plant_of_one_call_per_tick():
    plain, ahead_plant = _plants()
    ahead = TicksAhead(PHASE, PERIOD)
    last, ticks = 0.0, 0
    for batch, command in [(1, 40.0), (3, 40.0), (2, 40.0), (7, -30.0), (1, -30.0), (40, -30.0), (5, 10.0)]:
        for plant in (plain, ahead_plant):
            plant.apply_command({plant.signals[0]: command, plant.signals[3]: command / 2})
        held = []
        for t in _tick_times(ticks + batch)[ticks:]:
            held.append(t - last)
            last = t
        ticks += batch
        for dt in held:
            plain.advance_each([dt])
        ahead.advance(ahead_plant, held, ticks, last)
        _same(plain, ahead_plant)
    assert ahead.used == ticks
    assert ahead.computed > ahead.used            # the rows ahead of each command change were dropped


def test_ticks_off_the_schedule_are_integrated_as_they_come():
    plain, ahead_plant = _plants()
    ahead = TicksAhead(PHASE, PERIOD)
    for plant in (plain, ahead_plant):
        plant.apply_command({plant.signals[1]: 70.0})
    held = [1.3e-3, 0.9e-3, 1e-3]
    plain.advance_each(held)
    ahead.advance(ahead_plant, held, len(held), sum(held))
    _same(plain, ahead_plant)
