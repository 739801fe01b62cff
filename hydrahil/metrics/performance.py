"""Step-response figures of merit over sampled arrays: ITSE, overshoot, settling time."""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike


def itse(t: ArrayLike, e: ArrayLike) -> float:
    """Integral of time-weighted squared error, trapezoid rule.

    Parameters
    ----------
    t : array_like
        Strictly increasing sample times [s].
    e : array_like
        Error ``r - x`` at those times [m].

    Returns
    -------
    float
        ``integral t * e**2 dt`` over the samples [m^2 s^2].
    """
    t = np.asarray(t, dtype=float)
    e = np.asarray(e, dtype=float)
    if t.shape != e.shape or t.ndim != 1:
        raise ValueError("t and e must be 1-D arrays of the same length")
    return float(np.trapezoid(t * e * e, t))


def overshoot(t: ArrayLike, x: ArrayLike, r_final: float, x0: float) -> float:
    """Largest excursion past the final reference, as a fraction of the step.

    Parameters
    ----------
    t : array_like
        Sample times [s] (kept for a uniform signature).
    x : array_like
        Response [m].
    r_final : float
        Final reference [m].
    x0 : float
        Start value [m].

    Returns
    -------
    float
        ``max(0, peak past r_final) / |r_final - x0|`` [-] (0.05 means 5 %);
        0 for a zero step.
    """
    x = np.asarray(x, dtype=float)
    if len(np.asarray(t)) != len(x):
        raise ValueError("t and x must have the same length")
    step = r_final - x0
    if step == 0.0:
        return 0.0
    past = (x - r_final) * math.copysign(1.0, step)
    return float(max(0.0, past.max()) / abs(step))


def settling_time(t: ArrayLike, x: ArrayLike, r_final: float, band: float = 0.02, x0: float | None = None) -> float:
    """Time after which the response stays within ``band`` of the step around ``r_final``.

    Parameters
    ----------
    t : array_like
        Sample times [s].
    x : array_like
        Response [m].
    r_final : float
        Final reference [m].
    band : float
        Half-width of the band as a fraction of the step size [-].
    x0 : float, optional
        Start value [m]; ``x[0]`` when omitted.

    Returns
    -------
    float
        Settling time [s] measured from ``t[0]``; ``inf`` when the last sample
        is outside the band.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.shape != x.shape or t.ndim != 1:
        raise ValueError("t and x must be 1-D arrays of the same length")
    start = x[0] if x0 is None else x0
    tol = band * abs(r_final - start)
    outside = np.flatnonzero(np.abs(x - r_final) > tol)
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == len(t) - 1:
        return math.inf
    return float(t[last + 1] - t[0])
