"""Valve-controlled symmetric cylinder (book chapter 1), chamber pressures kept apart.

States (SI): ``x`` piston position [m], ``v`` piston velocity [m/s], ``p1``, ``p2``
chamber pressures [Pa], ``xv`` spool position [m]. Input: ``xv_cmd`` spool command [m].

The load-flow form of the book (one state ``P_L = P1 - P2``) follows from this one when
``P1 + P2 = Ps``; an emulator that publishes both chamber pressures needs them apart:

    dP1/dt = beta / V1 * (Q1 - A v - QL),     V1 = V0 + A x
    dP2/dt = beta / V2 * (A v - Q2 + QL),     V2 = V0 + A (L - x)
    QL     = Cl (P1 - P2)                     internal leakage across the piston
    Q1, Q2 = sharp-edged orifice flows Cd w xv sqrt(2 dp / rho)
    dv/dt  = (A (P1 - P2) - d v - k x - F0) / m      (dP/dt >= 0 at P <= 0: cavitation floor)
    dxv/dt = (sat(xv_cmd) - xv) / tau_v    (xv = sat(xv_cmd) when tau_v = 0)
"""
from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from hydrahil.errors import ConfigError
from hydrahil.jit import Kernel, jitable, larger, smaller
from hydrahil.plants.base import Plant
from hydrahil.plants.command_guard import CommandGuard
from hydrahil.plants.end_stops import stop_at_ends
from hydrahil.plants.integrators import substeps_for
from hydrahil.plants.lag import lagged
from hydrahil.plants.parameters import Overridable, check_parameters

if TYPE_CHECKING:
    import numpy as np

STATE_NAMES = ("x", "v", "p1", "p2", "xv")


@dataclass(frozen=True)
class ValveCylinderParams(Overridable):
    """Physical parameters, SI units. Defaults: Table 1 of book chapter 1.

    Values the book does not give are marked; they are plausible industrial choices.
    """

    Ps: float = 17e6          # supply pressure [Pa]
    m: float = 12.3           # load mass [kg]
    d: float = 250.0          # viscous damping [N s/m]
    beta: float = 689e6       # bulk modulus [Pa]
    k: float = 30e3           # load stiffness [N/m]
    A: float = 6.33e-4        # piston area, both sides [m^2]
    V0: float = 88.7e-6       # line volume per side [m^3]
    rho: float = 847.0        # oil density [kg/m^3]
    Cd: float = 0.6           # discharge coefficient [-]
    w: float = 20.75e-3       # orifice area gradient [m]
    L: float = 0.5            # stroke [m]
    F0: float = 0.0           # constant unknown load force [N]
    Pt: float = 0.0           # tank pressure [Pa] (not given: gauge zero)
    xv_max: float = 1e-3      # rated spool opening [m] (not given: 1 mm, see seed notes)
    tau_v: float = 0.0        # spool first-order lag [s] (not given: 0 = ideal valve, as the book)
    dp_lam: float = 1e5       # laminar transition of the orifice [Pa] (not given: 1 bar)
    Cl: float = 0.0           # internal leakage across the piston [m^3/(s Pa)] (not given: 0 = none)

    def __post_init__(self):
        check_parameters(self, positive=("Ps", "m", "beta", "A", "V0", "rho", "Cd", "w", "L", "xv_max", "dp_lam"),
                         nonnegative=("d", "k", "tau_v", "Pt", "Cl"))
        if self.Pt >= self.Ps:
            raise ConfigError("tank pressure Pt must be below supply pressure Ps")


#: Uncertainty box of Table 1: parameter -> (low, high).
UNCERTAINTY_BOX = {
    "Ps": (13.8e6, 18.6e6),
    "m": (11.0, 13.4),
    "d": (200.0, 300.0),
    "beta": (345e6, 1020e6),
    "k": (1e3, 60e3),
}


def uncertainty_grid(nominal: ValveCylinderParams | None = None) -> list[ValveCylinderParams]:
    """The 162-point grid (2 * 3**4) over the uncertainty box.

    The book shows 162 combinations without listing them. Reading used here: supply
    pressure at its two ends; mass, damping, bulk modulus and stiffness at low,
    nominal and high.
    """
    nominal = nominal or ValveCylinderParams()
    levels: dict[str, tuple[float, ...]] = {"Ps": UNCERTAINTY_BOX["Ps"]}
    for name in ("m", "d", "beta", "k"):
        low, high = UNCERTAINTY_BOX[name]
        levels[name] = (low, getattr(nominal, name), high)
    names = list(levels)
    return [nominal.with_overrides(**dict(zip(names, combo, strict=False)))
            for combo in itertools.product(*(levels[n] for n in names))]


def saturate_spool(xv_cmd: float, p: ValveCylinderParams) -> float:
    """Spool command clipped to the rated opening [m]."""
    return symmetric_clip(xv_cmd, p.xv_max)


@jitable
def symmetric_clip(value: float, limit: float) -> float:
    """``value`` clipped to ``[-limit, limit]``."""
    return smaller(larger(value, -limit), limit)


@jitable
def orifice_root(dp: float, dp_lam: float) -> float:
    """Signed square root of a pressure drop [sqrt(Pa)], linear (laminar) below ``dp_lam``.

    ``dp / (dp**2 + dp_lam**2) ** 0.25`` equals ``sign(dp) sqrt(|dp|)`` within 0.5 % for
    ``|dp| > 10 dp_lam``, has a finite slope at zero (no infinite stiffness when a
    chamber reaches supply pressure) and lets flow reverse when the drop does. The fourth
    root is taken as two square roots (a pow call costs twice as much compiled).
    """
    return dp / math.sqrt(math.sqrt(dp * dp + dp_lam * dp_lam))


@jitable
def state_rates(x: float, v: float, p1: float, p2: float, xv: float, xv_cmd: float,
                values: tuple[float, ...]) -> tuple[float, float, float, float, float]:
    """``(dx, dv, dp1, dp2, dxv)`` [SI per s] at the state with spool command ``xv_cmd`` [m];
    ``values`` is :attr:`ValveCylinderParams.kernel_values`."""
    Ps, m, d, beta, k, A, V0, rho, Cd, w, L, F0, Pt, xv_max, tau_v, dp_lam, Cl = values
    xv, dxv = lagged(symmetric_clip(xv_cmd, xv_max), xv, tau_v)
    gain = Cd * w * xv * math.sqrt(2.0 / rho)
    if xv >= 0.0:
        q1 = gain * orifice_root(Ps - p1, dp_lam)
        q2 = gain * orifice_root(p2 - Pt, dp_lam)
    else:
        q1 = gain * orifice_root(p1 - Pt, dp_lam)
        q2 = gain * orifice_root(Ps - p2, dp_lam)
    v1 = V0 + A * x
    v2 = V0 + A * (L - x)
    q_leak = Cl * (p1 - p2)
    dp1 = beta / v1 * (q1 - A * v - q_leak)
    dp2 = beta / v2 * (A * v - q2 + q_leak)
    if p1 <= 0.0 and dp1 < 0.0:  # cavitation: a chamber cannot be pulled below vapour pressure
        dp1 = 0.0
    if p2 <= 0.0 and dp2 < 0.0:
        dp2 = 0.0
    dv = (A * (p1 - p2) - d * v - k * x - F0) / m
    return v, dv, dp1, dp2, dxv


def derivatives(t: float, state: Sequence[float] | np.ndarray, u: Sequence[float],
                p: ValveCylinderParams) -> list[float]:
    """Right-hand side ``f(t, x, u, params)``; ``u[0]`` is the spool command [m].

    With ``tau_v == 0`` the spool state is ignored and the saturated command is used.
    """
    x, v, p1, p2, xv = state
    return list(state_rates(x, v, p1, p2, xv, u[0], p.kernel_values))


def equilibrium_state(p: ValveCylinderParams, x0: float = 0.0) -> list[float]:
    """Rest state at position ``x0`` [m]: spool closed, P1 + P2 = Ps, force balance."""
    load_pressure = (p.k * x0 + p.F0) / p.A
    return [x0, 0.0, (p.Ps + load_pressure) / 2.0, (p.Ps - load_pressure) / 2.0, 0.0]


def load_pressure(state: Sequence[float] | np.ndarray) -> float:
    """Load pressure P_L = P1 - P2 [Pa]."""
    return state[2] - state[3]


def linearised_matrices(p: ValveCylinderParams, x0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Linearisation of the load-flow form at xv = 0, v = 0, P_L = 0 and position ``x0``.

    Returns ``(A, B)`` for states ``[x, v, P_L]`` and input ``xv`` [m], as used by the
    book's controller design (flow gain ``Kq = Cd w sqrt(Ps / rho)``).
    """
    import numpy as np

    v1 = p.V0 + p.A * x0
    v2 = p.V0 + p.A * (p.L - x0)
    c = (p.A * p.L + 2.0 * p.V0) * p.beta / (v1 * v2)
    kq = p.Cd * p.w * math.sqrt(p.Ps / p.rho)
    a = np.array([[0.0, 1.0, 0.0],
                  [-p.k / p.m, -p.d / p.m, p.A / p.m],
                  [0.0, -c * p.A, -c * p.Cl]])
    b = np.array([[0.0], [0.0], [c * kq]])
    return a, b


@jitable
def spectral_radius(x: float, p1: float, p2: float, xv: float, xv_cmd: float, values: tuple[float, ...]) -> float:
    """:func:`spectral_bound` on floats; ``values`` is :attr:`ValveCylinderParams.kernel_values`."""
    Ps, m, d, beta, k, A, V0, rho, Cd, w, L, _F0, Pt, xv_max, tau_v, dp_lam, Cl = values
    v1 = larger(V0 + A * x, V0)
    v2 = larger(V0 + A * (L - x), V0)
    omega_h = math.sqrt((beta * A * A * (1.0 / v1 + 1.0 / v2) + k) / m)
    opening = larger(abs(xv), abs(symmetric_clip(xv_cmd, xv_max)))
    gain = Cd * w * opening * math.sqrt(2.0 / rho)
    lam = dp_lam * dp_lam
    # the steepest orifice slope (dp^2 + lam)^-1/4 is that of the smallest |dp|
    drop = smaller(smaller(abs(Ps - p1), abs(p2 - Pt)), smaller(abs(p1 - Pt), abs(Ps - p2)))
    slope = 1.0 / math.sqrt(math.sqrt(drop * drop + lam))
    orifice = beta / smaller(v1, v2) * gain * slope
    lag = 1.0 / tau_v if tau_v > 0.0 else 0.0
    leakage = beta * Cl * (1.0 / v1 + 1.0 / v2)
    return omega_h + d / m + orifice + lag + leakage


def spectral_bound(state: Sequence[float], xv_cmd: float, p: ValveCylinderParams) -> float:
    """Upper bound of the Jacobian's spectral radius near ``state`` [rad/s].

    Sum of the hydraulic natural frequency (oil stiffness of both chambers plus load
    stiffness over the mass), the viscous rate, the orifice pressure-decay rate of the
    most conductive chamber at the larger of spool position and command, and the valve
    lag rate. Used to pick the RK4 substep of each frame.
    """
    x, _, p1, p2, xv = state
    return spectral_radius(x, p1, p2, xv, xv_cmd, p.kernel_values)


def advance_held(x: float, v: float, p1: float, p2: float, xv: float, xv_cmd: float, values: tuple[float, ...],
                 dt: float) -> tuple[float, float, float, float, float, int, bool]:
    """One held-command interval of ``dt`` [s]: the RK4 substep count from the spectral
    bound, the substeps with end stops after each, the ideal spool set at the end.

    Returns ``(x, v, p1, p2, xv, substeps, touched)``; ``touched`` when an end stop was reached.
    """
    n = substeps_for(spectral_radius(x, p1, p2, xv, xv_cmd, values), dt)
    stroke, xv_max, tau_v = values[10], values[13], values[14]
    h = dt / n
    half = h / 2
    sixth = h / 6
    touched = False
    for _ in range(n):
        a = state_rates(x, v, p1, p2, xv, xv_cmd, values)
        b = state_rates(x + half * a[0], v + half * a[1], p1 + half * a[2], p2 + half * a[3], xv + half * a[4],
                  xv_cmd, values)
        c = state_rates(x + half * b[0], v + half * b[1], p1 + half * b[2], p2 + half * b[3], xv + half * b[4],
                  xv_cmd, values)
        e = state_rates(x + h * c[0], v + h * c[1], p1 + h * c[2], p2 + h * c[3], xv + h * c[4], xv_cmd, values)
        x = x + sixth * (a[0] + 2 * b[0] + 2 * c[0] + e[0])
        v = v + sixth * (a[1] + 2 * b[1] + 2 * c[1] + e[1])
        p1 = p1 + sixth * (a[2] + 2 * b[2] + 2 * c[2] + e[2])
        p2 = p2 + sixth * (a[3] + 2 * b[3] + 2 * c[3] + e[3])
        xv = xv + sixth * (a[4] + 2 * b[4] + 2 * c[4] + e[4])
        x, v, hit = stop_at_ends(x, v, 0.0, stroke)
        touched = touched or hit
    if tau_v == 0.0:
        xv = symmetric_clip(xv_cmd, xv_max)
    return x, v, p1, p2, xv, n, touched


#: :func:`advance_held`, compiled where numba is available (see :mod:`hydrahil.jit`).
ADVANCE_HELD = Kernel(advance_held, "(float64, float64, float64, float64, float64, float64, UniTuple(float64, 17), "
                                    "float64)")


class ValveCylinderPlant(Plant):
    """The chapter-1 drive as the emulator runs it.

    Parameters
    ----------
    params : ValveCylinderParams, optional
        Physical parameters; Table 1 by default.
    x0 : float
        Initial piston position [m], at rest.

    Attributes
    ----------
    guard : CommandGuard
        Counts of saturated and rejected (non-finite) commands.
    """

    name = "valve-cylinder"
    state_names = STATE_NAMES
    state_units = ("m", "m/s", "Pa", "Pa", "m")
    held_command_names = ("xv_cmd",)
    held_command_units = ("m",)

    def __init__(self, params: ValveCylinderParams | None = None, x0: float = 0.0):
        super().__init__()
        self.params = params or ValveCylinderParams()
        p = self.params
        if not 0.0 <= x0 <= p.L:
            raise ConfigError(f"initial position {x0} m is outside the stroke 0..{p.L} m")
        if abs(p.k * x0 + p.F0) > p.A * (p.Ps - p.Pt):
            raise ConfigError(f"the supply cannot hold the load at x0={x0} m: |k x0 + F0| = "
                              f"{abs(p.k * x0 + p.F0):.0f} N > A (Ps - Pt) = {p.A * (p.Ps - p.Pt):.0f} N")
        self.state = equilibrium_state(self.params, x0)
        self.guard = CommandGuard({"ValveCommand": (-100.0, 100.0)})
        self.xv_cmd = 0.0
        self.end_stop = False
        self.substeps_used = 0

    def apply_command(self, signals: dict[str, float]) -> None:
        """Hold ``ValveCommand`` [% of rated opening] as the spool command; out of range
        clipped, non-finite closes the spool."""
        self.xv_cmd = self.guard.admit("ValveCommand", signals["ValveCommand"]) / 100.0 * self.params.xv_max

    def fail_safe(self) -> None:
        """Close the spool."""
        self.xv_cmd = 0.0

    def sensors(self) -> dict[str, float]:
        """Sensor signals in DBC units: m, m/s, bar, bar, % of rated opening."""
        x, v, p1, p2, xv = self.state
        if self.params.tau_v == 0.0:
            xv = saturate_spool(self.xv_cmd, self.params)
        return {"PistonPosition": x, "PistonVelocity": v, "PressureA": p1 * 1e-5,
                "PressureB": p2 * 1e-5, "SpoolPosition": 100.0 * xv / self.params.xv_max}

    def _advance(self, dt: float) -> None:
        *state, self.substeps_used, self.end_stop = ADVANCE_HELD(*self.state, self.xv_cmd,
                                                                 self.params.kernel_values, dt)
        self.state = state
