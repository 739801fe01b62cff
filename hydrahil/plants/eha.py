"""Electro-hydraulic actuator with servo-valve dynamics (book chapter 2), load-flow form.

States (SI): ``x`` piston position [m], ``v`` velocity [m/s], ``p_l`` load pressure
P1 - P2 [Pa], ``xv`` spool position [m]. Input: ``u`` valve voltage [V].

    dx/dt   = v
    dv/dt   = (-k x - b v + Ap p_l - FL) / m
    dp_l/dt = -(4 be Ap / Vt) v - (4 be Ctl / Vt) p_l + (4 be Cd w / (Vt sqrt(rho))) R(Ps - sgn(xv) p_l) xv
    dxv/dt  = (-xv + Ksv sat(u)) / Tsv

``R`` is the signed square root of :func:`~hydrahil.plants.valve_cylinder.orifice_root`
(``sqrt`` above a laminar transition of ``dp_lam``, linear through zero below it): it
guards the root when |p_l| reaches Ps and lets the flow reverse with the drop.
The piston stops at the ends of the stroke [0, L].
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields

from hydrahil.errors import ConfigError
from hydrahil.jit import Kernel, jitable, larger, smaller
from hydrahil.plants.end_stops import stop_at_ends
from hydrahil.plants.integrators import substeps_for
from hydrahil.plants.parameters import Overridable, check_parameters
from hydrahil.plants.valve_cylinder import ValveCylinderParams, orifice_root, symmetric_clip
from hydrahil.plants.voltage_input import VoltageDrivenPlant

STATE_NAMES = ("x", "v", "p_l", "xv")

_TABLE1 = ValveCylinderParams()


@dataclass(frozen=True)
class EHAParams(Overridable):
    """Physical parameters, SI units.

    The book gives no numbers for this model. Where a symbol is one of Table 1
    (chapter 1) its value is taken from there; the others are marked with their source.
    """

    Ps: float = _TABLE1.Ps        # supply pressure [Pa] (Table 1)
    m: float = _TABLE1.m          # load mass [kg] (Table 1)
    b: float = _TABLE1.d          # viscous damping [N s/m] (Table 1 d)
    k: float = _TABLE1.k          # load stiffness [N/m] (Table 1)
    Ap: float = _TABLE1.A         # piston area [m^2] (Table 1 A)
    be: float = _TABLE1.beta      # effective bulk modulus [Pa] (Table 1 beta)
    Cd: float = _TABLE1.Cd        # discharge coefficient [-] (Table 1)
    w: float = _TABLE1.w          # orifice area gradient [m] (Table 1)
    rho: float = _TABLE1.rho      # oil density [kg/m^3] (Table 1)
    L: float = _TABLE1.L          # stroke [m] (Table 1)
    # total compressed volume [m^3]: both lines plus the swept volume, 2 V0 + A L of
    # Table 1 (4.94e-4 m^3), which makes 4 be / Vt the chapter-1 oil stiffness at mid-stroke
    Vt: float = 2.0 * _TABLE1.V0 + _TABLE1.A * _TABLE1.L
    # total leakage coefficient [m^3/(s Pa)] (not given: 1e-12, 0.6 l/min at 100 bar,
    # the order of a servo cylinder with clearance seals and its valve)
    Ctl: float = 1e-12
    # valve time constant [s] (not given: 2.5 ms, a servo valve of 64 Hz bandwidth)
    Tsv: float = 2.5e-3
    # valve gain [m/V] (not given: 1e-4 m/V, the 1 mm rated opening of chapter 1 at 10 V)
    Ksv: float = 1e-4
    u_max: float = 10.0           # valve input range +-u_max [V] (not given: the usual +-10 V)
    FL: float = 0.0               # constant external load force [N] (book: FL; 0 by default)
    dp_lam: float = _TABLE1.dp_lam  # laminar transition of the orifice root [Pa] (as chapter 1)

    def __post_init__(self):
        nonnegative = ("k", "b", "Ctl")
        check_parameters(self, positive=[f.name for f in fields(self)
                                         if f.name not in (*nonnegative, "FL")],
                         nonnegative=nonnegative)

    @property
    def rated_opening(self) -> float:
        """Spool opening at full input voltage [m]."""
        return rated_opening_of(self.kernel_values)

    @property
    def pressure_gain(self) -> float:
        """``4 be Cd w / (Vt sqrt(rho))``: load-pressure rate per spool metre and sqrt(Pa) [1/(s m sqrt(Pa))]."""
        return pressure_gain_of(self.kernel_values)


@jitable
def pressure_gain_of(values: tuple[float, ...]) -> float:
    """:attr:`EHAParams.pressure_gain` of :attr:`EHAParams.kernel_values` [1/(s m sqrt(Pa))]."""
    _Ps, _m, _b, _k, _Ap, be, Cd, w, rho, _L, Vt, _Ctl, _Tsv, _Ksv, _u_max, _FL, _dp_lam = values
    return 4.0 * be * Cd * w / (Vt * math.sqrt(rho))


@jitable
def rated_opening_of(values: tuple[float, ...]) -> float:
    """:attr:`EHAParams.rated_opening` of :attr:`EHAParams.kernel_values` [m]."""
    return values[13] * values[14]  # Ksv u_max


def metering_drop(p_l: float, xv: float, p: EHAParams) -> float:
    """Pressure drop across the open metering edges, ``Ps - sgn(xv) p_l`` [Pa]."""
    return edge_drop(p_l, xv, p.Ps)


@jitable
def edge_drop(p_l: float, xv: float, Ps: float) -> float:
    """:func:`metering_drop` at supply pressure ``Ps`` [Pa]."""
    return Ps - p_l if xv >= 0.0 else Ps + p_l


@jitable
def orifice_slope(dp: float, dp_lam: float) -> float:
    """Derivative of :func:`~hydrahil.plants.valve_cylinder.orifice_root` with respect to ``dp`` [1/sqrt(Pa)]."""
    squares = dp * dp + dp_lam * dp_lam
    return (dp * dp / 2.0 + dp_lam * dp_lam) / (squares * math.sqrt(math.sqrt(squares)))  # ^1.25, no pow call


@jitable
def state_rates(x: float, v: float, p_l: float, xv: float, u: float,
                values: tuple[float, ...]) -> tuple[float, float, float, float]:
    """``(dx, dv, dp_l, dxv)`` [SI per s] at the state with valve voltage ``u`` [V];
    ``values`` is :attr:`EHAParams.kernel_values`."""
    Ps, m, b, k, Ap, be, Cd, w, rho, _L, Vt, Ctl, Tsv, Ksv, u_max, FL, dp_lam = values
    stiffness = 4.0 * be / Vt
    flow = 4.0 * be * Cd * w / (Vt * math.sqrt(rho)) * orifice_root(edge_drop(p_l, xv, Ps), dp_lam) * xv
    return (v,
            (-k * x - b * v + Ap * p_l - FL) / m,
            -stiffness * (Ap * v + Ctl * p_l) + flow,
            (Ksv * symmetric_clip(u, u_max) - xv) / Tsv)


def derivatives(t: float, state: Sequence[float], u: Sequence[float], p: EHAParams) -> list[float]:
    """Right-hand side ``f(t, x, u, params)``; ``u[0]`` is the valve voltage [V]."""
    x, v, p_l, xv = state
    return list(state_rates(x, v, p_l, xv, u[0], p.kernel_values))


def equilibrium_state(p: EHAParams, x0: float = 0.0) -> list[float]:
    """Piston at rest at ``x0`` [m], spool closed, ``Ap p_l = k x0 + FL``.

    A true equilibrium only without load pressure or without leakage: with ``Ctl > 0``
    the load pressure leaks across the piston and a centred valve lets the load creep.
    """
    return [x0, 0.0, (p.k * x0 + p.FL) / p.Ap, 0.0]


@jitable
def natural_frequency(values: tuple[float, ...]) -> float:
    """:func:`hydraulic_frequency` of :attr:`EHAParams.kernel_values` [rad/s]."""
    _Ps, m, _b, k, Ap, be, _Cd, _w, _rho, _L, Vt, _Ctl, _Tsv, _Ksv, _u_max, _FL, _dp_lam = values
    return math.sqrt((4.0 * be * Ap * Ap / Vt + k) / m)


def hydraulic_frequency(p: EHAParams) -> float:
    """Undamped natural frequency of oil column and spring against the mass [rad/s]."""
    return natural_frequency(p.kernel_values)


@jitable
def spectral_radius(p_l: float, xv: float, u: float, values: tuple[float, ...]) -> float:
    """:func:`spectral_bound` on floats; ``values`` is :attr:`EHAParams.kernel_values`."""
    Ps, m, b, _k, _Ap, be, Cd, w, rho, _L, Vt, Ctl, Tsv, Ksv, u_max, _FL, dp_lam = values
    opening = larger(abs(xv), abs(Ksv * symmetric_clip(u, u_max)))
    slope = orifice_slope(smaller(abs(Ps - p_l), abs(Ps + p_l)), dp_lam)
    leakage = 4.0 * be * Ctl / Vt
    return (natural_frequency(values) + b / m + leakage
            + 4.0 * be * Cd * w / (Vt * math.sqrt(rho)) * opening * slope + 1.0 / Tsv)


def spectral_bound(state: Sequence[float], u: float, p: EHAParams) -> float:
    """Upper bound of the Jacobian's spectral radius near ``state`` [rad/s].

    Hydraulic natural frequency, viscous and leakage rates, the pressure-decay rate of
    the orifice at the larger of spool position and command, and the valve rate.
    """
    _, _, p_l, xv = state
    return spectral_radius(p_l, xv, u, p.kernel_values)


def state_from_signals(signals: dict[str, float], p: EHAParams) -> list[float]:
    """State ``[x, v, p_l, xv]`` [SI] from the sensor signals [DBC units]."""
    return list(state_of_readings(signals["PistonPosition"], signals["PistonVelocity"], signals["LoadPressure"],
                                  signals["SpoolPosition"], p.kernel_values))


@jitable
def state_of_readings(position: float, velocity: float, load_pressure: float, spool: float,
                      values: tuple[float, ...]) -> tuple[float, float, float, float]:
    """State ``(x, v, p_l, xv)`` [SI] from the readings [m, m/s, bar, % of the rated opening]
    (:func:`state_from_signals`; also the compiled loop's)."""
    return position, velocity, load_pressure * 1e5, spool / 100.0 * rated_opening_of(values)


@jitable
def readings(x: float, v: float, p_l: float, xv: float,
             values: tuple[float, ...]) -> tuple[float, float, float, float]:
    """The sensor readings [m, m/s, bar, % of the rated opening] of the state [SI]
    (:meth:`EHAPlant.sensors`; also the compiled loop's)."""
    return x, v, p_l * 1e-5, 100.0 * xv / rated_opening_of(values)


def advance_held(x: float, v: float, p_l: float, xv: float, u: float, values: tuple[float, ...],
                 dt: float) -> tuple[float, float, float, float, int, bool]:
    """One held-voltage interval of ``dt`` [s]: RK4 substeps from the spectral bound, end
    stops after each. Returns ``(x, v, p_l, xv, substeps, touched)``."""
    n = substeps_for(spectral_radius(p_l, xv, u, values), dt)
    stroke = values[9]
    h = dt / n
    half = h / 2
    sixth = h / 6
    touched = False
    for _ in range(n):
        a = state_rates(x, v, p_l, xv, u, values)
        b = state_rates(x + half * a[0], v + half * a[1], p_l + half * a[2], xv + half * a[3], u, values)
        c = state_rates(x + half * b[0], v + half * b[1], p_l + half * b[2], xv + half * b[3], u, values)
        e = state_rates(x + h * c[0], v + h * c[1], p_l + h * c[2], xv + h * c[3], u, values)
        x = x + sixth * (a[0] + 2 * b[0] + 2 * c[0] + e[0])
        v = v + sixth * (a[1] + 2 * b[1] + 2 * c[1] + e[1])
        p_l = p_l + sixth * (a[2] + 2 * b[2] + 2 * c[2] + e[2])
        xv = xv + sixth * (a[3] + 2 * b[3] + 2 * c[3] + e[3])
        x, v, hit = stop_at_ends(x, v, 0.0, stroke)
        touched = touched or hit
    return x, v, p_l, xv, n, touched


#: :func:`advance_held`, compiled where numba is available (see :mod:`hydrahil.jit`).
ADVANCE_HELD = Kernel(advance_held, "(float64, float64, float64, float64, float64, UniTuple(float64, 17), float64)")


def advance_state(state: Sequence[float], u: float, p: EHAParams, dt: float,
                  t: float = 0.0) -> tuple[list[float], int, bool]:
    """Integrate ``dt`` [s] with the voltage ``u`` [V] held: RK4 substeps, end stops.

    Returns ``(state, substeps, touched)``; ``touched`` when an end stop was reached.
    """
    *advanced, n, touched = ADVANCE_HELD(*state, u, p.kernel_values, dt)
    return advanced, n, touched


class EHAPlant(VoltageDrivenPlant):
    """The chapter-2 drive as the emulator runs it.

    Parameters
    ----------
    params : EHAParams, optional
        Physical parameters (see :class:`EHAParams` for their sources).
    x0 : float
        Initial position [m], at rest.
    """

    name = "eha"
    state_names = STATE_NAMES
    state_units = ("m", "m/s", "Pa", "m")
    held_command_names = ("u",)
    held_command_units = ("V",)

    def __init__(self, params: EHAParams | None = None, x0: float = 0.0):
        super().__init__(params or EHAParams())
        p = self.params
        if not 0.0 <= x0 <= p.L:
            raise ConfigError(f"initial position {x0} m is outside the stroke 0..{p.L} m")
        if abs(p.k * x0 + p.FL) >= p.Ap * p.Ps:
            raise ConfigError(f"the supply cannot hold the load at x0={x0} m")
        self.state = equilibrium_state(p, x0)
        self.end_stop = False

    def sensors(self) -> dict[str, float]:
        """Sensor signals in DBC units: m, m/s, bar, % of the rated opening."""
        position, velocity, load_pressure, spool = readings(*self.state, self.params.kernel_values)
        return {"PistonPosition": position, "PistonVelocity": velocity, "LoadPressure": load_pressure,
                "SpoolPosition": spool}

    def _advance(self, dt: float) -> None:
        self.state, self.substeps_used, self.end_stop = advance_state(
            self.state, self.voltage, self.params, dt, self.t)
