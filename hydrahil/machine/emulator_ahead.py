"""The hydraulics' coming lockstep ticks integrated ahead, in one compiled call, and handed out as they pass.

In lockstep the hydraulics tick every 1 ms at times the driver states beforehand
(``phase + n * period``) and the plant's commands change only when a device sets them.
:class:`TicksAhead` integrates the held ticks and a window of the coming ones
(:func:`~hydrahil.plants.machine.model.advance_trajectory`) and, while the plant stays as
it left it (the same parameters, commands, state and time), gives each later read the row
of the ticks passed: the states, flows and sensors one call per tick gives, bit for bit.
A device that changes the commands drops the rows still ahead; the window follows how long
the commands held (:data:`MIN_AHEAD` to :data:`MAX_AHEAD` ticks).
"""
from __future__ import annotations

import numpy as np

from hydrahil.plants.machine.model import ADVANCE_TRAJECTORY, advance_trajectory_compiled, flow_size, state_size
from hydrahil.plants.machine.plant import MachinePlant
from hydrahil.plants.machine.readings import sensor_size

#: Fewest and most ticks integrated ahead of the held ones.
MIN_AHEAD, MAX_AHEAD = 0, 32


class TicksAhead:
    """The plant's coming ticks at ``phase_s + n * period_s`` [s], n = 0, 1, ..., integrated ahead.

    Attributes
    ----------
    window : int
        Ticks integrated ahead of the held ones at the next call of the kernel.
    calls, computed, used : int
        Kernel calls, the ticks they integrated, and the ticks of them handed to the plant (the
        rest was dropped).
    """

    def __init__(self, phase_s: float, period_s: float):
        ADVANCE_TRAJECTORY.resolve()   # compiled now, not after its first Python calls
        self.phase_s, self.period_s = phase_s, period_s
        self.window = MIN_AHEAD
        self.calls = self.computed = self.used = 0
        self._dts: list[float] = []
        self._finite = 0     # rows of finite states
        self._next = 0       # first row not handed out
        self._held_rows = 0  # rows of the ticks held when they were computed
        self._rows: tuple[np.ndarray, ...] = ()
        self._params: object = None
        self._values: np.ndarray | None = None
        self._commands = b""
        self._state: list[float] = []
        self._t = 0.0

    def advance(self, plant: MachinePlant, held: list[float], ticks: int, last: float) -> None:
        """Bring ``plant`` through the ``held`` intervals [s] of its ticks so far, ``ticks`` of them,
        the last one at ``last`` [s]: from the rows ahead, or anew."""
        if self._take(plant, held):
            return
        self._compute(plant, held, ticks, last)
        if not self._take(plant, held):
            plant.advance_each(held)   # a state not finite within the held ticks: its error as ever

    def coming(self, ticks: int, last: float, count: int) -> list[float]:
        """The intervals [s] of the ``count`` ticks after the first ``ticks``, the last of those at
        ``last`` [s], as the ticks take them (the time of a tick minus that of the one before)."""
        dts = []
        for n in range(ticks, ticks + count):
            t = self.phase_s + n * self.period_s
            dts.append(t - last)
            last = t
        return dts

    def _take(self, plant: MachinePlant, held: list[float]) -> bool:
        start, end = self._next, self._next + len(held)
        if (end > self._finite or self._dts[start:end] != held or plant.params is not self._params
                or plant.params.values is not self._values or plant.t != self._t or plant.state != self._state
                or plant.commands.tobytes() != self._commands):
            return False
        xs, flows, sensors, substeps, touched = self._rows
        row = end - 1
        plant.adopt_advance(held, xs[row], flows[row], sensors[row], int(substeps[row]), bool(touched[row]))
        self._next = end
        self.used += len(held)
        self._state, self._t = list(plant.state), plant.t
        return True

    def _compute(self, plant: MachinePlant, held: list[float], ticks: int, last: float) -> None:
        if self._dts:   # as many as the last rows served, a quarter more; twice as many when all were
            served = self._next - self._held_rows
            ran_out = self._next >= len(self._dts)
            self.window = min(MAX_AHEAD, max(MIN_AHEAD, max(1, 2 * self.window) if ran_out else served + served // 4))
        dts = held + self.coming(ticks, last, self.window)
        values = plant.params.values
        count, size = len(dts), state_size(values)
        rows = (np.empty((count, size)), np.empty((count, flow_size(values))), np.empty((count, sensor_size(values))),
                np.empty(count), np.empty(count))
        self._dts, self._finite, self._next = [], 0, 0
        try:
            finite = advance_trajectory_compiled(np.array(plant.state, dtype=float), plant.commands, values,
                                                 np.array(dts, dtype=float), *rows)
        except (ArithmeticError, ValueError):
            return   # the plant's own call reports it
        self.calls += 1
        self.computed += count
        self._dts, self._finite, self._rows, self._held_rows = dts, finite, rows, len(held)
        self._params, self._values, self._commands = plant.params, values, plant.commands.tobytes()
        self._state, self._t = list(plant.state), plant.t
