"""References for drives whose laws feed forward derivatives: smooth multisteps, joint vectors.

Forms (times in s, positions in m or rad)::

    smoothstep:P1,P2,...[@PERIOD_S[:RISE_S]]   levels each held PERIOD (default 2 s), cycling;
                                               each change a quintic blend over RISE (default PERIOD/2)
    REF1|REF2|...                              one reference per axis (any forms), r(t) a tuple

The first level holds from t = 0 without a blend, so a multistep starting at the
present position starts smoothly. The quintic ``6 s^5 - 15 s^4 + 10 s^3`` has zero
velocity and acceleration at both ends of a blend.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from hydrahil.controllers.reference_base import Reference
from hydrahil.controllers.reference_derivatives import PolynomialDerivatives

#: Samples fitted by a least-squares cubic for the derivatives of a smooth reference.
#: The controller node samples the reference at event times, which jitter by a frame
#: time whenever a status frame wins arbitration; the fit averages that out of the
#: second derivative (a two-sample difference would turn 0.1 ms into r' / 10 of error
#: in r'' per cycle).
DERIVATIVE_WINDOW = 15

SMOOTH_FORMS = "smoothstep:P1,P2,...[@PERIOD_S[:RISE_S]], REF1|REF2|... (one per axis)"


def smooth_reference_derivatives(order: int, cycle_s: float) -> PolynomialDerivatives:
    """Reference and its derivatives up to ``order`` from samples every ``cycle_s`` [s]."""
    return PolynomialDerivatives(order, cycle_s, window=DERIVATIVE_WINDOW, degree=max(3, order))


def quintic_blend(s):
    """``6 s^5 - 15 s^4 + 10 s^3`` for ``s`` clipped to [0, 1] [-]."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


class SmoothStepReference(Reference):
    """Levels [m], each held ``period_s`` [s], changes blended over ``rise_s`` [s], cycling."""

    def __init__(self, text: str, levels: Sequence[float], period_s: float = 2.0, rise_s: float | None = None):
        super().__init__(text)
        self.levels = np.asarray(levels, dtype=float)
        self.period_s = period_s
        self.rise_s = period_s / 2.0 if rise_s is None else rise_s

    def __call__(self, t):
        if np.ndim(t) == 0:
            return self._scalar(float(t))
        t = np.maximum(np.asarray(t, dtype=float), 0.0)
        k = np.floor(t / self.period_s).astype(int)
        n = len(self.levels)
        target = self.levels[k % n]
        previous = np.where(k > 0, self.levels[(k - 1) % n], target)
        value = previous + (target - previous) * quintic_blend((t - k * self.period_s) / self.rise_s)
        return float(value) if value.ndim == 0 else value


    def _scalar(self, t: float) -> float:
        t = max(t, 0.0)
        k = int(t // self.period_s)
        n = len(self.levels)
        target = float(self.levels[k % n])
        previous = float(self.levels[(k - 1) % n]) if k > 0 else target
        s = min((t - k * self.period_s) / self.rise_s, 1.0)
        return previous + (target - previous) * s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


class AxesReference(Reference):
    """One reference per axis; ``r(t)`` is the tuple of their values."""

    def __init__(self, text: str, axes: list[Reference]):
        super().__init__(text)
        self.axes = list(axes)

    def __call__(self, t):
        return tuple(axis(t) for axis in self.axes)

    def breaks(self, t_end: float) -> list[float]:
        return sorted({b for axis in self.axes for b in axis.breaks(t_end)})


def parse_smooth_reference(whole: str, kind: str, body: str, number: Callable[[str, str], float],
                           bad: Callable[[str, str], Exception],
                           parse: Callable[[str], Reference]) -> Reference | None:
    """The ``smoothstep`` and per-axis forms, or None for another kind.

    ``number(field, whole)``, ``bad(whole, why)`` and ``parse(text)`` (one axis's
    reference) are the parser's own helpers.
    """
    if "|" in whole:
        return AxesReference(whole, [parse(part) for part in whole.split("|")])
    if kind != "smoothstep":
        return None
    levels, timing_sep, timing = body.partition("@")
    values = [number(f, whole) for f in levels.split(",")]
    period_text, rise_sep, rise_text = timing.partition(":")
    period_s = number(period_text, whole) if timing_sep else 2.0
    rise_s = number(rise_text, whole) if rise_sep else period_s / 2.0
    if period_s <= 0.0:
        raise bad(whole, "period must be > 0")
    if not 0.0 < rise_s <= period_s:
        raise bad(whole, "rise time must be > 0 and at most the period")
    return SmoothStepReference(whole, values, period_s, rise_s)
