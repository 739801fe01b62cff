"""Position references r(t) [m] and their one-line text form.

Forms (times in s, positions in m)::

    step:POS[@TIME]                  0 before TIME (default 0), POS from TIME on
    sine:AMP[:FREQ_HZ[:OFFSET]]      OFFSET + AMP sin(2 pi FREQ t); FREQ 1 Hz, OFFSET AMP
    multistep:P1,P2,...[@PERIOD_S]   each level held PERIOD (default 1 s), cycling

The sine's default offset equals its amplitude, so that it stays inside the stroke
[0, L] that starts at x = 0.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence

import numpy as np

from hydrahil.controllers.reference_base import Reference
from hydrahil.controllers.smooth_references import parse_smooth_reference
from hydrahil.errors import ConfigError

FORMS = ("step:POS[@TIME], sine:AMP[:FREQ_HZ[:OFFSET]], multistep:P1,P2,...[@PERIOD_S], "
         "smoothstep:P1,P2,...[@PERIOD_S[:RISE_S]], REF1|REF2|... (see smooth_references)")


class StepReference(Reference):
    """``position`` [m] from ``at`` [s] on, 0 before."""

    def __init__(self, text: str, position: float, at: float = 0.0):
        super().__init__(text)
        self.position = position
        self.at = at

    def __call__(self, t):
        if type(t) is float:  # one law step: the same value without numpy's per-call cost
            return self.position if t >= self.at else 0.0
        value = np.where(np.asarray(t) >= self.at, self.position, 0.0)
        return float(value) if value.ndim == 0 else value

    def breaks(self, t_end: float) -> list[float]:
        return [self.at] if 0.0 < self.at < t_end else []


class SineReference(Reference):
    """``offset + amplitude sin(2 pi freq_hz t)`` [m]."""

    def __init__(self, text: str, amplitude: float, freq_hz: float = 1.0,
                 offset: float | None = None):
        super().__init__(text)
        self.amplitude = amplitude
        self.freq_hz = freq_hz
        self.offset = amplitude if offset is None else offset

    def __call__(self, t):
        value = self.offset + self.amplitude * np.sin(2.0 * math.pi * self.freq_hz * np.asarray(t))
        return float(value) if value.ndim == 0 else value


class MultiStepReference(Reference):
    """Levels [m], each held ``period_s`` [s], repeated."""

    def __init__(self, text: str, levels: Sequence[float], period_s: float = 1.0):
        super().__init__(text)
        self.levels = np.asarray(levels, dtype=float)
        self.period_s = period_s

    def __call__(self, t):
        t = np.asarray(t)
        index = np.floor(np.maximum(t, 0.0) / self.period_s).astype(int) % len(self.levels)
        value = self.levels[index]
        return float(value) if value.ndim == 0 else value

    def breaks(self, t_end: float) -> list[float]:
        return [float(t) for t in np.arange(1, math.ceil(t_end / self.period_s)) * self.period_s
                if t < t_end]


def _bad(text: str, why: str) -> ConfigError:
    return ConfigError(f"bad reference {text!r} ({why}); valid forms: {FORMS}")


def _number(field: str, whole: str) -> float:
    try:
        value = float(field)
    except ValueError:
        raise _bad(whole, f"{field!r} is not a number") from None
    if not math.isfinite(value):
        raise _bad(whole, f"{field!r} is not finite")
    return value


def reference_axes(reference: Callable[[float], object]) -> int:
    """Number of axes of ``reference``: the length of the tuple it gives, else 1."""
    value = reference(0.0)
    return len(value) if isinstance(value, tuple) else 1


def check_reference_axes(reference: Callable[[float], object], tracked: Iterable[str]) -> None:
    """Refuse a reference without exactly one value per tracked signal.

    Raises
    ------
    ConfigError
        Naming the tracked signals and the per-axis form ``REF1|REF2``.
    """
    count, tracked = reference_axes(reference), tuple(tracked)
    if count == len(tracked):
        return
    text = getattr(reference, "text", repr(reference))
    axes = "1 axis" if count == 1 else f"{count} axes"
    form = "one reference" if len(tracked) == 1 else "one reference per axis as REF1|REF2, e.g. " + \
        "|".join("step:0.1" for _ in tracked)
    raise ConfigError(f"reference {text!r} has {axes} but the drive tracks {len(tracked)} "
                      f"({', '.join(tracked)}): give {form}")


def parse_reference(text: str) -> Reference:
    """Reference from its text form (see the module docstring).

    Raises
    ------
    ConfigError
        Unknown kind, wrong field count, non-numbers, negative time, period or
        frequency not positive.
    """
    whole = str(text).strip()
    kind, sep, body = whole.partition(":")
    kind = kind.strip().lower()
    if not sep or not body.strip():
        raise _bad(whole, "expected KIND:VALUES")
    smooth = parse_smooth_reference(whole, kind, body, _number, _bad, parse_reference)
    if smooth is not None:
        return smooth
    if kind == "step":
        pos, at_sep, at = body.partition("@")
        start = _number(at, whole) if at_sep else 0.0
        if start < 0.0:
            raise _bad(whole, "step time must be >= 0")
        return StepReference(whole, _number(pos, whole), start)
    if kind == "sine":
        fields = body.split(":")
        if len(fields) > 3:
            raise _bad(whole, "too many fields")
        values = [_number(f, whole) for f in fields]
        if len(values) > 1 and values[1] <= 0.0:
            raise _bad(whole, "frequency must be > 0")
        return SineReference(whole, *values)
    if kind == "multistep":
        levels, period_sep, period = body.partition("@")
        values = [_number(f, whole) for f in levels.split(",")]
        period_s = _number(period, whole) if period_sep else 1.0
        if period_s <= 0.0:
            raise _bad(whole, "period must be > 0")
        return MultiStepReference(whole, values, period_s)
    raise _bad(whole, f"unknown kind {kind!r}")
