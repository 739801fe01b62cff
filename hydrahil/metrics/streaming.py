"""Tracking figures updated once per law step, so that a long run keeps no trace.

:class:`TrackingAccumulator` gives what :func:`hydrahil.metrics.report.tracking_summary`
reads from a controller trace (ITSE, MSE, overshoot, settling time and final error of
the first axis; largest and RMS error of every axis; samples outside the bounds) from
a few running sums, in constant memory; :class:`DurationHistogram` counts latencies
and tick lateness in fixed bins instead of keeping every one. The sums are plain running sums, so the figures
equal the trace's to rounding (relative 1e-12 over a million steps).
"""
from __future__ import annotations

import math
from array import array
from collections.abc import Sequence

import numpy as np

from hydrahil.metrics.latency import percentiles_us

NAN = float("nan")
#: Settling band as a fraction of the step (the default of :func:`~hydrahil.metrics.performance.settling_time`).
SETTLING_BAND = 0.02


class TrackingAccumulator:
    """Running tracking figures of a controller's law steps.

    Parameters
    ----------
    axes : int
        Tracked axes (the reference and measurement given to :meth:`add` per axis).
    bounds : sequence of (low, high)
        Bounds per axis [unit of the signal]; empty for none.
    """

    __slots__ = (
        "axes",
        "before_x",
        "bounds",
        "itse",
        "max_abs",
        "n",
        "outside_last",
        "outside_t",
        "r_last",
        "segment_t",
        "sum_e2",
        "sum_sq",
        "t0",
        "t_last",
        "violations",
        "w_last",
        "x0",
        "x_last",
        "x_max",
        "x_min",
    )

    def __init__(self, axes: int = 1, bounds: Sequence[tuple[float, float]] = ()) -> None:
        self.axes = axes
        self.bounds = tuple(bounds)[:axes]
        self.n = 0
        self.itse = self.sum_e2 = 0.0
        self.max_abs = [0.0] * axes
        self.sum_sq = [0.0] * axes
        self.violations = 0
        self.t0 = self.x0 = self.t_last = self.w_last = self.r_last = self.x_last = NAN
        self.x_max, self.x_min = -math.inf, math.inf
        self.segment_t = NAN        # time the present reference value began [s]
        self.before_x = NAN         # measurement of the step before that
        self.outside_t = NAN        # time of the step after the last one outside the band
        self.outside_last = False   # the last step was outside the band

    def add(self, t: float, references: Sequence[float], measured: Sequence[float]) -> None:
        """One law step at ``t`` [s]: reference and measured value of each axis (sequences)."""
        r, x = references[0], measured[0]
        e = r - x
        w = t * e * e
        if self.n:
            self.itse += 0.5 * (w + self.w_last) * (t - self.t_last)
            if r != self.r_last:
                self.segment_t, self.before_x = t, self.x_last
                self.outside_t, self.outside_last = NAN, False
        else:
            self.t0, self.x0, self.segment_t = t, x, t
        step = r - self.x0
        outside = abs(x - r) > SETTLING_BAND * abs(step)
        if self.outside_last and not outside:
            self.outside_t = t
        self.outside_last = outside
        self.n += 1
        self.t_last, self.w_last, self.r_last, self.x_last = t, w, r, x
        self.sum_e2 += e * e
        if x > self.x_max:
            self.x_max = x
        if x < self.x_min:
            self.x_min = x
        for i in range(self.axes):
            a = abs(references[i] - measured[i])
            if a > self.max_abs[i]:
                self.max_abs[i] = a
            self.sum_sq[i] += a * a
        for (low, high), value in zip(self.bounds, measured, strict=False):
            if value < low or value > high:
                self.violations += 1
                break

    def _settling_time(self) -> float:
        if self.outside_last:
            return math.inf
        tol = SETTLING_BAND * abs(self.r_last - self.x0)
        if not math.isnan(self.outside_t):
            return self.outside_t - self.t0
        if self.segment_t == self.t0:  # one reference value all along, never outside
            return 0.0
        if abs(self.before_x - self.r_last) > tol:  # the step before the last change was outside
            return self.segment_t - self.t0
        return NAN  # inside the final band before the reference last changed: needs the trace

    def figures(self) -> dict:
        """The figures of :func:`~hydrahil.metrics.report.tracking_summary` (NaN before any step)."""
        if not self.n:
            return {"itse": NAN, "mse_mm2": NAN, "overshoot_pct": NAN, "settling_time_s": NAN,
                    "final_error": NAN, "max_error": NAN, "rms_error": NAN, "bound_violations": 0}
        step = self.r_last - self.x0
        past = 0.0 if step == 0.0 else (self.x_max - self.r_last if step > 0 else self.r_last - self.x_min)
        overshoot = 0.0 if step == 0.0 else max(0.0, past) / abs(step)
        max_error = list(self.max_abs)
        rms_error = [math.sqrt(s / self.n) for s in self.sum_sq]
        single = self.axes == 1
        return {"itse": self.itse, "mse_mm2": self.sum_e2 * 1e6 / self.n, "overshoot_pct": 100.0 * overshoot,
                "settling_time_s": self._settling_time(), "final_error": self.r_last - self.x_last,
                "max_error": max_error[0] if single else max_error,
                "rms_error": rms_error[0] if single else rms_error, "bound_violations": self.violations}


class DurationHistogram:
    """Durations [s] counted in fixed bins instead of kept: constant memory however long the run.

    Bins of 0.1 us up to 2 ms and of 100 us up to 2 s; longer durations count in the
    last bin. The largest and the number of durations are exact; percentiles are exact
    to the bin width (0.1 us below 2 ms), interpolated like ``numpy.percentile``
    between the bin centres. Has ``append`` and ``len`` like the ``array`` it replaces.
    """

    FINE_S, FINE_BINS = 1e-7, 20_000
    COARSE_S, COARSE_BINS = 1e-4, 20_000

    __slots__ = ("_fine_limit", "counts", "max_s", "n")

    def __init__(self):
        self.counts = array("q", bytes(8 * (self.FINE_BINS + self.COARSE_BINS)))
        self.n = 0
        self.max_s = -math.inf
        self._fine_limit = self.FINE_S * self.FINE_BINS

    def __len__(self) -> int:
        return self.n

    def append(self, duration_s: float) -> None:
        """Count one duration [s] (negative ones in the first bin)."""
        if duration_s < self._fine_limit:
            index = int(duration_s / self.FINE_S) if duration_s > 0.0 else 0
        else:
            index = self.FINE_BINS + min(int(duration_s / self.COARSE_S), self.COARSE_BINS - 1)
        self.counts[index] += 1
        self.n += 1
        if duration_s > self.max_s:
            self.max_s = duration_s

    def _centre_s(self, index: int) -> float:
        if index < self.FINE_BINS:
            return (index + 0.5) * self.FINE_S
        return (index - self.FINE_BINS + 0.5) * self.COARSE_S

    def percentiles_us(self, points: Sequence[float] = (50, 90, 99, 99.9)) -> dict[str, float]:
        """Like :func:`hydrahil.metrics.latency.percentiles_us`, from the bins [us]."""
        if not self.n:
            return {f"p{p:g}": NAN for p in points} | {"max": NAN, "n": 0}
        cumulative = np.cumsum(self.counts)
        stats = {}
        for p in points:
            rank = (self.n - 1) * p / 100.0
            low, frac = int(rank), rank - int(rank)
            values = [self._centre_s(int(np.searchsorted(cumulative, k, side="right"))) for k in (low, low + 1)]
            value = values[0] if frac == 0.0 or low + 1 >= self.n else values[0] + frac * (values[1] - values[0])
            stats[f"p{p:g}"] = min(value, self.max_s) * 1e6
        stats["max"] = self.max_s * 1e6
        stats["n"] = self.n
        return stats


def duration_percentiles_us(samples: DurationHistogram | Sequence[float] | np.ndarray,
                            points: Sequence[float] = (50, 90, 99, 99.9)) -> dict[str, float]:
    """Percentiles [us] of durations kept as samples [s] or counted in a :class:`DurationHistogram`."""
    if isinstance(samples, DurationHistogram):
        return samples.percentiles_us(points)
    return percentiles_us(samples, points)
