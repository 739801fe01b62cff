"""Ideal reference loops on the nonlinear valve-cylinder plant (no bus, no quantisation).

Two loops, both integrated with ``scipy.integrate.solve_ivp``:

* the book's printed law in continuous time, its integral state appended to the
  plant ODE (Radau: the pressure-feedback pole near 1e6 rad/s makes it stiff);
* a sampled-data loop: the one loop of :mod:`hydrahil.sim.drive_loop` (a
  :class:`~hydrahil.controllers.base.ControlLaw` stepped every ``law.cycle_s`` on the
  exact plant state in DBC units, its command held and reaching the valve
  ``delay_cycles`` cycles later) on :class:`IntegratedValveCylinder`, which integrates
  the plant afresh over each held interval. Within one cycle the plant is not stiff
  at these time scales, so an explicit high-order method (DOP853) is the default
  there; it agrees with Radau to 1e-9 m.

Both start from rest (:func:`equilibrium_state`) and report on a fine time grid.
"""
from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from hydrahil.controllers.base import ControlLaw
from hydrahil.controllers.reference_base import Reference
from hydrahil.metrics import performance
from hydrahil.plants.valve_cylinder import (
    ValveCylinderParams,
    ValveCylinderPlant,
    derivatives,
    equilibrium_state,
    saturate_spool,
)
from hydrahil.sim.drive_loop import run_sampled_loop

RTOL = 1e-9
#: Relative part of the absolute tolerance, applied to the state scales below.
ATOL_SCALED = 1e-12


@dataclass(frozen=True)
class LoopResult:
    """Trajectory of one ideal loop on the output grid.

    Attributes
    ----------
    t : ndarray
        Times [s].
    states : ndarray
        Plant states ``x, v, p1, p2, xv`` per time, shape ``(n, 5)`` [SI]; without a
        valve lag the spool column holds the spool command reaching the valve.
    reference : ndarray
        Reference [m].
    command : ndarray
        Spool command reaching the valve, after saturation [m].
    itse : float
        ``integral t (r - x)**2 dt`` over the run [m^2 s^2].
    """

    t: np.ndarray
    states: np.ndarray
    reference: np.ndarray
    command: np.ndarray
    itse: float

    @property
    def position(self) -> np.ndarray:
        """Piston position [m]."""
        return self.states[:, 0]

    def overshoot(self) -> float:
        """Overshoot past the final reference as a fraction of the step [-]."""
        return performance.overshoot(self.t, self.position, self.reference[-1], self.position[0])

    def settling_time(self, band: float = 0.02) -> float:
        """Time to stay within ``band`` (fraction of the step) of the final reference [s]."""
        return performance.settling_time(self.t, self.position, self.reference[-1], band)


def _atol(p: ValveCylinderParams) -> np.ndarray:
    scale = np.array([p.L, 1.0, p.Ps, p.Ps, p.xv_max])
    return ATOL_SCALED * scale


def _result(t: np.ndarray, states: np.ndarray, reference: Reference, command: np.ndarray) -> LoopResult:
    r = np.asarray(reference(t), dtype=float)
    return LoopResult(t, states, r, command, performance.itse(t, r - states[:, 0]))


def simulate_continuous_printed(params: ValveCylinderParams, gains: tuple[Sequence[float] | np.ndarray, float],
                                reference: Reference, t_end: float = 10.0,
                                saturate: bool = True, x0: float = 0.0,
                                dt_out: float = 1e-4) -> LoopResult:
    """Book law ``x_v = -K2 int(r - x_p) - K1 [x_p, v_p, P_L]`` in continuous time.

    Parameters
    ----------
    params : ValveCylinderParams
        Plant parameters.
    gains : tuple
        ``(K1, K2)``: K1 [m/m, m s/m, m/Pa], K2 [1/s].
    reference : callable
        ``r(t)`` [m].
    t_end : float
        Run length [s].
    saturate : bool
        Clip the spool at the rated opening ``params.xv_max``.
    x0 : float
        Start position [m].
    dt_out : float
        Output grid step [s].
    """
    k1 = np.asarray(gains[0], dtype=float)
    k2 = float(gains[1])
    plant = params if saturate else params.with_overrides(xv_max=1e3)

    def command(y):
        return -k2 * y[5] - k1[0] * y[0] - k1[1] * y[1] - k1[2] * (y[2] - y[3])

    def rhs(t, y):
        dy = derivatives(t, y[:5], (command(y),), plant)
        dy.append(reference(t) - y[0])
        return dy

    y0 = [*equilibrium_state(params, x0), 0.0]
    atol = np.append(_atol(params), ATOL_SCALED)
    edges = [0.0, *reference.breaks(t_end), t_end] if hasattr(reference, "breaks") else [0.0, t_end]
    t_out = np.linspace(0.0, t_end, round(t_end / dt_out) + 1)
    y_out = np.empty((len(t_out), 6))
    for a, b in itertools.pairwise(edges):
        sol = solve_ivp(rhs, (a, b), y0, method="Radau", rtol=RTOL, atol=atol, dense_output=True)
        if not sol.success:
            raise RuntimeError(f"continuous loop integration failed: {sol.message}")
        inside = (t_out >= a) & (t_out <= b)
        y_out[inside] = sol.sol(t_out[inside]).T
        y0 = sol.y[:, -1]
    cmd = np.array([saturate_spool(command(y), plant) for y in y_out])
    if params.tau_v == 0.0:
        y_out[:, 4] = cmd
    return _result(t_out, y_out[:, :5], reference, cmd)


class IntegratedValveCylinder(ValveCylinderPlant):
    """The emulator's valve cylinder integrated afresh by ``solve_ivp`` over each held
    interval, its trajectory kept (commands, fail-safe and sensors as the emulator's).

    Parameters
    ----------
    params : ValveCylinderParams
    x0 : float
        Start position [m], at rest.
    substeps : int
        Output points per cycle; 1 keeps the samples only and skips the dense output.
    method : str
        ``solve_ivp`` method of each interval.
    """

    def __init__(self, params: ValveCylinderParams, x0: float = 0.0, substeps: int = 10,
                 method: str = "DOP853") -> None:
        super().__init__(params, x0)
        self.substeps, self.method = substeps, method
        self.intervals = 0
        self.cycle_s = 0.0
        self._atol = _atol(params)
        self.t_out: list = []
        self.y_out: list = []
        self.u_out: list = []

    def _advance(self, dt: float) -> None:
        self.cycle_s = dt
        t_k, t_next = self.intervals * dt, (self.intervals + 1) * dt
        spool = saturate_spool(self.xv_cmd, self.params)
        u = (spool,)
        dense = self.substeps > 1
        sol = solve_ivp(lambda t, y: derivatives(t, y, u, self.params), (t_k, t_next), self.state,
                        method=self.method, rtol=RTOL, atol=self._atol, dense_output=dense,
                        first_step=t_next - t_k)
        if not sol.success:
            raise RuntimeError(f"sampled loop integration failed at t={t_k:.4f} s: {sol.message}")
        t = t_k + np.arange(self.substeps) / self.substeps * dt
        self.t_out.append(t)
        self.y_out.append(sol.sol(t).T if dense else np.array([self.state]))
        self.u_out.append(np.full(self.substeps, spool))
        self.state = list(sol.y[:, -1])
        self.intervals += 1

    def trajectory(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(t, states, spool)`` on the output grid, the end of the last interval included."""
        t = np.concatenate([*self.t_out, [self.intervals * self.cycle_s]])
        y = np.vstack([*self.y_out, np.array([self.state])])
        u = np.concatenate([*self.u_out, [saturate_spool(self.xv_cmd, self.params)]])
        return t, y, u


def simulate_sampled(params: ValveCylinderParams, law: ControlLaw, reference: Reference, t_end: float = 10.0,
                     delay_cycles: int = 1, x0: float = 0.0, substeps: int = 10,
                     method: str = "DOP853") -> LoopResult:
    """The sampled loop (:func:`~hydrahil.sim.drive_loop.run_sampled_loop`) on the
    reference-grade integration of the plant: ``law.step`` every cycle, command held
    and delayed.

    Parameters
    ----------
    params : ValveCylinderParams
        Plant parameters.
    law : ControlLaw
        Control law; it is reset first. Its ``ValveCommand`` [%] maps to the spool
        command ``percent / 100 * params.xv_max`` [m].
    reference : callable
        ``r(t)`` [m], sampled at the cycle times.
    t_end : float
        Run length [s], rounded to whole cycles.
    delay_cycles : int
        Cycles between sampling and the command reaching the valve (1: the command
        computed at ``t_k`` acts on ``[t_{k+1}, t_{k+2})``).
    x0 : float
        Start position [m].
    substeps : int
        Output points per cycle; 1 keeps the samples only and skips the dense
        output, about twice as fast.
    method : str
        ``solve_ivp`` method for each cycle.
    """
    plant = IntegratedValveCylinder(params, x0, substeps, method)
    run_sampled_loop(plant, law, reference, t_end, delay_cycles)
    t, y, u = plant.trajectory()
    if params.tau_v == 0.0:
        y[:, 4] = u
    return _result(t, y, reference, u)
