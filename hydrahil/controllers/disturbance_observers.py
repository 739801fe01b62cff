"""Disturbance observers of the NDC law (book chapter 4), discretised by forward Euler.

* :class:`HighOrderForceObserver`: on the momentum ``x21 = m v`` with
  ``dx21/dt = x3 - f2 + d2``, estimates the lumped force disturbance ``d2`` [N] and,
  through an integral state, its rate:

      dx21^/dt = x3 - f2 + d2^ + l21 e21,             e21 = x21 - x21^
      dd2^/dt  = -gamma2 d2^ + l22 e21 + eta2^
      deta2^/dt = l23 e21 + l24 sgn(e21)

* :class:`NeuralPressureObserver`: on the net force ``x3 = A1 p1 - A2 p2`` with
  ``dx3/dt = f3 + g3 u + d3``, learns what the nominal ``f3`` misses with a neural
  term ``W^T r3`` (positive radial-basis regressors) and a lumped remainder ``d3``:

      dx3^/dt = f3 + g3 u + W^T r3 + d3^ + l30 sgn(e3) + l31 e3,   e3 = x3 - x3^
      dd3^/dt = -gamma3 d3^ + l32 e3 + l33 sgn(e3)
      dW/dt   = -eta3 diag(r3) W + l34 e3 r3 + l35 sgn(e3) r3
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def _sign(value: float) -> float:
    return math.copysign(1.0, value) if value != 0.0 else 0.0


class HighOrderForceObserver:
    """Lumped force disturbance ``d2`` [N] and its rate [N/s] from momentum and net force.

    Parameters
    ----------
    cycle_s : float
        Update period [s].
    l21, l22, l23, l24, gamma2 : float
        Gains [1/s, 1/s^2, 1/s^3, N/s^2, 1/s].
    """

    def __init__(self, cycle_s: float, l21: float, l22: float, l23: float, l24: float, gamma2: float):
        self.cycle_s = cycle_s
        self.l21, self.l22, self.l23, self.l24, self.gamma2 = l21, l22, l23, l24, gamma2
        self.reset()

    def reset(self, momentum: float | None = None) -> None:
        """Zero the estimates; the momentum estimate starts at ``momentum`` when given [N s]."""
        self.momentum = momentum
        self.d2 = 0.0
        self.eta2 = 0.0
        self.rate = 0.0

    def update(self, momentum: float, x3: float, f2: float) -> float:
        """One step with the measured momentum [N s], net force [N] and nominal f2 [N]; d2^ [N]."""
        if self.momentum is None:
            self.momentum = momentum
        error = momentum - self.momentum
        T = self.cycle_s
        self.momentum += T * (x3 - f2 + self.d2 + self.l21 * error)
        self.rate = -self.gamma2 * self.d2 + self.l22 * error + self.eta2
        self.d2 += T * self.rate
        self.eta2 += T * (self.l23 * error + self.l24 * _sign(error))
        return self.d2


class NeuralPressureObserver:
    """Neural term ``W^T r3`` and lumped remainder ``d3`` of the net-force dynamics [N/s].

    Parameters
    ----------
    cycle_s : float
        Update period [s].
    centres, width : array_like, float
        Velocity centres [m/s] and width [m/s] of the Gaussian regressors; a constant
        regressor 1 is appended.
    l30..l35, gamma3, eta3 : float
        Gains: l30 [N/s], l31 [1/s], l32 [1/s^2], l33 [N/s^2], l34 [1/s^2], l35 [N/s^2],
        gamma3 and eta3 [1/s].
    """

    def __init__(self, cycle_s: float, centres: Sequence[float], width: float, l30: float, l31: float, l32: float,
                 l33: float, l34: float, l35: float, gamma3: float, eta3: float):
        self.cycle_s = cycle_s
        self.centres = np.asarray(centres, dtype=float)
        self.width = float(width)
        self.l30, self.l31, self.l32, self.l33, self.l34, self.l35 = l30, l31, l32, l33, l34, l35
        self.gamma3, self.eta3 = gamma3, eta3
        self.reset()

    def reset(self) -> None:
        """Zero the weights and estimates."""
        self.x3: float | None = None
        self.d3 = 0.0
        self.weights = np.zeros(len(self.centres) + 1)
        self.regressors = np.zeros(len(self.centres) + 1)

    def regressor(self, velocity: float) -> np.ndarray:
        """``r3``: Gaussian bumps over velocity and a constant 1 (all positive) [-]."""
        bumps = np.exp(-((velocity - self.centres) / self.width) ** 2)
        return np.append(bumps, 1.0)

    def estimate(self) -> float:
        """What the nominal model misses after the last update: ``W^T r3 + d3^`` [N/s]."""
        return float(self.weights @ self.regressors) + self.d3

    def update(self, x3: float, f3: float, g3u: float, velocity: float) -> None:
        """One step with the measured net force [N], nominal ``f3`` [N/s] and held ``g3 u`` [N/s]."""
        if self.x3 is None:
            self.x3 = x3
        error = x3 - self.x3
        sign = _sign(error)
        T = self.cycle_s
        r3 = self.regressors = self.regressor(velocity)
        self.x3 += T * (f3 + g3u + float(self.weights @ r3) + self.d3 + self.l30 * sign + self.l31 * error)
        self.d3 += T * (-self.gamma3 * self.d3 + self.l32 * error + self.l33 * sign)
        self.weights += T * (-self.eta3 * r3 * self.weights + (self.l34 * error + self.l35 * sign) * r3)
