"""The machine against scipy's Radau (rtol 1e-9) on a right-hand side written apart from the
package's (machine_reference.py), interval by interval on the same held section commands."""
import math

import numpy as np
import pytest
from machine_reference import FUNCTION_STATES, PUMP_STATES, radau_run, rhs

from hydrahil.plants.machine.model import evaluated
from hydrahil.plants.machine.plant import MachinePlant
from hydrahil.plants.machine.presets import excavator, tractor

DT = 1e-3


def excavator_commands(k):
    """Boom up then down against gravity, arm in a sine, bucket in a square wave, swing started
    and braked at its reliefs: more than the pump delivers for most of the run."""
    t = k * DT
    boom = 1.0 if 0.02 <= t < 0.15 else (-0.8 if 0.2 <= t < 0.3 else 0.0)
    arm = math.sin(2 * math.pi * t / 0.25)
    bucket = 1.0 if (t // 0.1) % 2 == 0 else -1.0
    swing = 1.0 if 0.03 <= t < 0.2 else -1.0
    return np.array([boom, arm, bucket, swing])


def tractor_commands(k):
    """The lift against its load, tilt and top link reversing, the fan spun up: twice the pump's flow."""
    t = k * DT
    lift = 1.0 if t < 0.2 else -0.6
    tilt = 1.0 if (t // 0.08) % 2 == 0 else -1.0
    top_link = 0.8 * math.sin(2 * math.pi * t / 0.15)
    fan = min(t / 0.05, 1.0)
    return np.array([lift, tilt, top_link, fan])


#: The excavator runs 95 ms: beyond, Radau at rtol 1e-9 stalls in tiny steps where the LS pump's
#: anti-wind-up switches on and off (the PI's integral frozen at full displacement).
CASES = {
    "excavator": (excavator, {"boom": 0.6, "arm": 0.5, "bucket": 0.4}, excavator_commands, 95),
    "tractor": (tractor, {"lift": 0.2, "tilt": 0.2, "top_link": 0.1}, tractor_commands, 300),
}


def test_reference_rhs_equals_the_model_at_random_states():
    rng = np.random.default_rng(7)
    for make in (excavator, tractor):
        params = make()
        worst = 0.0
        for _ in range(200):
            y = np.array(MachinePlant(params).state)
            y[0], y[1], y[2] = rng.uniform(1e5, 3.9e7), rng.uniform(0.0, 1.0), rng.uniform(-0.2, 1.2)
            for i, f in enumerate(params.functions):
                at = PUMP_STATES + i * FUNCTION_STATES
                y[at] = rng.uniform(0.0, f.stroke)
                y[at + 1] = rng.uniform(-0.5, 0.5)
                y[at + 2:at + 4] = rng.uniform(-2e5, 3.9e7, 2)
                y[at + 4] = rng.uniform(-1.0, 1.0)
            u = rng.uniform(-1.2, 1.2, len(params.functions))
            model = evaluated(y, u, params.values)[0]
            reference = rhs(0.0, y, u, params)
            worst = max(worst, float(np.max(np.abs(model - reference) / (np.abs(reference) + 1e-9))))
        print(f"{params.names}: largest relative |rhs_model - rhs_reference| = {worst:.1e}")
        assert worst < 1e-6   # the linkage's finite differences; everything else is the same arithmetic


@pytest.mark.parametrize("case", CASES)
def test_held_intervals_match_radau(case):
    make, positions, commands_of, steps = CASES[case]
    params = make()
    plant = MachinePlant(params, positions)
    start = np.array(plant.state)
    commands, states, substeps = [], [start], []
    for k in range(steps):
        u = commands_of(k)
        commands.append(u)
        plant.apply_command({signal: 100.0 * c for signal, c in zip(plant.signals, u, strict=True)})
        plant.advance(DT)
        assert not plant.end_stop
        states.append(np.array(plant.state))
        substeps.append(plant.substeps_used)
    emulator = np.array(states)
    reference = radau_run(params, start, commands, DT)
    pressures_error = 0.0
    for i, f in enumerate(params.functions):
        at = PUMP_STATES + i * FUNCTION_STATES
        travel = np.ptp(reference[:, at])
        assert travel > (1e-5 if f.is_motor else 1e-4), f"{f.name} hardly moved: {travel}"
        error = float(np.max(np.abs(emulator[:, at] - reference[:, at])))
        print(f"{case} {f.name}: travel {travel:.4g} {'rad' if f.is_motor else 'm'}, max |x - x_radau| {error:.3g}")
        # a cylinder within 1 um; a motor within 1 urad or 1e-6 of its travel (the fan turns 17 rad)
        assert error < (max(1e-6 * travel, 1e-6) if f.is_motor else 1e-6)
        pressures_error = max(pressures_error, float(np.max(np.abs(emulator[:, at + 2:at + 4]
                                                                   - reference[:, at + 2:at + 4]))))
    pump_error = float(np.max(np.abs(emulator[:, 0] - reference[:, 0])))
    print(f"{case}: ports within {pressures_error:.1f} Pa, pump within {pump_error:.1f} Pa; substeps "
          f"{min(substeps)}..{max(substeps)} per ms; pump pressure {reference[:, 0].min() * 1e-5:.0f}.."
          f"{reference[:, 0].max() * 1e-5:.0f} bar")
    assert pressures_error < 1e3 and pump_error < 2e3
