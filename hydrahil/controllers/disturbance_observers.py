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

from hydrahil.jit import jitable


@jitable
def sign(value: float) -> float:
    """-1, 0 or 1 as ``value`` [-]."""
    return math.copysign(1.0, value) if value != 0.0 else 0.0


@jitable
def force_observer_step(momentum_hat: float, d2: float, eta2: float, momentum: float, x3: float, f2: float,
                        T: float, l21: float, l22: float, l23: float, l24: float,
                        gamma2: float) -> tuple[float, float, float, float]:
    """One forward-Euler step of :class:`HighOrderForceObserver` over ``T`` [s]: the estimates
    ``(momentum^ [N s], d2^ [N], eta2^ [N/s], dd2^/dt [N/s])`` after it, from the estimates
    before, the measured momentum [N s], net force ``x3`` [N] and nominal ``f2`` [N]."""
    error = momentum - momentum_hat
    momentum_hat += T * (x3 - f2 + d2 + l21 * error)
    rate = -gamma2 * d2 + l22 * error + eta2
    d2 += T * rate
    eta2 += T * (l23 * error + l24 * sign(error))
    return momentum_hat, d2, eta2, rate


@jitable
def weighted_sum(weights: np.ndarray, regressors: np.ndarray) -> float:
    """``W^T r3``, summed from the first regressor on [N/s]."""
    total = 0.0
    for i in range(len(weights)):
        total += weights[i] * regressors[i]
    return total


@jitable
def pressure_observer_step(x3_hat: float, d3: float, x3: float, f3: float, g3u: float, velocity: float,
                           centres: np.ndarray, width: float, weights: np.ndarray, regressors: np.ndarray,
                           T: float, l30: float, l31: float, l32: float, l33: float, l34: float, l35: float,
                           gamma3: float, eta3: float) -> tuple[float, float]:
    """One forward-Euler step of :class:`NeuralPressureObserver` over ``T`` [s]: the estimates
    ``(x3^ [N], d3^ [N/s])`` after it, from those before, the measured net force ``x3`` [N], the
    nominal ``f3`` [N/s], the held ``g3 u`` [N/s] and the velocity [m/s]. ``regressors`` (r3, with
    its constant 1 last) and ``weights`` (W) are updated in place."""
    error = x3 - x3_hat
    s = sign(error)
    for i in range(len(centres)):
        q = (velocity - centres[i]) / width
        regressors[i] = math.exp(-(q * q))
    regressors[len(centres)] = 1.0
    x3_hat += T * (f3 + g3u + weighted_sum(weights, regressors) + d3 + l30 * s + l31 * error)
    d3 += T * (-gamma3 * d3 + l32 * error + l33 * s)
    learning = l34 * error + l35 * s
    for i in range(len(weights)):
        weights[i] += T * (-eta3 * regressors[i] * weights[i] + learning * regressors[i])
    return x3_hat, d3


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
        self.momentum, self.d2, self.eta2, self.rate = force_observer_step(
            self.momentum, self.d2, self.eta2, momentum, x3, f2, self.cycle_s, self.l21, self.l22, self.l23,
            self.l24, self.gamma2)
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
        """Zero the weights and estimates; ``regressors`` holds r3 of the last update: Gaussian
        bumps over velocity and a constant 1 (all positive) [-]."""
        self.x3: float | None = None
        self.d3 = 0.0
        self.weights = np.zeros(len(self.centres) + 1)
        self.regressors = np.zeros(len(self.centres) + 1)

    def estimate(self) -> float:
        """What the nominal model misses after the last update: ``W^T r3 + d3^`` [N/s]."""
        return weighted_sum(self.weights, self.regressors) + self.d3

    def update(self, x3: float, f3: float, g3u: float, velocity: float) -> None:
        """One step with the measured net force [N], nominal ``f3`` [N/s] and held ``g3 u`` [N/s]."""
        if self.x3 is None:
            self.x3 = x3
        self.x3, self.d3 = pressure_observer_step(
            self.x3, self.d3, x3, f3, g3u, velocity, self.centres, self.width, self.weights, self.regressors,
            self.cycle_s, self.l30, self.l31, self.l32, self.l33, self.l34, self.l35, self.gamma3, self.eta3)
