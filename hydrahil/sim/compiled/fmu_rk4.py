"""A model-exchange FMU's held interval in the compiled loop: :class:`~hydrahil.plants.fmu.solvers.Rk4Stepper`
from machine code.

The same ``ceil(dt / max_step)`` classical RK4 substeps with the same arithmetic in the same
order (``x + h / 2 * k1``, ``x + h / 6 * (k1 + 2 k2 + 2 k3 + k4)``, element by element), the
same FMI calls (``SetTime``, ``SetContinuousStates``, ``GetDerivatives`` /
``GetContinuousStateDerivatives``, ``CompletedIntegratorStep``, ``GetEventIndicators``,
the event iteration of ``NewDiscreteStates`` / ``UpdateDiscreteStates`` between
``EnterEventMode`` and ``EnterContinuousTimeMode``) through the addresses of the functions
FMPy loaded (:func:`~hydrahil.sim.compiled.fmu_plant.ccall`). A call above warning or a
request to terminate is a failed interval, as FMPy's ``FMICallException`` and the stepper's
:class:`~hydrahil.errors.PlantDiverged` make it on the node engine.
"""
from __future__ import annotations

import ctypes
from typing import Any, NamedTuple

import numpy as np

from hydrahil.jit import jitable
from hydrahil.sim.compiled.ccall import ccall

_WARNING = 1
# rows of Rk4Calls.work
_K1, _K2, _K3, _K4, _STAGE, _X = range(6)


class Rk4Calls(NamedTuple):
    """A model-exchange FMU's integration calls and working arrays (:func:`rk4_calls`)."""

    set_time: int
    set_states: int          # SetContinuousStates
    get_states: int          # GetContinuousStates
    get_derivatives: int     # GetDerivatives (FMI 3.0: GetContinuousStateDerivatives)
    get_indicators: int      # GetEventIndicators
    completed_step: int      # CompletedIntegratorStep
    enter_event_mode: int
    update_discrete: int     # NewDiscreteStates (FMI 3.0: UpdateDiscreteStates)
    enter_continuous: int    # EnterContinuousTimeMode
    max_step: float          # largest substep [s]
    nx: int
    nz: int
    work: np.ndarray         # (6, max(nx, 1)) the stages' rates k1..k4, the stage's states, the states
    z: np.ndarray            # (max(nz, 1),) the event indicators after the substep
    z_before: np.ndarray     # (max(nz, 1),) those before it
    booleans: np.ndarray     # (2,) int32 fmi2CompletedIntegratorStep's two answers
    event_info: np.ndarray   # (8,) int32 the fmi2EventInfo: five fmi2Boolean, nextEventTime at word 6
    flags: np.ndarray        # (8,) uint8 FMI 3.0: CompletedIntegratorStep's two answers,
                             # UpdateDiscreteStates' five from [2]
    next_time: np.ndarray    # (1,) FMI 3.0 UpdateDiscreteStates' nextEventTime [s]


def _address(functions: dict, name: str) -> int:
    return ctypes.cast(functions[name], ctypes.c_void_p).value or 0


def rk4_calls(plant: Any) -> Rk4Calls:
    """The :class:`Rk4Calls` of ``plant``'s :class:`~hydrahil.plants.fmu.solvers.Rk4Stepper`
    (an :class:`~hydrahil.plants.fmu.FmuPlant` of a model-exchange FMU), its event indicators
    as the stepper holds them."""
    instance, stepper = plant.instance, plant.stepper
    functions = instance.fmu._functions
    if instance.fmi3:
        names = ("fmi3SetTime", "fmi3SetContinuousStates", "fmi3GetContinuousStates",
                 "fmi3GetContinuousStateDerivatives", "fmi3GetEventIndicators", "fmi3CompletedIntegratorStep",
                 "fmi3EnterEventMode", "fmi3UpdateDiscreteStates", "fmi3EnterContinuousTimeMode")
    else:
        names = ("fmi2SetTime", "fmi2SetContinuousStates", "fmi2GetContinuousStates", "fmi2GetDerivatives",
                 "fmi2GetEventIndicators", "fmi2CompletedIntegratorStep", "fmi2EnterEventMode",
                 "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode")
    nx, nz = instance.nx, instance.nz
    z_before = np.zeros(max(nz, 1))
    z_before[:nz] = stepper._z_before
    set_time, set_states, get_states, get_derivatives, get_indicators, completed_step, enter_event_mode, \
        update_discrete, enter_continuous = (_address(functions, name) for name in names)
    return Rk4Calls(set_time, set_states, get_states, get_derivatives, get_indicators, completed_step,
                    enter_event_mode, update_discrete, enter_continuous, float(stepper.max_step), nx, nz,
                    np.zeros((6, max(nx, 1))), np.zeros(max(nz, 1)), z_before, np.zeros(2, dtype=np.int32),
                    np.zeros(8, dtype=np.int32), np.zeros(8, dtype=np.uint8), np.zeros(1))


def no_rk4() -> Rk4Calls:
    """The :class:`Rk4Calls` of a run without a model-exchange FMU: never called."""
    return Rk4Calls(0, 0, 0, 0, 0, 0, 0, 0, 0, 1.0, 0, 0, np.zeros((6, 1)), np.zeros(1), np.zeros(1),
                    np.zeros(2, dtype=np.int32), np.zeros(8, dtype=np.int32), np.zeros(8, dtype=np.uint8), np.zeros(1))


@jitable(inline=True)
def _rates(r: Rk4Calls, c: int, t: float, stage: int, rates: int) -> bool:
    """Rk4Stepper._rates: the derivatives at ``t`` [s] of the states in ``work[stage]`` into ``work[rates]``."""
    base, row = r.work.ctypes.data, r.work.shape[1] * 8
    if ccall(r.set_time, (c, t)) > _WARNING:
        return False
    if ccall(r.set_states, (c, base + stage * row, r.nx)) > _WARNING:
        return False
    return ccall(r.get_derivatives, (c, base + rates * row, r.nx)) <= _WARNING


@jitable(inline=True)
def _indicators(r: Rk4Calls, c: int) -> bool:
    if r.nz:
        return ccall(r.get_indicators, (c, r.z.ctypes.data, r.nz)) <= _WARNING
    return True


@jitable(inline=True)
def _sign(value: float) -> float:
    """np.sign of one value (NaN stays NaN)."""
    if value > 0.0:
        return 1.0
    if value < 0.0:
        return -1.0
    return value


@jitable(inline=True)
def _event_iteration(r: Rk4Calls, c: int, fmi3: bool) -> tuple[bool, bool]:
    """FmuInstance.event_iteration: ``(ok, the continuous states changed)``."""
    changed = False
    flags, info = r.flags.ctypes.data, r.event_info.ctypes.data
    while True:
        if fmi3:
            for k in range(2, 7):
                r.flags[k] = 0
            status = ccall(r.update_discrete, (c, flags + 2, flags + 3, flags + 4, flags + 5, flags + 6,
                                                r.next_time.ctypes.data))
            needed, terminate, values_changed = r.flags[2] != 0, r.flags[3] != 0, r.flags[5] != 0
        else:
            for k in range(len(r.event_info)):
                r.event_info[k] = 0
            status = ccall(r.update_discrete, (c, info))
            words = r.event_info
            needed, terminate, values_changed = words[0] != 0, words[1] != 0, words[3] != 0
        if status > _WARNING or terminate:
            return False, changed
        changed = changed or values_changed
        if not needed:
            return True, changed


@jitable(inline=True)
def _after_substep(r: Rk4Calls, c: int, fmi3: bool) -> bool:
    """Rk4Stepper._after_substep: the step completed, the event indicators watched, an event
    iterated where asked or crossed (the states read back where it changed them)."""
    if fmi3:
        r.flags[0] = 0
        r.flags[1] = 0
        flags = r.flags.ctypes.data
        status = ccall(r.completed_step, (c, 1, flags, flags + 1))
        asked, terminate = r.flags[0] != 0, r.flags[1] != 0
    else:
        r.booleans[0] = 0
        r.booleans[1] = 0
        booleans = r.booleans.ctypes.data
        status = ccall(r.completed_step, (c, 1, booleans, booleans + 4))
        asked, terminate = r.booleans[0] != 0, r.booleans[1] != 0
    if status > _WARNING or terminate or not _indicators(r, c):
        return False
    crossed = False
    for k in range(r.nz):
        if _sign(r.z[k]) != _sign(r.z_before[k]):
            crossed = True
        r.z_before[k] = r.z[k]
    if not (asked or crossed):
        return True
    if ccall(r.enter_event_mode, (c,)) > _WARNING:
        return False
    ok, changed = _event_iteration(r, c, fmi3)
    if not ok or ccall(r.enter_continuous, (c,)) > _WARNING or not _indicators(r, c):
        return False
    for k in range(r.nz):
        r.z_before[k] = r.z[k]
    if changed and r.nx:
        row = r.work.shape[1] * 8
        if ccall(r.get_states, (c, r.work.ctypes.data + _X * row, r.nx)) > _WARNING:
            return False
    return True


@jitable(inline=True)
def rk4_advance(r: Rk4Calls, c: int, fmi3: bool, t: float, dt: float) -> bool:
    """Rk4Stepper.advance: integrate from ``t`` over ``dt`` [s] with the inputs held; False when a
    call failed or the FMU asked to terminate."""
    nx, w = r.nx, r.work
    n = max(1, int(np.ceil(dt / r.max_step - 1e-9)))
    h = dt / n
    row = w.shape[1] * 8
    if nx and ccall(r.get_states, (c, w.ctypes.data + _X * row, nx)) > _WARNING:
        return False
    for i in range(n):
        t0 = t + i * h
        if nx:
            for j in range(nx):
                w[_STAGE, j] = w[_X, j]
            if not _rates(r, c, t0, _STAGE, _K1):
                return False
            for j in range(nx):
                w[_STAGE, j] = w[_X, j] + h / 2 * w[_K1, j]
            if not _rates(r, c, t0 + h / 2, _STAGE, _K2):
                return False
            for j in range(nx):
                w[_STAGE, j] = w[_X, j] + h / 2 * w[_K2, j]
            if not _rates(r, c, t0 + h / 2, _STAGE, _K3):
                return False
            for j in range(nx):
                w[_STAGE, j] = w[_X, j] + h * w[_K3, j]
            if not _rates(r, c, t0 + h, _STAGE, _K4):
                return False
            for j in range(nx):
                w[_X, j] = w[_X, j] + h / 6 * (w[_K1, j] + 2 * w[_K2, j] + 2 * w[_K3, j] + w[_K4, j])
        if ccall(r.set_time, (c, t + (i + 1) * h)) > _WARNING:
            return False
        if nx and ccall(r.set_states, (c, w.ctypes.data + _X * row, nx)) > _WARNING:
            return False
        if not _after_substep(r, c, fmi3):
            return False
    return True
