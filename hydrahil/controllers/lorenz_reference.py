"""A chaotic position reference [m] for the tracking tests of chapter 3.

The book tracks a chaotic trajectory without saying how it was made. This one is the
x component of the Lorenz system (sigma 10, rho 28, beta 8/3), slowed down by
``time_scale``, scaled so that |x| = 20 maps to ``amplitude``, and started at an
upward zero crossing on the attractor, so that it begins at ``offset`` and is smooth.
"""
from __future__ import annotations

import functools
import math

import numpy as np
from scipy.integrate import solve_ivp

from hydrahil.controllers.references import Reference

#: Lorenz parameters (the classical chaotic set).
LORENZ_SIGMA, LORENZ_RHO, LORENZ_BETA = 10.0, 28.0, 8.0 / 3.0
#: |x| of the Lorenz attractor that maps to the amplitude [-].
LORENZ_X_SCALE = 20.0


def _lorenz(t, s):
    x, y, z = s
    return [LORENZ_SIGMA * (y - x), x * (LORENZ_RHO - z) - y, x * y - LORENZ_BETA * z]


class LorenzReference(Reference):
    """``offset + amplitude * x_L(time_scale * t) / 20`` [m] for ``t`` in [0, duration_s].

    The Lorenz state is computed once on a 1 ms grid (solve_ivp, rtol 1e-10) and x is
    interpolated between grid points by cubic Hermite with its exact slope
    ``sigma (y - x)``.

    Parameters
    ----------
    amplitude : float
        Position for |x_L| = 20 [m] (the attractor reaches about 19).
    time_scale : float
        Lorenz time units per second [-].
    offset : float
        Position at t = 0 [m].
    duration_s : float
        Length computed [s]; later times hold the last value.
    """

    GRID_S = 1e-3

    def __init__(self, amplitude: float = 0.02, time_scale: float = 0.5, offset: float = 0.0,
                 duration_s: float = 100.0):
        super().__init__(f"lorenz:{amplitude:g}:{time_scale:g}:{offset:g}")
        self.amplitude, self.time_scale, self.offset = float(amplitude), float(time_scale), float(offset)
        self.duration_s = float(duration_s)
        x, slope = _lorenz_grid(self.time_scale * self.GRID_S, math.ceil(duration_s / self.GRID_S) + 1)
        self._x = (self.offset + self.amplitude * x / LORENZ_X_SCALE).tolist()
        # slope per grid step, in metres
        self._slope = (self.amplitude * slope / LORENZ_X_SCALE * self.time_scale * self.GRID_S).tolist()

    def _at(self, t: float) -> float:
        position = min(max(t, 0.0), self.duration_s) / self.GRID_S
        i = min(int(position), len(self._x) - 2)
        q = position - i
        x0, x1, m0, m1 = self._x[i], self._x[i + 1], self._slope[i], self._slope[i + 1]
        q2, q3 = q * q, q * q * q
        return ((2 * q3 - 3 * q2 + 1) * x0 + (q3 - 2 * q2 + q) * m0
                + (-2 * q3 + 3 * q2) * x1 + (q3 - q2) * m1)

    def __call__(self, t):
        if np.ndim(t) == 0:
            return self._at(float(t))
        return np.array([self._at(v) for v in np.ravel(t)]).reshape(np.shape(t))


class _UpwardCrossing:
    """``solve_ivp`` event: the Lorenz ``x`` crossing zero upwards ends the integration."""

    direction = 1.0
    terminal = True

    def __call__(self, t: float, s: np.ndarray) -> float:
        return s[0]


@functools.lru_cache(maxsize=8)
def _lorenz_grid(step: float, points: int) -> tuple[np.ndarray, np.ndarray]:
    """Lorenz ``x`` and ``dx/dtau`` at ``points`` times ``step`` apart, from an upward zero crossing."""
    settle = solve_ivp(_lorenz, (0.0, 30.0), [1.0, 1.0, 1.0], rtol=1e-10, atol=1e-10)
    found = solve_ivp(_lorenz, (0.0, 50.0), settle.y[:, -1], rtol=1e-10, atol=1e-10, events=_UpwardCrossing())
    start = found.y_events[0][0]
    tau = np.arange(points) * step
    sol = solve_ivp(_lorenz, (0.0, tau[-1]), start, rtol=1e-10, atol=1e-10, t_eval=tau)
    x, y = sol.y[0], sol.y[1]
    return x, LORENZ_SIGMA * (y - x)
