"""Tracking errors and bound violations of a controller trace, axis by axis and by name."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hydrahil.trace import LabelledTrace, reference_name


def within(trace: LabelledTrace, horizon_s: float | None) -> slice | np.ndarray:
    """Row selector of ``trace``: rows with ``t <= horizon_s`` [s], all when None."""
    return slice(None) if horizon_s is None else trace.time <= horizon_s + 1e-9


def axis_errors(trace: LabelledTrace, horizon_s: float | None = None) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Time and ``reference - measured`` of every tracked axis of a controller trace.

    Parameters
    ----------
    trace : LabelledTrace
        Controller layout (:mod:`hydrahil.trace`).
    horizon_s : float, optional
        Keep rows with ``t <= horizon_s`` only [s].

    Returns
    -------
    t : ndarray
        Time since the reference started [s].
    errors : dict
        Tracked signal name -> error [unit of the signal].
    """
    keep = within(trace, horizon_s)
    return trace.time[keep], {name: (trace[reference_name(name)] - trace[name])[keep] for name in trace.tracked()}


def measured_errors(trace: LabelledTrace) -> tuple[np.ndarray, np.ndarray]:
    """``(t, r - x)`` of the first tracked axis of a controller's ``trace`` [s, unit of the signal]."""
    t, errors = axis_errors(trace)
    return t, errors[trace.tracked()[0]]


def tracking_errors(trace: LabelledTrace, bounds: Sequence[tuple[float, float]] = (),
                    horizon_s: float | None = None) -> dict:
    """Largest and RMS error over all axes, and samples outside the bounds.

    Parameters
    ----------
    trace : LabelledTrace
        Controller layout (:mod:`hydrahil.trace`).
    bounds : sequence of (low, high)
        Bounds per tracked axis [unit of the signal]; empty for none.
    horizon_s : float, optional
        Keep rows with ``t <= horizon_s`` only [s].

    Returns
    -------
    dict
        ``max_error`` and ``rms_error`` [unit of the signal] (per axis as lists when
        more than one axis is tracked), ``bound_violations`` (samples of any axis
        outside its bounds).
    """
    names = trace.tracked()
    if len(trace) == 0:
        return {"max_error": float("nan"), "rms_error": float("nan"), "bound_violations": 0}
    t, errors = axis_errors(trace, horizon_s)
    keep = within(trace, horizon_s)
    max_error = [float(np.max(np.abs(errors[n]))) for n in names]
    rms_error = [float(np.sqrt(np.mean(errors[n] ** 2))) for n in names]
    outside = np.zeros(len(t), dtype=bool)
    for name, (low, high) in zip(names, bounds, strict=False):  # no bounds: none checked
        x = trace[name][keep]
        outside |= (x < low) | (x > high)
    if len(names) == 1:
        return {"max_error": max_error[0], "rms_error": rms_error[0], "bound_violations": int(outside.sum())}
    return {"max_error": max_error, "rms_error": rms_error, "bound_violations": int(outside.sum())}
