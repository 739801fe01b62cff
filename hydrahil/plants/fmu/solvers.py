"""Stepping a model-exchange FMU over one held-input interval.

:class:`Rk4Stepper`: the project's fixed-step classical RK4, ``ceil(dt / max_step)`` equal
substeps per interval (as the native plants take substeps), the event indicators watched
after each substep (a sign change, or ``completedIntegratorStep`` asking for it, runs the
event iteration there, a state event located inside the substep by bisection; a time event
ends the substep there). :class:`CvodeStepper`: FMPy's CVode wrapper (SUNDIALS, BDF),
restarted at each interval since the inputs jump there, state events located by CVode.
Both stop at the time events the FMU announces, and the plant runs the event iteration at a
step of the held inputs of an FMU with event indicators (:meth:`Rk4Stepper.input_step`), as
FMPy's own simulation meets an input step as a time event.
"""
from __future__ import annotations

import math
from ctypes import POINTER, c_double
from typing import Any

import numpy as np

from hydrahil.errors import PlantDiverged
from hydrahil.plants.fmu.instance import FmuInstance

#: Largest RK4 substep of a model-exchange FMU by default [s].
DEFAULT_MAX_STEP = 1e-4
#: A time event this close to a substep's end [substeps] is met at its end.
EVENT_TIME_TOLERANCE = 1e-9
#: Bisections locating a state event inside an RK4 substep (to 2**-30 of it).
LOCATE_ITERATIONS = 30


class _NoInput:
    """The ``input`` FMPy's CVode wrapper applies at each root evaluation: inputs are held here."""

    def apply(self, t: float) -> None:
        """Nothing: the plant set the inputs for the interval."""


class Rk4Stepper:
    """Fixed-step RK4 of a model-exchange FMU; ``max_step`` [s] bounds the substep."""

    def __init__(self, instance: FmuInstance, max_step: float = DEFAULT_MAX_STEP):
        self.instance, self.fmu = instance, instance.fmu
        self.max_step = max_step
        n = max(instance.nx, 1)
        self.x, self.dx = np.zeros(n), np.zeros(n)
        self._px = self.x.ctypes.data_as(POINTER(c_double))
        self._pdx = self.dx.ctypes.data_as(POINTER(c_double))
        self.z = np.zeros(max(instance.nz, 1))
        self._pz = self.z.ctypes.data_as(POINTER(c_double))
        self._get_dx = self.fmu.getContinuousStateDerivatives if instance.fmi3 else self.fmu.getDerivatives
        self.substeps_used = 0
        self._z_before = self._indicators()

    def _indicators(self) -> np.ndarray:
        if not self.instance.nz:
            return self.z[:0].copy()
        self.fmu.getEventIndicators(self._pz, self.instance.nz)
        return self.z.copy()

    def _rates(self, t: float, x: np.ndarray) -> np.ndarray:
        self.fmu.setTime(t)
        self.x[:] = x
        self.fmu.setContinuousStates(self._px, self.instance.nx)
        self._get_dx(self._pdx, self.instance.nx)
        return self.dx.copy()

    def advance(self, t: float, dt: float) -> None:
        """Integrate from ``t`` over ``dt`` [s] with the inputs held; a time event inside a
        substep, or a state event located inside it, ends it there and the rest follows."""
        nx = self.instance.nx
        n = max(1, math.ceil(dt / self.max_step - 1e-9))
        self.substeps_used = n
        h = dt / n
        tolerance = EVENT_TIME_TOLERANCE * h
        if nx:
            self.fmu.getContinuousStates(self._px, nx)
        x = self.x.copy()
        for i in range(n):
            now, t1 = t + i * h, t + (i + 1) * h
            while now < t1:
                due = self.instance.next_event_time
                end = due if now < due < t1 - tolerance else t1
                x, reached = self._to_event(now, x, end)
                x = self._after_substep(x, time_event=reached == end and self.instance.next_event_time <= end + tolerance)
                now = reached

    def _to_event(self, t0: float, x: np.ndarray, t1: float) -> tuple[np.ndarray, float]:
        """RK4 from ``x`` at ``t0`` to ``t1`` [s], or to just after the first sign change of an event
        indicator inside, located by bisection (:data:`LOCATE_ITERATIONS`): the states and the time reached."""
        x1 = self._rk4(t0, x, t1 - t0)
        if not self._crossed():
            return x1, t1
        before, after = t0, t1
        for _ in range(LOCATE_ITERATIONS):
            middle = 0.5 * (before + after)
            self._rk4(t0, x, middle - t0)
            if self._crossed():
                after = middle
            else:
                before = middle
        return self._rk4(t0, x, after - t0), after

    def _crossed(self) -> bool:
        """Whether an event indicator changed sign since the last accepted step."""
        return bool(np.any(np.sign(self._indicators()) != np.sign(self._z_before)))

    def _rk4(self, t0: float, x: np.ndarray, h: float) -> np.ndarray:
        """One classical RK4 step of ``h`` [s] from ``x`` at ``t0``; the states set in the FMU at ``t0 + h``."""
        nx = self.instance.nx
        if nx:
            k1 = self._rates(t0, x)
            k2 = self._rates(t0 + h / 2, x + h / 2 * k1)
            k3 = self._rates(t0 + h / 2, x + h / 2 * k2)
            k4 = self._rates(t0 + h, x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            self.x[:] = x
        self.fmu.setTime(t0 + h)
        if nx:
            self.fmu.setContinuousStates(self._px, nx)
        return x

    def _after_substep(self, x: np.ndarray, time_event: bool = False) -> np.ndarray:
        """``completedIntegratorStep`` and the event indicators; the states after any event (a
        step event, an indicator's sign change, or the ``time_event`` due now)."""
        asked, terminate = self.fmu.completedIntegratorStep()[:2]
        if terminate:
            raise PlantDiverged("asked to terminate")
        z = self._indicators()
        crossed = bool(np.any(np.sign(z) != np.sign(self._z_before)))
        self._z_before = z
        if not (asked or crossed or time_event):
            return x
        changed = event_mode_iteration(self.instance)
        self._z_before = self._indicators()
        if changed and self.instance.nx:
            self.fmu.getContinuousStates(self._px, self.instance.nx)
            return self.x.copy()
        return x

    def input_step(self) -> None:
        """The event iteration at a step of the held inputs, before the interval after it."""
        event_mode_iteration(self.instance)
        self._z_before = self._indicators()


class CvodeStepper:
    """FMPy's CVode (relative tolerance ``rtol``) on a model-exchange FMU; ``max_step`` [s] bounds its step."""

    def __init__(self, instance: FmuInstance, max_step: float = DEFAULT_MAX_STEP, rtol: float = 1e-8):
        from fmpy.sundials import CVodeSolver
        fmu = instance.fmu
        self.instance, self.fmu = instance, fmu
        self.substeps_used = 0
        self.solver: Any = CVodeSolver(
            nx=instance.nx, nz=instance.nz, get_x=fmu.getContinuousStates, set_x=fmu.setContinuousStates,
            get_dx=fmu.getContinuousStateDerivatives if instance.fmi3 else fmu.getDerivatives,
            get_z=fmu.getEventIndicators, get_nominals=fmu.getNominalsOfContinuousStates, set_time=fmu.setTime,
            input=_NoInput(), startTime=0.0, maxStep=max_step * 100, relativeTolerance=rtol)

    def advance(self, t: float, dt: float) -> None:
        """Integrate from ``t`` to ``t + dt`` [s] with the inputs held (CVode restarted at ``t``),
        stopping at the FMU's time events."""
        end = t + dt
        self.solver.reset(t)
        now = t
        while now < end:
            due = self.instance.next_event_time
            try:
                event, _, now = self.solver.step(now, due if now < due < end else end)
            except RuntimeError as exc:
                raise PlantDiverged(str(exc)) from None
            self.fmu.setTime(now)
            asked, terminate = self.fmu.completedIntegratorStep()[:2]
            if terminate:
                raise PlantDiverged("asked to terminate")
            if event or asked or now >= due - EVENT_TIME_TOLERANCE * dt:
                event_mode_iteration(self.instance)
                self.solver.reset(now)

    def input_step(self) -> None:
        """The event iteration at a step of the held inputs (CVode restarts at each interval anyway)."""
        event_mode_iteration(self.instance)


def event_mode_iteration(instance: FmuInstance) -> bool:
    """Event mode, the event iteration, back to continuous time; whether the continuous states changed."""
    instance.fmu.enterEventMode()
    changed = instance.event_iteration()
    instance.fmu.enterContinuousTimeMode()
    return changed
