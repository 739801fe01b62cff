"""Two-link arm with a rotary electro-hydraulic actuator at each joint (book chapter 2, second case).

States (SI): ``th1, w1, th2, w2`` joint angles [rad] and rates [rad/s], ``pl1, xv1,
pl2, xv2`` load pressures [Pa] and spool positions [m] of the two actuators. Inputs:
the two valve commands [% of rated opening].

    M(th) dw/dt + C(th, w) + G(th) + B w = tau,     tau_i = Dr_i pl_i
    dpl_i/dt = (4 be / Vt_i) (Cd w_i R(Ps - sgn(xv_i) pl_i) xv_i / sqrt(rho) - Dr_i w_i - Ctl pl_i)
    dxv_i/dt = (Ksv sat(u_i) - xv_i) / Tsv

with the point-mass two-link forms (``c2 = cos th2``)::

    M11 = (m1 + m2) l1^2 + m2 l2^2 + 2 m2 l1 l2 c2,   M12 = M21 = m2 l2^2 + m2 l1 l2 c2,   M22 = m2 l2^2
    C1 = -m2 l1 l2 sin(th2) (w2^2 + 2 w1 w2),       C2 = m2 l1 l2 sin(th2) w1^2
    G1 = (m1 + m2) g l1 cos(th1) + m2 g l2 cos(th1 + th2),   G2 = m2 g l2 cos(th1 + th2)

``Dr_i`` is the actuator displacement (the book's ``r_i`` term: torque per pressure),
``R`` the guarded orifice root of :mod:`hydrahil.plants.valve_cylinder`. A small
viscous joint friction ``B`` is added. The joints stop at +-``th_max``.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hydrahil.errors import ConfigError
from hydrahil.jit import Kernel, jitable, larger, smaller
from hydrahil.plants.base import Plant
from hydrahil.plants.command_guard import CommandGuard
from hydrahil.plants.eha import edge_drop, orifice_slope
from hydrahil.plants.integrators import substeps_for
from hydrahil.plants.parameters import Overridable, check_parameters
from hydrahil.plants.valve_cylinder import ValveCylinderParams, orifice_root, symmetric_clip

STATE_NAMES = ("th1", "w1", "th2", "w2", "pl1", "xv1", "pl2", "xv2")
COMMAND_SIGNALS = ("ValveCommand1", "ValveCommand2")

_TABLE1 = ValveCylinderParams()


@dataclass(frozen=True)
class Arm2Params(Overridable):
    """Physical parameters, SI units.

    The book gives none. Oil and supply are Table 1 of chapter 1; the arm is a
    0.5 m + 0.4 m point-mass arm of 10 kg and 6 kg; each joint a rotary vane actuator
    (4e-5 and 2e-5 m^3/rad: 680 and 340 N m at supply pressure, several times the
    102 N m of gravity at the shoulder) on a servo valve of 53 Hz (Tsv = 3 ms).
    """

    l1: float = 0.5               # upper link length [m]
    l2: float = 0.4               # forearm length [m]
    m1: float = 10.0              # point mass at the elbow [kg]
    m2: float = 6.0               # point mass at the tip (forearm and payload) [kg]
    g: float = 9.81               # gravity [m/s^2]
    B1: float = 5.0               # viscous friction of joint 1 [N m s/rad]
    B2: float = 5.0               # viscous friction of joint 2 [N m s/rad]
    Dr1: float = 4e-5             # displacement of actuator 1 [m^3/rad]
    Dr2: float = 2e-5             # displacement of actuator 2 [m^3/rad]
    Vt1: float = 1e-4             # total compressed volume of actuator 1 and lines [m^3]
    Vt2: float = 1e-4             # same for actuator 2 [m^3]
    Ps: float = _TABLE1.Ps        # supply pressure [Pa] (Table 1)
    be: float = _TABLE1.beta      # bulk modulus [Pa] (Table 1)
    rho: float = _TABLE1.rho      # oil density [kg/m^3] (Table 1)
    Cd: float = _TABLE1.Cd        # discharge coefficient [-] (Table 1)
    w: float = 1e-3               # orifice area gradient of both valves [m]
    Ctl: float = 1e-12            # total leakage coefficient per actuator [m^3/(s Pa)]
    Tsv: float = 3e-3             # valve time constant [s] (53 Hz)
    xv_max: float = 1e-3          # rated spool opening [m]
    th_max: float = 2.5           # joint travel, +-th_max [rad]
    dp_lam: float = _TABLE1.dp_lam  # laminar transition of the orifice root [Pa]

    def __post_init__(self):
        check_parameters(self, positive=("l1", "l2", "m1", "m2", "Dr1", "Dr2", "Vt1", "Vt2", "Ps",
                                         "be", "rho", "Cd", "w", "Tsv", "xv_max", "th_max", "dp_lam"),
                         nonnegative=("g", "B1", "B2", "Ctl"))

    @property
    def Ksv(self) -> float:
        """Valve gain: spool opening per percent of command [m/%]."""
        return self.xv_max / 100.0


@jitable
def inertia(th2: float, l1: float, l2: float, m1: float, m2: float) -> tuple[float, float, float]:
    """:func:`mass_matrix` from the link lengths [m] and point masses [kg]."""
    c2 = math.cos(th2)
    m22 = m2 * l2 * l2
    m12 = m22 + m2 * l1 * l2 * c2
    m11 = (m1 + m2) * l1 * l1 + m22 + 2.0 * m2 * l1 * l2 * c2
    return m11, m12, m22


def mass_matrix(th2: float, p: Arm2Params) -> tuple[float, float, float]:
    """``(M11, M12, M22)`` of the two-link arm [kg m^2]."""
    return inertia(th2, p.l1, p.l2, p.m1, p.m2)


@jitable
def joint_bias(th1: float, w1: float, th2: float, w2: float, values: tuple[float, ...]) -> tuple[float, float]:
    """:func:`bias_torques` of :attr:`Arm2Params.kernel_values` [N m]."""
    l1, l2, m1, m2, g, B1, B2, _Dr1, _Dr2, _Vt1, _Vt2, _Ps, _be, _rho, _Cd, _w, _Ctl, _Tsv, _xv_max, _th_max, _dp_lam = values
    h = m2 * l1 * l2 * math.sin(th2)
    c12 = math.cos(th1 + th2)
    g1 = (m1 + m2) * g * l1 * math.cos(th1) + m2 * g * l2 * c12
    g2 = m2 * g * l2 * c12
    return -h * (w2 * w2 + 2.0 * w1 * w2) + g1 + B1 * w1, h * w1 * w1 + g2 + B2 * w2


def bias_torques(th1: float, w1: float, th2: float, w2: float, p: Arm2Params) -> tuple[float, float]:
    """``C + G + B w`` per joint [N m]: Coriolis/centrifugal, gravity and viscous friction."""
    return joint_bias(th1, w1, th2, w2, p.kernel_values)


@jitable
def accelerations(th1: float, w1: float, th2: float, w2: float, pl1: float, pl2: float,
                  values: tuple[float, ...]) -> tuple[float, float]:
    """:func:`joint_accelerations` on floats [rad/s^2]."""
    l1, l2, m1, m2, _g, _B1, _B2, Dr1, Dr2, _Vt1, _Vt2, _Ps, _be, _rho, _Cd, _w, _Ctl, _Tsv, _xv_max, _th_max, _dp_lam = values
    m11, m12, m22 = inertia(th2, l1, l2, m1, m2)
    b1, b2 = joint_bias(th1, w1, th2, w2, values)
    r1, r2 = Dr1 * pl1 - b1, Dr2 * pl2 - b2
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


def joint_accelerations(state: Sequence[float], p: Arm2Params) -> tuple[float, float]:
    """``M^-1 (tau - C - G - B w)`` [rad/s^2]."""
    th1, w1, th2, w2, pl1, _, pl2, _ = state
    return accelerations(th1, w1, th2, w2, pl1, pl2, p.kernel_values)


@jitable
def load_flow(pl: float, xv: float, values: tuple[float, ...]) -> float:
    """:func:`valve_flow` of :attr:`Arm2Params.kernel_values` [m^3/s]."""
    _l1, _l2, _m1, _m2, _g, _B1, _B2, _Dr1, _Dr2, _Vt1, _Vt2, Ps, _be, rho, Cd, w, _Ctl, _Tsv, _xv_max, _th_max, dp_lam = values
    return Cd * w * xv * orifice_root(edge_drop(pl, xv, Ps), dp_lam) / math.sqrt(rho)


def valve_flow(pl: float, xv: float, p: Arm2Params) -> float:
    """Load flow of one servo valve at load pressure ``pl`` and spool ``xv`` [m^3/s]."""
    return load_flow(pl, xv, p.kernel_values)


@jitable
def state_rates(th1: float, w1: float, th2: float, w2: float, pl1: float, xv1: float, pl2: float, xv2: float,
                u1: float, u2: float, values: tuple[float, ...]) -> tuple[float, ...]:
    """Rates of the eight states [SI per s] with the valve commands ``u1``, ``u2`` [%]."""
    _l1, _l2, _m1, _m2, _g, _B1, _B2, Dr1, Dr2, Vt1, Vt2, _Ps, be, _rho, _Cd, _w, Ctl, Tsv, xv_max, _th_max, _dp_lam = values
    a1, a2 = accelerations(th1, w1, th2, w2, pl1, pl2, values)
    dpl1 = 4.0 * be / Vt1 * (load_flow(pl1, xv1, values) - Dr1 * w1 - Ctl * pl1)
    dpl2 = 4.0 * be / Vt2 * (load_flow(pl2, xv2, values) - Dr2 * w2 - Ctl * pl2)
    u1 = symmetric_clip(u1, 100.0)
    u2 = symmetric_clip(u2, 100.0)
    Ksv = xv_max / 100.0
    return w1, a1, w2, a2, dpl1, (Ksv * u1 - xv1) / Tsv, dpl2, (Ksv * u2 - xv2) / Tsv


def derivatives(t: float, state: Sequence[float], u: Sequence[float], p: Arm2Params) -> list[float]:
    """Right-hand side ``f(t, x, u, params)``; ``u`` are the two valve commands [%]."""
    return list(state_rates(*state, u[0], u[1], p.kernel_values))


def rest_state(p: Arm2Params, th1: float = 0.0, th2: float = 0.0) -> list[float]:
    """At rest at ``(th1, th2)`` [rad], spools closed, load pressures holding gravity."""
    b1, b2 = bias_torques(th1, 0.0, th2, 0.0, p)
    return [th1, 0.0, th2, 0.0, b1 / p.Dr1, 0.0, b2 / p.Dr2, 0.0]


@jitable
def valve_rate(pl: float, xv: float, ui: float, vt: float, values: tuple[float, ...]) -> float:
    """Orifice decay plus leakage rate of one actuator of volume ``vt`` [m^3] at command ``ui`` [%] [1/s]."""
    _l1, _l2, _m1, _m2, _g, _B1, _B2, _Dr1, _Dr2, _Vt1, _Vt2, Ps, be, rho, Cd, w, Ctl, _Tsv, xv_max, _th_max, dp_lam = values
    opening = larger(abs(xv), xv_max / 100.0 * smaller(abs(ui), 100.0))
    slope = orifice_slope(smaller(abs(Ps - pl), abs(Ps + pl)), dp_lam)
    return 4.0 * be / vt * (Cd * w * opening * slope / math.sqrt(rho) + Ctl)


@jitable
def spectral_radius(w1: float, th2: float, w2: float, pl1: float, xv1: float, pl2: float, xv2: float,
                    u1: float, u2: float, values: tuple[float, ...]) -> float:
    """:func:`spectral_bound` on floats."""
    l1, l2, m1, m2, _g, B1, B2, Dr1, Dr2, Vt1, Vt2, _Ps, be, _rho, _Cd, _w, _Ctl, Tsv, _xv_max, _th_max, _dp_lam = values
    m11, m12, m22 = inertia(th2, l1, l2, m1, m2)
    trace, det = m11 + m22, m11 * m22 - m12 * m12
    inv_max = (trace + math.sqrt(larger(trace * trace - 4.0 * det, 0.0))) / (2.0 * det)
    stiffness = 4.0 * be * larger(Dr1 * Dr1 / Vt1, Dr2 * Dr2 / Vt2)
    omega = math.sqrt(stiffness * inv_max)
    coupling = 4.0 * m2 * l1 * l2 * (abs(w1) + abs(w2)) * inv_max
    friction = larger(B1, B2) * inv_max
    orifice = larger(0.0, valve_rate(pl1, xv1, u1, Vt1, values))
    orifice = larger(orifice, valve_rate(pl2, xv2, u2, Vt2, values))
    return omega + coupling + friction + orifice + 1.0 / Tsv


def spectral_bound(state: Sequence[float], u: Sequence[float], p: Arm2Params) -> float:
    """Upper bound of the Jacobian's spectral radius near ``state`` [rad/s].

    Oil-column frequency of the stiffer joint against the largest eigenvalue of
    ``M^-1``, the viscous and velocity-coupling rates over the same, the orifice
    decay rate at the larger of spool and command, leakage, and the valve rate.
    """
    _, w1, th2, w2, pl1, xv1, pl2, xv2 = state
    return spectral_radius(w1, th2, w2, pl1, xv1, pl2, xv2, u[0], u[1], p.kernel_values)


@jitable
def stop_joint(th: float, w: float, th_max: float) -> tuple[float, float, bool]:
    """``(th, w, touched)``: a joint angle stopped at +-``th_max`` [rad], its rate zeroed there."""
    if abs(th) > th_max:
        return math.copysign(th_max, th), 0.0, True
    return th, w, False


def hold_in_travel(state: list[float], th_max: float) -> bool:
    """Stop a joint at +-``th_max``; True when one touched."""
    state[0], state[1], first = stop_joint(state[0], state[1], th_max)
    state[2], state[3], second = stop_joint(state[2], state[3], th_max)
    return first or second


def advance_held(th1: float, w1: float, th2: float, w2: float, pl1: float, xv1: float, pl2: float, xv2: float,
                 u1: float, u2: float, values: tuple[float, ...], dt: float
                 ) -> tuple[float, float, float, float, float, float, float, float, int, bool]:
    """One held-command interval of ``dt`` [s]: RK4 substeps from the spectral bound, joint
    stops after each. Returns the eight states, the substep count and whether a joint touched."""
    n = substeps_for(spectral_radius(w1, th2, w2, pl1, xv1, pl2, xv2, u1, u2, values), dt)
    th_max = values[19]
    h = dt / n
    half = h / 2
    sixth = h / 6
    touched = False
    for _ in range(n):
        a = state_rates(th1, w1, th2, w2, pl1, xv1, pl2, xv2, u1, u2, values)
        b = state_rates(th1 + half * a[0], w1 + half * a[1], th2 + half * a[2], w2 + half * a[3],
                        pl1 + half * a[4], xv1 + half * a[5], pl2 + half * a[6], xv2 + half * a[7], u1, u2, values)
        c = state_rates(th1 + half * b[0], w1 + half * b[1], th2 + half * b[2], w2 + half * b[3],
                        pl1 + half * b[4], xv1 + half * b[5], pl2 + half * b[6], xv2 + half * b[7], u1, u2, values)
        e = state_rates(th1 + h * c[0], w1 + h * c[1], th2 + h * c[2], w2 + h * c[3],
                        pl1 + h * c[4], xv1 + h * c[5], pl2 + h * c[6], xv2 + h * c[7], u1, u2, values)
        th1 = th1 + sixth * (a[0] + 2 * b[0] + 2 * c[0] + e[0])
        w1 = w1 + sixth * (a[1] + 2 * b[1] + 2 * c[1] + e[1])
        th2 = th2 + sixth * (a[2] + 2 * b[2] + 2 * c[2] + e[2])
        w2 = w2 + sixth * (a[3] + 2 * b[3] + 2 * c[3] + e[3])
        pl1 = pl1 + sixth * (a[4] + 2 * b[4] + 2 * c[4] + e[4])
        xv1 = xv1 + sixth * (a[5] + 2 * b[5] + 2 * c[5] + e[5])
        pl2 = pl2 + sixth * (a[6] + 2 * b[6] + 2 * c[6] + e[6])
        xv2 = xv2 + sixth * (a[7] + 2 * b[7] + 2 * c[7] + e[7])
        th1, w1, first = stop_joint(th1, w1, th_max)
        th2, w2, second = stop_joint(th2, w2, th_max)
        touched = touched or first or second
    return th1, w1, th2, w2, pl1, xv1, pl2, xv2, n, touched


#: :func:`advance_held`, compiled where numba is available (see :mod:`hydrahil.jit`).
ADVANCE_HELD = Kernel(advance_held, "(" + ", ".join(["float64"] * 10) + ", UniTuple(float64, 21), float64)")


class Arm2Plant(Plant):
    """The two-joint electro-hydraulic arm as the emulator runs it.

    Parameters
    ----------
    params : Arm2Params, optional
    x0 : float or pair of float
        Initial joint angles [rad] (one number: both joints), at rest.

    Attributes
    ----------
    u : list of float
        The two valve commands held now [%].
    guard : CommandGuard
        Counts of saturated and rejected (non-finite) commands.
    """

    name = "arm2"
    state_names = STATE_NAMES
    state_units = ("rad", "rad/s", "rad", "rad/s", "Pa", "m", "Pa", "m")
    held_command_names = ("xv_cmd1", "xv_cmd2")
    held_command_units = ("m", "m")

    def __init__(self, params: Arm2Params | None = None, x0: float | Sequence[float] = 0.0) -> None:
        super().__init__()
        self.params = params or Arm2Params()
        p = self.params
        th1, th2 = np.broadcast_to(np.asarray(x0, dtype=float), (2,))
        if max(abs(th1), abs(th2)) > p.th_max:
            raise ConfigError(f"initial angles {th1}, {th2} rad are outside the travel +-{p.th_max} rad")
        self.state = rest_state(p, float(th1), float(th2))
        if abs(self.state[4]) >= p.Ps or abs(self.state[6]) >= p.Ps:
            raise ConfigError("the supply cannot hold the arm against gravity at the initial angles")
        self.guard = CommandGuard({name: (-100.0, 100.0) for name in COMMAND_SIGNALS})
        self.u = [0.0, 0.0]
        self.end_stop = False
        self.substeps_used = 0

    @property
    def held_commands(self) -> tuple[float, ...]:
        """Spool commands held now [m]."""
        return tuple(self.params.Ksv * u for u in self.u)

    def apply_command(self, signals: dict[str, float]) -> None:
        """Hold ``ValveCommand1``, ``ValveCommand2`` [%]; out of range clipped, non-finite closes."""
        self.u = [self.guard.admit(name, signals[name]) for name in COMMAND_SIGNALS]

    def fail_safe(self) -> None:
        """Close both spools: the actuators lock the joints (up to leakage)."""
        self.u = [0.0, 0.0]

    def sensors(self) -> dict[str, float]:
        """Sensor signals in DBC units: rad, rad/s, bar, % of rated opening, per joint."""
        th1, w1, th2, w2, pl1, xv1, pl2, xv2 = self.state
        scale = 100.0 / self.params.xv_max
        return {"Joint1Angle": th1, "Joint1Velocity": w1, "Joint1LoadPressure": pl1 * 1e-5,
                "Joint1SpoolPosition": xv1 * scale, "Joint2Angle": th2, "Joint2Velocity": w2,
                "Joint2LoadPressure": pl2 * 1e-5, "Joint2SpoolPosition": xv2 * scale}

    def _advance(self, dt: float) -> None:
        *self.state, self.substeps_used, self.end_stop = ADVANCE_HELD(*self.state, *self.u,
                                                                      self.params.kernel_values, dt)
