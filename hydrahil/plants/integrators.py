"""Fixed-step integration of plant models between CAN frames."""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from hydrahil.jit import jitable

#: |lambda * h| kept at or below this: classical RK4 is stable up to 2.83 on the
#: imaginary axis; 0.25 keeps its per-step amplitude error near 2e-6 and phase error
#: near 1e-5 rad for the lightly damped hydraulic mode.
RK4_LAMBDA_H = 0.25


def rk4_step(f: Callable[..., Sequence[float]], t: float, state: list[float], u: Any, p: Any, h: float) -> list[float]:
    """One classical Runge-Kutta step of ``dx/dt = f(t, x, u, p)`` with held ``u``."""
    k1 = f(t, state, u, p)
    k2 = f(t + h / 2, [s + h / 2 * k for s, k in zip(state, k1, strict=False)], u, p)
    k3 = f(t + h / 2, [s + h / 2 * k for s, k in zip(state, k2, strict=False)], u, p)
    k4 = f(t + h, [s + h * k for s, k in zip(state, k3, strict=False)], u, p)
    return [s + h / 6 * (a + 2 * b + 2 * c + d) for s, a, b, c, d in zip(state, k1, k2, k3, k4, strict=False)]


def jacobian(f: Callable[..., Sequence[float]], state: Sequence[float], u: Any, p: Any,
             scale: Sequence[float] | np.ndarray) -> np.ndarray:
    """Finite-difference Jacobian of ``f`` at ``state``; ``scale`` sets the step per state."""
    n = len(state)
    jac = np.empty((n, n))
    base = np.asarray(f(0.0, list(state), u, p))
    for j in range(n):
        step = 1e-7 * scale[j]
        shifted = list(state)
        shifted[j] += step
        jac[:, j] = (np.asarray(f(0.0, shifted, u, p)) - base) / step
    return jac


#: Most RK4 substeps one held interval may take; a stiffer state counts as diverged.
MAX_SUBSTEPS = 2**31


@jitable
def substeps_for(spectral_radius: float, dt: float) -> int:
    """Number of RK4 substeps per ``dt`` [s] so that ``|lambda| * h <= RK4_LAMBDA_H``.

    Raises OverflowError beyond :data:`MAX_SUBSTEPS` (or for a radius that is not a
    number), alike in Python and compiled.
    """
    steps = spectral_radius * dt / RK4_LAMBDA_H
    if not steps <= MAX_SUBSTEPS:
        raise OverflowError("the state needs more RK4 substeps than MAX_SUBSTEPS")
    return max(1, math.ceil(steps))
