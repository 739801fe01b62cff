"""The one bus-free sampled loop of a plant and a law: exact sensor values, no quantisation.

Every cycle of ``T = law.cycle_s`` the law gets the plant's sensor signals (exact, in
DBC units) and the reference; its command reaches the plant ``delay_cycles`` cycles
later and is held for one cycle. Before the first command arrives the plant holds its
fail-safe input.

* ``delay_cycles = 0``: the book's sampled loop (a 1 ms Simulink sample time);
* ``delay_cycles = 1, advance_first = True``: the emulator nodes' timing without the
  bus. The plant node ticks by advancing one cycle and then publishing, so the first
  sample is taken after one cycle; the command computed from it acts one cycle later.
  Lockstep runs over an ideal link with an infinite-resolution matrix reproduce it
  exactly (``tests/runtime/test_lockstep.py``).

The plant integrates with its own method: the emulator's fixed-step RK4 (checked
against Radau in the tests) or, in :mod:`hydrahil.sim.ideal`, scipy's ``solve_ivp``.
"""
from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hydrahil.controllers.base import ControlLaw
from hydrahil.errors import ConfigError
from hydrahil.plants.base import Plant


@dataclass(frozen=True)
class SampledRun:
    """Samples of one run.

    Attributes
    ----------
    t : ndarray
        Sample times since the start [s].
    reference : ndarray
        The reference the law was given at each sample [SI]; evaluated at ``t - t[0]``
        (the controller's clock starts at its first sample).
    signals : dict of ndarray
        Every sensor signal per sample [DBC units].
    command : dict of ndarray
        Each command signal per cycle, as computed by the law [DBC units].
    tracked : str
        Name of the signal compared with the reference.
    """

    t: np.ndarray
    reference: np.ndarray
    signals: dict
    command: dict
    tracked: str = "PistonPosition"

    @property
    def position(self) -> np.ndarray:
        """The tracked signal per sample (the piston position [m] by default)."""
        return self.signals[self.tracked]

    @property
    def error(self) -> np.ndarray:
        """``r - x`` [SI]."""
        return self.reference - self.position


def run_sampled_loop(plant: Plant, law: ControlLaw, reference: Callable[[float], float], t_end: float,
                     delay_cycles: int = 0,
                     advance_first: bool = False, tracked: str = "PistonPosition") -> SampledRun:
    """Run ``law`` on ``plant`` for ``t_end`` seconds (whole cycles).

    Parameters
    ----------
    plant : Plant
        A fresh plant; it starts from its present state with the fail-safe input.
    law : ControlLaw
        Reset first; stepped every ``law.cycle_s``.
    reference : callable
        ``r(t)`` [SI], ``t`` counted from the first sample.
    t_end : float
        Run length [s].
    delay_cycles : int
        Cycles between sampling and the command acting.
    advance_first : bool
        Advance the plant one cycle before its first sample (the plant node's tick).
    tracked : str
        Sensor signal compared with the reference.
    """
    if delay_cycles < 0:
        raise ConfigError(f"delay_cycles must be >= 0, got {delay_cycles}")
    law.reset()
    plant.fail_safe()
    cycle = law.cycle_s
    n = round(t_end / cycle)
    clock = np.arange(n) * cycle
    r = np.array([float(reference(tk)) for tk in clock])
    samples: dict[str, list[float]] = {}
    commands: dict[str, list[float]] = {}
    waiting: deque = deque()
    if advance_first:
        plant.advance(cycle)
    for k in range(n):
        signals = plant.sensors()
        for name, value in signals.items():
            samples.setdefault(name, []).append(value)
        out = law.step(signals, r[k])
        for name, value in out.items():
            commands.setdefault(name, []).append(value)
        waiting.append(out)
        if len(waiting) > delay_cycles:
            plant.apply_command(waiting.popleft())
        plant.advance(cycle)
    t = clock + cycle if advance_first else clock
    return SampledRun(t, r, {name: np.asarray(v) for name, v in samples.items()},
                      {name: np.asarray(v) for name, v in commands.items()}, tracked)
