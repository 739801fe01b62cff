"""Derivatives of a sampled reference, for laws that need r', r'', ... (FSMC, flatness).

A law sees the reference only as one sample per cycle. Two estimates:

* :class:`PolynomialDerivatives` (for smooth trajectories): the derivatives of the
  least-squares polynomial through the newest ``window`` samples, taken ``ahead_s``
  after the newest one. Exact for polynomials up to its degree, no lag; for a smooth
  signal the error of the j-th derivative is of order ``(omega window T) **
  (degree + 1 - j)`` relative. A window longer than ``order + 1`` averages out
  errors of the samples themselves, such as a reference evaluated at jittered
  event times. Samples before the first are taken equal to it (the reference was at
  rest). A jump gives impulses for ``window`` cycles: smooth references only.
* :class:`PrefilterDerivatives` (for setpoints with jumps): the reference through a
  critically damped filter ``w**n / (s + w)**n`` of order ``n = order + 1``, discretised
  exactly for a held input; its states are the shaped reference and its derivatives,
  continuous up to order ``n - 1``. The shaped reference lags the raw one (about
  ``n / w`` seconds).
"""
from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from hydrahil.errors import ConfigError
from hydrahil.jit import jitable


@jitable
def fitted_derivatives(weights: np.ndarray, samples: np.ndarray, out: np.ndarray) -> None:
    """``out = weights @ samples`` [unit, unit/s, ...], each row summed left to right (oldest
    sample first): the derivatives of :class:`PolynomialDerivatives` in the compiled loop
    (:mod:`hydrahil.sim.compiled`).

    :meth:`PolynomialDerivatives.update` sums the same products in the same order with
    ``np.cumsum`` (an accumulation: no pairwise summation, unlike ``np.sum`` or a BLAS
    product), 3 us a step against this loop's 130 us as Python;
    ``tests/sim/test_compiled_lockstep.py`` holds the two equal to the bit.
    """
    for d in range(weights.shape[0]):
        total = weights[d, 0] * samples[0]
        for j in range(1, weights.shape[1]):
            total += weights[d, j] * samples[j]
        out[d] = total


def summed_in_order(weights: np.ndarray, samples: np.ndarray) -> np.ndarray:
    """:func:`fitted_derivatives` with numpy: ``weights @ samples`` [unit, unit/s, ...], each
    row summed left to right."""
    return np.cumsum(weights * samples, axis=1)[:, -1]


class ReferenceDerivatives:
    """``update(r)`` once per cycle -> ``[r, r', ..., r^(order)]`` [unit, unit/s, ...]."""

    def __init__(self, order: int, cycle_s: float):
        if order < 0:
            raise ConfigError(f"order must be >= 0, got {order}")
        self.order = order
        self.cycle_s = float(cycle_s)

    def reset(self, start: float | None = None) -> None:
        """Forget the past samples; ``start`` is where the plant is when the reference begins."""
        raise NotImplementedError

    def update(self, r: float) -> np.ndarray:
        """Take the newest sample; the reference and its derivatives."""
        raise NotImplementedError


class PolynomialDerivatives(ReferenceDerivatives):
    """Derivatives of the least-squares polynomial through the newest samples.

    Parameters
    ----------
    order : int
        Highest derivative wanted.
    cycle_s : float
        Nominal sample spacing [s].
    ahead_s : float
        Where to evaluate, after the newest sample [s] (0: at it).
    window : int, optional
        Samples fitted; ``order + 1`` (interpolation) when None.
    degree : int, optional
        Polynomial degree, ``order <= degree < window``; ``order`` when None.
    """

    def __init__(self, order: int, cycle_s: float, ahead_s: float = 0.0,
                 window: int | None = None, degree: int | None = None):
        super().__init__(order, cycle_s)
        window = order + 1 if window is None else int(window)
        degree = order if degree is None else int(degree)
        if not order <= degree < window:
            raise ConfigError(f"need order <= degree < window, got {order}, {degree}, {window}")
        self.window = window
        # sample times in cycles, oldest first; polynomial p(tau) = sum c_i tau**i
        tau = np.arange(-(window - 1), 1, dtype=float)
        vandermonde = tau[:, None] ** np.arange(degree + 1)[None, :]
        at = ahead_s / self.cycle_s
        weights = np.zeros((order + 1, degree + 1))
        for d in range(order + 1):
            for i in range(d, degree + 1):
                weights[d, i] = math.factorial(i) / math.factorial(i - d) * at ** (i - d)
            weights[d] /= self.cycle_s ** d
        #: ``(order + 1, window)``: the derivatives from the samples, oldest first.
        self.weights = np.ascontiguousarray(weights @ np.linalg.pinv(vandermonde))
        self.reset()

    def reset(self, start: float | None = None) -> None:
        self._samples: np.ndarray | None = None

    def update(self, r: float) -> np.ndarray:
        if self._samples is None:
            self._samples = np.full(self.window, float(r))
        else:
            self._samples[:-1] = self._samples[1:]
            self._samples[-1] = r
        return summed_in_order(self.weights, self._samples)


class PrefilterDerivatives(ReferenceDerivatives):
    """Critically damped prefilter of order ``order + 1`` and bandwidth ``bandwidth`` [rad/s].

    The filter starts at rest at ``start`` (the first sample when None); each update advances it one cycle
    with the previous sample held (one cycle of lag on top of the filter's own).
    """

    #: The sample of the last update, held over the next cycle [SI]; set by the first update.
    _previous: float

    def __init__(self, order: int, cycle_s: float, bandwidth: float):
        super().__init__(order, cycle_s)
        if not bandwidth > 0:
            raise ConfigError(f"prefilter bandwidth must be > 0 rad/s, got {bandwidth}")
        self.bandwidth = float(bandwidth)
        n = order + 1
        # (s + w)**n = sum_j binom(n, j) w**(n - j) s**j; companion states r_f .. r_f^(n-1)
        a = np.zeros((n, n))
        a[:-1, 1:] = np.eye(n - 1)
        a[-1] = [-math.comb(n, j) * bandwidth ** (n - j) for j in range(n)]
        block = np.zeros((n + 1, n + 1))
        block[:n, :n] = a * self.cycle_s
        block[n - 1, n] = bandwidth ** n * self.cycle_s
        e = scipy.linalg.expm(block)
        self._phi, self._gamma = e[:n, :n], e[:n, n]
        self.reset()

    def reset(self, start: float | None = None) -> None:
        self._state: np.ndarray | None = None
        self._start = start

    def update(self, r: float) -> np.ndarray:
        if self._state is None:
            self._state = np.zeros(self.order + 1)
            self._state[0] = r if self._start is None else self._start
        else:
            self._state = self._phi @ self._state + self._gamma * self._previous
        self._previous = float(r)
        return self._state.copy()
