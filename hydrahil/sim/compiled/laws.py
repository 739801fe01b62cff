"""The controller's reference and law in the compiled loop (:meth:`ControllerNode._control`).

The law steps are :func:`hydrahil.controllers.robust_pi.robust_pi_step` and
:func:`~hydrahil.controllers.robust_pi.printed_pi_step` themselves; a law of another
drive runs compiled once its step is a ``jitable`` function of its home module and
:class:`LawTables` carries its gains.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from hydrahil.controllers.robust_pi import printed_pi_step, robust_pi_step
from hydrahil.jit import jitable
from hydrahil.sim.compiled.codec import PA, PB, V, X

#: Laws of the loop (:attr:`LawTables.kind`).
LAW_ROBUST_PI, LAW_PRINTED = 0, 1
#: References of the loop (:attr:`LawTables.reference_kind`).
REFERENCE_STEP, REFERENCE_MULTISTEP = 0, 1


class LawTables(NamedTuple):
    """The controller's law and reference."""

    kind: int                # LAW_ROBUST_PI or LAW_PRINTED
    gains: np.ndarray        # (6,) robust-pi: kr, kx, kv, kp, ki, ku; printed: K1[0..2], K2, 0, 0
    anti_windup: bool        # robust-pi's anti-windup
    cycle: float             # the law's sampling time [s]
    xv_max: float            # the law's rated spool opening [m] (its design's nominal one)
    reference_kind: int      # REFERENCE_STEP or REFERENCE_MULTISTEP
    reference: np.ndarray    # step: (position [m], at [s]); multistep: (period [s], level0 [m], ...)


@jitable(inline=True)
def step_reference(t: float, kind: int, reference) -> float:
    """r(t) [m] at ``t`` [s] of a step (``reference = [position, at]``) or a multistep
    (``[period, level0, level1, ...]``), as :mod:`hydrahil.controllers.references` gives it."""
    if kind == REFERENCE_STEP:
        return reference[0] if t >= reference[1] else 0.0
    levels = len(reference) - 1
    return reference[1 + int(math.floor((t if t >= 0.0 else 0.0) / reference[0])) % levels]


@jitable(inline=True)
def load_pressure(signals) -> float:
    """P_L [Pa] from the decoded chamber pressures [bar] (``robust_pi._load_pressure``)."""
    return (signals[PA] - signals[PB]) * 1e5


@jitable(inline=True)
def control(t: float, signals, state, law: LawTables, trace, row: int) -> float:
    """:meth:`ControllerNode._control` at ``t`` [s] after the first sensor set: the law's command
    [%] from the decoded ``signals``, its ``state`` advanced, its row ``(t, r, x, command)``
    written into ``trace[row]``."""
    r = step_reference(t, law.reference_kind, law.reference)
    gains = law.gains
    if law.kind == LAW_PRINTED:  # state[0] the integral
        command, state[0] = printed_pi_step(r, signals[X], signals[V], load_pressure(signals), state[0],
                                            gains[0], gains[1], gains[2], gains[3], law.cycle, law.xv_max)
    else:  # state (integral, previous command)
        command, state[0], state[1] = robust_pi_step(r, signals[X], signals[V], load_pressure(signals), state[0],
                                                     state[1], gains[0], gains[1], gains[2], gains[3], gains[4],
                                                     gains[5], law.anti_windup, law.cycle, law.xv_max)
    trace[row, 0] = t
    trace[row, 1] = r
    trace[row, 2] = signals[X]
    trace[row, 3] = command
    return command


def law_tables(law, reference) -> LawTables | str:
    """The :class:`LawTables` of ``law`` and ``reference``, or why the compiled loop does not run them."""
    from hydrahil.controllers.references import MultiStepReference, StepReference
    from hydrahil.controllers.robust_pi import RobustPI, RobustPIPrinted

    if type(reference) is StepReference:
        reference_kind, values = REFERENCE_STEP, [reference.position, reference.at]
    elif type(reference) is MultiStepReference:
        reference_kind, values = REFERENCE_MULTISTEP, [reference.period_s, *map(float, reference.levels)]
    else:
        return f"reference {reference} is not a step or multistep"
    if type(law) is RobustPIPrinted:
        kind, anti_windup = LAW_PRINTED, False
    elif type(law) is RobustPI:
        kind, anti_windup = LAW_ROBUST_PI, bool(law.anti_windup)
    else:
        return "a drive or law other than the valve cylinder's robust-pi or robust-pi-printed"
    gains = gains_row(law)
    # the law's own rated opening (nominal), not the plant's
    return LawTables(kind, gains, anti_windup, law.cycle_s, law.params.xv_max, reference_kind,
                     np.array(values, dtype=float))


def gains_row(law) -> np.ndarray:
    """The loop's gain row of ``law`` (robust-pi or robust-pi-printed) as it is now."""
    from hydrahil.controllers.robust_pi import RobustPIPrinted

    if type(law) is RobustPIPrinted:
        return printed_gains_row(law.K1, law.K2)
    return np.array([law.kr, law.kx, law.kv, law.kp, law.ki, law.ku], dtype=float)


def printed_gains_row(k1, k2: float) -> np.ndarray:
    """The loop's gain row of :class:`~hydrahil.controllers.robust_pi.RobustPIPrinted` with state
    gains ``k1`` [m/m, m s/m, m/Pa] and integral gain ``k2`` [1/s]."""
    return np.array([*np.asarray(k1, dtype=float), float(k2), 0.0, 0.0])
