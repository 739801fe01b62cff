"""The controller's reference and law in the compiled loop (:meth:`ControllerNode._control`).

The law steps are their home modules' own ``jitable`` functions:
:func:`hydrahil.controllers.robust_pi.robust_pi_step` and
:func:`~hydrahil.controllers.robust_pi.printed_pi_step` for the valve cylinder;
for the EHA's :class:`~hydrahil.controllers.flatness.FlatnessLaw`,
:func:`~hydrahil.controllers.flatness.flatness_voltage` on the state its
:class:`~hydrahil.controllers.delay_compensated.DelayCompensatedLaw` predicts with
:func:`hydrahil.plants.eha.advance_held` from the reference derivatives of
:func:`~hydrahil.controllers.reference_derivatives.fitted_derivatives`. Another law runs
compiled once its step is a ``jitable`` function of its home module, :class:`LawTables`
carries its gains and :func:`control` has a branch of its kind.

The pump cylinder's :class:`~hydrahil.controllers.ndc.NeuralDisturbanceObserverControl`
(:func:`ndc_step`) runs :func:`~hydrahil.controllers.ndc.surface_terms`,
:func:`~hydrahil.controllers.ndc.virtual_force` and :func:`~hydrahil.controllers.ndc.ndc_voltage`
around its observers' :func:`~hydrahil.controllers.disturbance_observers.force_observer_step` and
:func:`~hydrahil.controllers.disturbance_observers.pressure_observer_step`, with the reference
and the virtual force differentiated by :func:`fitted_derivatives`.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from hydrahil.controllers.disturbance_observers import force_observer_step, pressure_observer_step, weighted_sum
from hydrahil.controllers.flatness import flatness_voltage
from hydrahil.controllers.ndc import PA_PER_BAR, ndc_voltage, surface_terms, virtual_force
from hydrahil.controllers.reference_derivatives import fitted_derivatives
from hydrahil.controllers.robust_pi import printed_pi_step, robust_pi_step
from hydrahil.jit import jitable, larger, smaller
from hydrahil.plants import eha
from hydrahil.plants.pump_cylinder import I_KDR, I_M, I_U_MAX, setpoint_rpm
from hydrahil.sim.compiled.codec import PA, PB, PL, SPOOL, V, X

jitable(eha.advance_held)  # the flatness law predicts with the EHA's held interval

#: Laws of the loop (:attr:`LawTables.kind`).
LAW_ROBUST_PI, LAW_PRINTED, LAW_FLATNESS, LAW_NDC = 0, 1, 2, 3
#: Parameters of a law without a model of its plant (:attr:`LawTables.model`).
NO_MODEL = (0.0,) * 17
#: Parameters of a law without a model of the pump cylinder (:attr:`LawTables.pump_model`).
NO_PUMP_MODEL: tuple[float, ...] = (0.0,) * 26
#: The NDC law's gains in the order of its gain row (:attr:`LawTables.gains`).
NDC_GAINS = ("k1", "k2", "k3", "l21", "l22", "l23", "l24", "gamma2", "l30", "l31", "l32", "l33", "l34", "l35",
             "gamma3", "eta3", "coupling")
# entries of the NDC law's state (LawScratch.state): 1 once started, the force observer's momentum
# [N s], d2 [N] and eta2 [N/s], the pressure observer's x3 [N] and d3 [N/s], the held input [V]
_N_STARTED, _N_MOMENTUM, _N_D2, _N_ETA2, _N_X3, _N_D3, _N_HELD = range(7)
#: References of the loop (:attr:`LawTables.reference_kind`).
REFERENCE_STEP, REFERENCE_MULTISTEP = 0, 1


class LawTables(NamedTuple):
    """The controller's law and reference."""

    kind: int                # LAW_ROBUST_PI, LAW_PRINTED, LAW_FLATNESS or LAW_NDC
    gains: np.ndarray        # (6,) robust-pi: kr, kx, kv, kp, ki, ku; printed: K1[0..2], K2, 0, 0;
                             # flatness: K1..K4, the floor of g3's root [sqrt(Pa)], 0; (17,) NDC: NDC_GAINS
    anti_windup: bool        # robust-pi's anti-windup
    cycle: float             # the law's sampling time [s]
    xv_max: float            # the law's rated spool opening [m] (its design's nominal one)
    reference_kind: int      # REFERENCE_STEP or REFERENCE_MULTISTEP
    reference: np.ndarray    # step: (position [m], at [s]); multistep: (period [s], level0 [m], ...)
    model: tuple             # the law's model of its plant (kernel values; NO_MODEL for robust-pi)
    delay_cycles: int        # cycles the law predicts its plant ahead (flatness)
    weights: np.ndarray      # (order + 1, window) the reference derivatives from the samples (flatness, NDC)
    pump_model: tuple        # the NDC law's nominal pump cylinder (kernel values; NO_PUMP_MODEL for others)
    force_weights: np.ndarray  # (2, 2) the virtual force's rate from its samples (NDC)
    bounds: np.ndarray       # (2,) the position bounds [m] (NDC)
    centres: np.ndarray      # (k,) the neural regressors' velocity centres [m/s] (NDC)
    width: float             # their width [m/s] (NDC)


class LawScratch(NamedTuple):
    """The law's state in a run (:func:`law_scratch`)."""

    state: np.ndarray      # (7,) robust-pi: integral, previous command; printed: integral;
                           # flatness: 1 once started; NDC: _N_*
    samples: np.ndarray    # (window,) the reference's newest samples, oldest first (flatness, NDC)
    refs: np.ndarray       # (order + 1,) the reference and its derivatives (flatness, NDC)
    in_flight: np.ndarray  # (delay_cycles,) the commands sent and not yet applied, oldest first [V]
    force_samples: np.ndarray  # (2,) the virtual force's newest samples [N] (NDC)
    force_rates: np.ndarray    # (2,) the virtual force and its rate [N, N/s] (NDC)
    neural_weights: np.ndarray  # (k + 1,) the pressure observer's W (NDC)
    regressors: np.ndarray      # (k + 1,) its r3 of the last step (NDC)


def law_scratch(law: LawTables) -> LawScratch:
    """A fresh :class:`LawScratch` for ``law``."""
    return LawScratch(np.zeros(7), np.zeros(law.weights.shape[1]), np.zeros(law.weights.shape[0]),
                      np.zeros(law.delay_cycles), np.zeros(law.force_weights.shape[1]),
                      np.zeros(law.force_weights.shape[0]), np.zeros(len(law.centres) + 1),
                      np.zeros(len(law.centres) + 1))


@jitable
def take_sample(samples: np.ndarray, r: float, first: bool) -> None:
    """:meth:`PolynomialDerivatives.update`'s window: ``r`` the newest of ``samples`` (oldest
    first); at the ``first`` sample the samples before it are taken equal to it."""
    if first:
        for j in range(len(samples)):
            samples[j] = r
    else:
        for j in range(len(samples) - 1):
            samples[j] = samples[j + 1]
        samples[len(samples) - 1] = r


@jitable(inline=True)
def step_reference(t: float, kind: int, reference: np.ndarray) -> float:
    """r(t) [m] at ``t`` [s] of a step (``reference = [position, at]``) or a multistep
    (``[period, level0, level1, ...]``), as :mod:`hydrahil.controllers.references` gives it."""
    if kind == REFERENCE_STEP:
        return reference[0] if t >= reference[1] else 0.0
    levels = len(reference) - 1
    return reference[1 + math.floor((t if t >= 0.0 else 0.0) / reference[0]) % levels]


@jitable(inline=True)
def load_pressure(signals: np.ndarray) -> float:
    """P_L [Pa] from the decoded chamber pressures [bar] (``robust_pi._load_pressure``)."""
    return (signals[PA] - signals[PB]) * 1e5


@jitable  # a call of its own: inlined, numba's renaming loses the predicted state
def flatness_step(r: float, signals: np.ndarray, law: LawTables, scratch: LawScratch) -> float:
    """:meth:`DelayCompensatedLaw.step` of :class:`~hydrahil.controllers.flatness.FlatnessLaw`
    with a least-squares reference fit: the valve voltage [V] for the reference ``r`` [m] and
    the decoded ``signals``."""
    values = law.model
    x1, x2, x3, x4 = eha.state_of_readings(signals[X], signals[V], signals[PL], signals[SPOOL], values)
    samples, refs, in_flight = scratch.samples, scratch.refs, scratch.in_flight
    take_sample(samples, r, scratch.state[0] == 0.0)
    scratch.state[0] = 1.0
    fitted_derivatives(law.weights, samples, refs)
    for i in range(len(in_flight)):  # DelayCompensatedLaw.predict
        x1, x2, x3, x4, _substeps, _touched = eha.advance_held(x1, x2, x3, x4, in_flight[i], values, law.cycle)
    gains = law.gains
    u = flatness_voltage(x1, x2, x3, x4, refs[0], refs[1], refs[2], refs[3], refs[4], gains[0], gains[1],
                         gains[2], gains[3], gains[4], values)
    limit = values[14]  # u_max
    u = smaller(larger(u, -limit), limit)
    if len(in_flight):
        for i in range(len(in_flight) - 1):
            in_flight[i] = in_flight[i + 1]
        in_flight[len(in_flight) - 1] = u
    return u


@jitable  # a call of its own, as flatness_step
def ndc_step(r: float, signals: np.ndarray, law: LawTables, scratch: LawScratch) -> float:
    """:meth:`NeuralDisturbanceObserverControl.step <hydrahil.controllers.ndc.NeuralDisturbanceObserverControl.step>`:
    the motor speed command [rpm] for the reference ``r`` [m] and the decoded ``signals``."""
    values, gains, state = law.pump_model, law.gains, scratch.state
    k1, k2, k3, l21, l22, l23, l24, gamma2 = gains[0], gains[1], gains[2], gains[3], gains[4], gains[5], \
        gains[6], gains[7]
    l30, l31, l32, l33, l34, l35, gamma3, eta3 = gains[8], gains[9], gains[10], gains[11], gains[12], \
        gains[13], gains[14], gains[15]
    coupling = gains[16]
    x, v = signals[X], signals[V]
    p1, p2 = signals[PA] * PA_PER_BAR, signals[PB] * PA_PER_BAR
    first = state[_N_STARTED] == 0.0
    state[_N_STARTED] = 1.0
    refs = scratch.refs
    take_sample(scratch.samples, r, first)
    fitted_derivatives(law.weights, scratch.samples, refs)
    _z, x3, dz, s, f2, f3, g3 = surface_terms(x, v, p1, p2, refs[0], refs[1], law.bounds[0], law.bounds[1], k1,
                                              values)
    momentum = values[I_M] * v
    if first:  # the observers start at the first measurement
        state[_N_MOMENTUM] = momentum
        state[_N_X3] = x3
    momentum_hat, d2, eta2, _rate = force_observer_step(state[_N_MOMENTUM], state[_N_D2], state[_N_ETA2], momentum,
                                                        x3, f2, law.cycle, l21, l22, l23, l24, gamma2)
    state[_N_MOMENTUM], state[_N_D2], state[_N_ETA2] = momentum_hat, d2, eta2
    weights, regressors = scratch.neural_weights, scratch.regressors
    x3_hat, d3 = pressure_observer_step(state[_N_X3], state[_N_D3], x3, f3, g3 * state[_N_HELD], v, law.centres,
                                        law.width, weights, regressors, law.cycle, l30, l31, l32, l33, l34, l35,
                                        gamma3, eta3)
    state[_N_X3], state[_N_D3] = x3_hat, d3
    residual = weighted_sum(weights, regressors) + d3
    x3d = virtual_force(dz, refs[2], s, f2, d2, k1, k2, values)
    take_sample(scratch.force_samples, x3d, first)
    fitted_derivatives(law.force_weights, scratch.force_samples, scratch.force_rates)
    u, _e3 = ndc_voltage(x3, x3d, scratch.force_rates[1], f3, residual, s, g3, coupling, k3, values)
    state[_N_HELD] = u
    return setpoint_rpm(u, values[I_U_MAX], values[I_KDR])


@jitable(inline=True)
def control(t: float, signals: np.ndarray, scratch: LawScratch, law: LawTables, trace: np.ndarray,
            row: int) -> float:
    """:meth:`ControllerNode._control` at ``t`` [s] after the first sensor set: the law's command
    [% or V] from the decoded ``signals``, its state in ``scratch`` advanced, its row
    ``(t, r, x, command)`` written into ``trace[row]``."""
    r = step_reference(t, law.reference_kind, law.reference)
    gains = law.gains
    state = scratch.state
    if law.kind == LAW_FLATNESS:
        command = flatness_step(r, signals, law, scratch)
    elif law.kind == LAW_NDC:
        command = ndc_step(r, signals, law, scratch)
    elif law.kind == LAW_PRINTED:  # state[0] the integral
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


def law_tables(law: object, reference: object) -> LawTables | str:
    """The :class:`LawTables` of ``law`` and ``reference``, or why the compiled loop does not run them."""
    from hydrahil.controllers.flatness import FlatnessLaw
    from hydrahil.controllers.ndc import NeuralDisturbanceObserverControl
    from hydrahil.controllers.reference_derivatives import PolynomialDerivatives
    from hydrahil.controllers.references import MultiStepReference, StepReference
    from hydrahil.controllers.robust_pi import RobustPI, RobustPIPrinted

    if type(reference) is StepReference:
        reference_kind, values = REFERENCE_STEP, [reference.position, reference.at]
    elif type(reference) is MultiStepReference:
        reference_kind, values = REFERENCE_MULTISTEP, [reference.period_s, *map(float, reference.levels)]
    else:
        return f"reference {reference} is not a step or multistep"
    model, delay_cycles, weights = NO_MODEL, 0, np.zeros((1, 1))
    pump_model, force_weights, bounds, centres, width = NO_PUMP_MODEL, np.zeros((2, 2)), np.zeros(2), np.zeros(0), 1.0
    if type(law) is RobustPIPrinted:
        kind, anti_windup, xv_max = LAW_PRINTED, False, law.params.xv_max
    elif type(law) is RobustPI:
        kind, anti_windup, xv_max = LAW_ROBUST_PI, bool(law.anti_windup), law.params.xv_max
    elif type(law) is FlatnessLaw:
        if type(law.reference) is not PolynomialDerivatives:
            return "a flatness law with a reference prefilter (reference_bandwidth)"
        kind, anti_windup, xv_max = LAW_FLATNESS, False, law.params.rated_opening
        model, delay_cycles, weights = law.params.kernel_values, law.delay_cycles, law.reference.weights
    elif type(law) is NeuralDisturbanceObserverControl:
        if set(law.gains) != set(NDC_GAINS) or type(law.reference_rates) is not PolynomialDerivatives or \
                type(law.virtual_force_rate) is not PolynomialDerivatives or law.virtual_force_rate.window != 2:
            return "an NDC law with other gains or other reference or virtual-force derivatives"
        kind, anti_windup, xv_max = LAW_NDC, False, 0.0
        weights, pump_model = law.reference_rates.weights, law.params.kernel_values
        force_weights, bounds = law.virtual_force_rate.weights, np.array(law.bounds, dtype=float)
        centres, width = np.array(law.pressure_observer.centres, dtype=float), law.pressure_observer.width
    else:
        return ("a law other than the valve cylinder's robust-pi, robust-pi-printed, the EHA's flatness "
                "or the pump cylinder's ndc")
    # the law's own rated opening and model (nominal), not the plant's
    return LawTables(kind, gains_row(law), anti_windup, law.cycle_s, xv_max, reference_kind,
                     np.array(values, dtype=float), model, delay_cycles, weights, pump_model, force_weights, bounds,
                     centres, float(width))


def gains_row(law: object) -> np.ndarray:
    """The loop's gain row of ``law`` (robust-pi, robust-pi-printed, flatness or ndc) as it is now."""
    from hydrahil.controllers.flatness import FlatnessLaw
    from hydrahil.controllers.ndc import NeuralDisturbanceObserverControl
    from hydrahil.controllers.robust_pi import RobustPI, RobustPIPrinted

    if isinstance(law, NeuralDisturbanceObserverControl):
        return np.array([law.gains[name] for name in NDC_GAINS], dtype=float)

    if isinstance(law, RobustPIPrinted):
        return printed_gains_row(law.K1, law.K2)
    if isinstance(law, FlatnessLaw):
        return np.array([law.K1, law.K2, law.K3, law.K4, law.root_floor, 0.0], dtype=float)
    assert isinstance(law, RobustPI)
    return np.array([law.kr, law.kx, law.kv, law.kp, law.ki, law.ku], dtype=float)


def printed_gains_row(k1: Sequence[float] | np.ndarray, k2: float) -> np.ndarray:
    """The loop's gain row of :class:`~hydrahil.controllers.robust_pi.RobustPIPrinted` with state
    gains ``k1`` [m/m, m s/m, m/Pa] and integral gain ``k2`` [1/s]."""
    return np.array([*np.asarray(k1, dtype=float), float(k2), 0.0, 0.0])
