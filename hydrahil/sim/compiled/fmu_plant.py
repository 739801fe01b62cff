"""An FMU as the compiled loop's plant: its per-tick C calls from machine code.

:class:`~hydrahil.plants.fmu.FmuPlant` steps the FMU through
:class:`~hydrahil.plants.fmu.exchange.TickExchange` (ctypes, from Python). Here the same
three calls - the held command in (``fmi2SetReal`` / ``fmi3SetFloat64``), ``DoStep``, the
outputs out (``fmi2GetReal`` / ``fmi3GetFloat64``) - and the ``clock_gettime`` that times
each step are made from the compiled loop through the functions' addresses, which
:func:`fmu_calls` reads from the instance FMPy loaded and initialised. The addresses are
arguments of the loop, never constants of its machine code, so the loop stays cached on
disk for every FMU and run (:mod:`.ccall`). A model-exchange FMU's ``DoStep`` is the
RK4 substeps of :mod:`.fmu_rk4`. A status above warning, an FMI 3.0 step that asks to
terminate, or an output that is not finite is a failed step, as
:meth:`TickExchange.do_step` and :meth:`FmuPlant._advance` judge it.
"""
from __future__ import annotations

import ctypes
import time
from typing import Any, NamedTuple

import numpy as np

from hydrahil.jit import jitable
from hydrahil.sim.compiled.ccall import call_values, ccall
from hydrahil.sim.compiled.fmu_rk4 import Rk4Calls, no_rk4, rk4_advance, rk4_calls

#: Status of an FMI call above which it failed (fmi2Warning, fmi3Warning).
_WARNING = 1


class FmuCalls(NamedTuple):
    """One FMU instance's per-tick calls: addresses of its functions, its instance and the
    buffers they read and write (kept alive here while the loop runs)."""

    fmi3: bool
    model_exchange: bool       # integrated by the RK4 substeps of ``rk4`` (else DoStep)
    component: int             # the instance (fmi2Component, fmi3Instance)
    set_values: int            # fmi2SetReal or fmi3SetFloat64
    get_values: int            # fmi2GetReal or fmi3GetFloat64
    do_step: int               # fmi2DoStep or fmi3DoStep (co-simulation)
    rk4: Rk4Calls              # the integrator's calls (model exchange)
    clock: int                 # clock_gettime of the C library
    clock_id: int              # CLOCK_MONOTONIC, the clock of time.perf_counter
    command_refs: np.ndarray   # (1,) uint32 value reference of the command input
    command_values: np.ndarray  # (1,) the held command [FMU unit]
    command_factor: float      # FMU unit per model unit of the command signal
    output_refs: np.ndarray    # (k,) uint32 value references of the outputs
    output_values: np.ndarray  # (k,) the outputs after the last step [FMU units]
    output_slots: np.ndarray   # (k,) int64 slot of each output in the plant's value vector
    output_factors: np.ndarray  # (k,) model unit per FMU unit of each output
    answers: np.ndarray        # (4,) uint8 fmi3DoStep's event, terminate, early-return answers
    last_time: np.ndarray      # (1,) fmi3DoStep's last successful time [s]
    timespec: np.ndarray       # (2,) int64 clock_gettime's seconds and nanoseconds
    durations: np.ndarray      # (ticks,) wall time of each step [s]
    time: np.ndarray           # (1,) the FMU's time after the run [s] (FmuPlant.t)


def _address(function: Any) -> int:
    return ctypes.cast(function, ctypes.c_void_p).value or 0


def clock_function() -> int:
    """Address of the C library's ``clock_gettime`` (0: none on this platform)."""
    try:
        return _address(ctypes.CDLL(None).clock_gettime)
    except (AttributeError, OSError, TypeError):
        return 0


def fmu_calls(plant: Any, slots: tuple[str, ...], ticks: int) -> FmuCalls:
    """The :class:`FmuCalls` of the initialised ``plant`` (an :class:`~hydrahil.plants.fmu.FmuPlant`
    with one command input; co-simulation, or model exchange on its RK4 stepper) for ``ticks``
    steps; ``slots`` names the plant's value vector (the loop's ``PLANT_SIGNALS``)."""
    instance = plant.instance
    functions = instance.fmu._functions  # FMPy's loaded functions
    prefix = "fmi3" if instance.fmi3 else "fmi2"
    (command,), outputs = plant.variables.commands, plant.variables.outputs
    model_exchange = not instance.co_simulation
    return FmuCalls(
        bool(instance.fmi3), model_exchange, int(ctypes.cast(instance.fmu.component, ctypes.c_void_p).value or 0),
        _address(functions[f"{prefix}SetFloat64" if instance.fmi3 else "fmi2SetReal"]),
        _address(functions[f"{prefix}GetFloat64" if instance.fmi3 else "fmi2GetReal"]),
        0 if model_exchange else _address(functions[f"{prefix}DoStep"]),
        rk4_calls(plant) if model_exchange else no_rk4(), clock_function(), int(time.CLOCK_MONOTONIC),
        np.array([command.value_reference], dtype=np.uint32), np.array(plant.held_commands, dtype=float),
        float(command.factor), np.array([v.value_reference for v in outputs], dtype=np.uint32),
        np.array(plant.state, dtype=float), np.array([slots.index(v.role) for v in outputs], dtype=np.int64),
        np.array([v.factor for v in outputs], dtype=float), np.zeros(4, dtype=np.uint8), np.zeros(1),
        np.zeros(2, dtype=np.int64), np.zeros(ticks), np.array([plant.t]))


def no_fmu() -> FmuCalls:
    """The :class:`FmuCalls` of a native plant's run: never called."""
    refs = np.zeros(0, dtype=np.uint32)
    return FmuCalls(False, False, 0, 0, 0, 0, no_rk4(), 0, 0, refs, np.zeros(1), 1.0, refs, np.zeros(0), np.zeros(0, dtype=np.int64),
                    np.zeros(0), np.zeros(4, dtype=np.uint8), np.zeros(1), np.zeros(2, dtype=np.int64), np.zeros(0),
                    np.zeros(1))


# -- what the loop calls ---------------------------------------------------------------------------

@jitable(inline=True)
def fmu_hold(f: FmuCalls, command: float) -> bool:
    """:meth:`FmuPlant.apply_command`: ``command`` [model unit] held as the FMU's input (a
    non-finite value as zero); False when the call failed."""
    value = command * f.command_factor
    f.command_values[0] = value if np.isfinite(value) else 0.0
    status = call_values(f.set_values, f.component, f.command_refs.ctypes.data, len(f.command_refs),
                         f.command_values.ctypes.data, f.fmi3)
    return status <= _WARNING


@jitable(inline=True)
def _now(f: FmuCalls) -> float:
    ccall(f.clock, (f.clock_id, f.timespec.ctypes.data))
    return f.timespec[0] + f.timespec[1] * 1e-9


@jitable(inline=True)
def fmu_step(f: FmuCalls, t: float, dt: float) -> tuple[bool, float]:
    """One ``DoStep`` (or the RK4 substeps) from ``t`` over ``dt`` [s] and the outputs read after
    it (:meth:`FmuPlant._advance`); ``(ok, wall time [s])``, not ok when a call failed, the FMU
    asked to terminate or an output is not finite."""
    started = _now(f)
    if f.model_exchange:
        status = 0 if rk4_advance(f.rk4, f.component, f.fmi3, t, dt) else _WARNING + 1
    elif f.fmi3:  # noSetFMUStatePriorToCurrentPoint true; event, terminate, early return, last time
        flags = f.answers.ctypes.data
        status = ccall(f.do_step, (f.component, t, dt, 1, flags, flags + 1, flags + 2, f.last_time.ctypes.data))
    else:
        status = ccall(f.do_step, (f.component, t, dt, 1))
    ok = status <= _WARNING and not (f.fmi3 and f.answers[1] != 0)
    if ok:
        status = call_values(f.get_values, f.component, f.output_refs.ctypes.data, len(f.output_refs),
                             f.output_values.ctypes.data, f.fmi3)
        ok = status <= _WARNING
    spent = _now(f) - started
    for value in f.output_values:
        if not np.isfinite(value):
            ok = False
    return ok, spent
