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
from dataclasses import dataclass

import numpy as np

from hydrahil.errors import ConfigError
from hydrahil.plants.base import Plant
from hydrahil.plants.command_guard import CommandGuard
from hydrahil.plants.eha import orifice_slope
from hydrahil.plants.held_input import integrate_held
from hydrahil.plants.integrators import substeps_for
from hydrahil.plants.parameters import Overridable, check_parameters
from hydrahil.plants.valve_cylinder import ValveCylinderParams, orifice_root

STATE_NAMES = ("th1", "w1", "th2", "w2", "pl1", "xv1", "pl2", "xv2")
INPUT_NAMES = ("u1", "u2")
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


def mass_matrix(th2: float, p: Arm2Params) -> tuple[float, float, float]:
    """``(M11, M12, M22)`` of the two-link arm [kg m^2]."""
    c2 = math.cos(th2)
    m22 = p.m2 * p.l2 * p.l2
    m12 = m22 + p.m2 * p.l1 * p.l2 * c2
    m11 = (p.m1 + p.m2) * p.l1 * p.l1 + m22 + 2.0 * p.m2 * p.l1 * p.l2 * c2
    return m11, m12, m22


def bias_torques(th1: float, w1: float, th2: float, w2: float, p: Arm2Params) -> tuple[float, float]:
    """``C + G + B w`` per joint [N m]: Coriolis/centrifugal, gravity and viscous friction."""
    h = p.m2 * p.l1 * p.l2 * math.sin(th2)
    c12 = math.cos(th1 + th2)
    g1 = (p.m1 + p.m2) * p.g * p.l1 * math.cos(th1) + p.m2 * p.g * p.l2 * c12
    g2 = p.m2 * p.g * p.l2 * c12
    return -h * (w2 * w2 + 2.0 * w1 * w2) + g1 + p.B1 * w1, h * w1 * w1 + g2 + p.B2 * w2


def joint_accelerations(state, p: Arm2Params) -> tuple[float, float]:
    """``M^-1 (tau - C - G - B w)`` [rad/s^2]."""
    th1, w1, th2, w2, pl1, _, pl2, _ = state
    m11, m12, m22 = mass_matrix(th2, p)
    b1, b2 = bias_torques(th1, w1, th2, w2, p)
    r1, r2 = p.Dr1 * pl1 - b1, p.Dr2 * pl2 - b2
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


def valve_flow(pl: float, xv: float, p: Arm2Params) -> float:
    """Load flow of one servo valve at load pressure ``pl`` and spool ``xv`` [m^3/s]."""
    drop = p.Ps - pl if xv >= 0.0 else p.Ps + pl
    return p.Cd * p.w * xv * orifice_root(drop, p.dp_lam) / math.sqrt(p.rho)


def derivatives(t: float, state, u, p: Arm2Params) -> list[float]:
    """Right-hand side ``f(t, x, u, params)``; ``u`` are the two valve commands [%]."""
    _, w1, _, w2, pl1, xv1, pl2, xv2 = state
    a1, a2 = joint_accelerations(state, p)
    dpl1 = 4.0 * p.be / p.Vt1 * (valve_flow(pl1, xv1, p) - p.Dr1 * w1 - p.Ctl * pl1)
    dpl2 = 4.0 * p.be / p.Vt2 * (valve_flow(pl2, xv2, p) - p.Dr2 * w2 - p.Ctl * pl2)
    u1 = min(max(u[0], -100.0), 100.0)
    u2 = min(max(u[1], -100.0), 100.0)
    return [w1, a1, w2, a2, dpl1, (p.Ksv * u1 - xv1) / p.Tsv, dpl2, (p.Ksv * u2 - xv2) / p.Tsv]


def rest_state(p: Arm2Params, th1: float = 0.0, th2: float = 0.0) -> list[float]:
    """At rest at ``(th1, th2)`` [rad], spools closed, load pressures holding gravity."""
    b1, b2 = bias_torques(th1, 0.0, th2, 0.0, p)
    return [th1, 0.0, th2, 0.0, b1 / p.Dr1, 0.0, b2 / p.Dr2, 0.0]


def spectral_bound(state, u, p: Arm2Params) -> float:
    """Upper bound of the Jacobian's spectral radius near ``state`` [rad/s].

    Oil-column frequency of the stiffer joint against the largest eigenvalue of
    ``M^-1``, the viscous and velocity-coupling rates over the same, the orifice
    decay rate at the larger of spool and command, leakage, and the valve rate.
    """
    _, w1, th2, w2, pl1, xv1, pl2, xv2 = state
    m11, m12, m22 = mass_matrix(th2, p)
    trace, det = m11 + m22, m11 * m22 - m12 * m12
    inv_max = (trace + math.sqrt(max(trace * trace - 4.0 * det, 0.0))) / (2.0 * det)
    stiffness = 4.0 * p.be * max(p.Dr1 * p.Dr1 / p.Vt1, p.Dr2 * p.Dr2 / p.Vt2)
    omega = math.sqrt(stiffness * inv_max)
    coupling = 4.0 * p.m2 * p.l1 * p.l2 * (abs(w1) + abs(w2)) * inv_max
    friction = max(p.B1, p.B2) * inv_max
    orifice = 0.0
    for pl, xv, ui, vt in ((pl1, xv1, u[0], p.Vt1), (pl2, xv2, u[1], p.Vt2)):
        opening = max(abs(xv), p.Ksv * min(abs(ui), 100.0))
        slope = orifice_slope(min(abs(p.Ps - pl), abs(p.Ps + pl)), p.dp_lam)
        orifice = max(orifice, 4.0 * p.be / vt * (p.Cd * p.w * opening * slope / math.sqrt(p.rho) + p.Ctl))
    return omega + coupling + friction + orifice + 1.0 / p.Tsv


def hold_in_travel(state: list[float], th_max: float) -> bool:
    """Stop a joint at +-``th_max``; True when one touched."""
    touched = False
    for angle, rate in ((0, 1), (2, 3)):
        if abs(state[angle]) > th_max:
            state[angle] = math.copysign(th_max, state[angle])
            state[rate] = 0.0
            touched = True
    return touched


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

    def __init__(self, params: Arm2Params | None = None, x0=0.0):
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
        p = self.params
        u = tuple(self.u)
        n = substeps_for(spectral_bound(self.state, u, p), dt)
        self.state, self.end_stop = integrate_held(derivatives, self.state, u, p, dt, n, self.t,
                                                   lambda s: hold_in_travel(s, p.th_max))
        self.substeps_used = n
