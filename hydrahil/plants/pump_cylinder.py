"""Pump-controlled single-rod cylinder (book chapter 4): servo motor, gear pump, check valves.

States (SI): ``x`` piston position from mid-stroke [m], ``v`` velocity [m/s], ``p1``
piston-side and ``p2`` rod-side chamber pressures [Pa], ``w`` pump shaft speed
[rad/s]. Input: ``w_cmd`` motor speed command [rad/s] (the driver's voltage ``u``
times its gain ``Kdr``).

    m dv/dt    = A1 p1 - A2 p2 - b1 v - Fc tanh(v / v_c) - F_load tanh(v / v_load) - F0
    V1 dp1/dt  = beta ( etaV D w - A1 v - CLi (p1 - p2) + Qcv1 - Qrv1)
    V2 dp2/dt  = beta (-etaV D w + A2 v + CLi (p1 - p2) + Qcv2 - Qrv2)
    V1 = V10 + A1 x,   V2 = V20 - A2 x,   V10 = Vl + A1 L/2,   V20 = Vl + A2 L/2
    Qcv1 = (A1 - A2) v sm(-v)   (returned to tank while retracting)
    Qcv2 = (A1 - A2) v sm(v)    (drawn from tank while extending)
    sm(v) = 1 / (1 + exp(-sigma v)),   Qrv = K_relief max(p - p_relief, 0)
    dw/dt = (sat(w_cmd) - w) / tau_m   (w = sat(w_cmd) when tau_m = 0, as in the book)

``F_load = A_load p_load`` is the opposing load cylinder of the book's test rig, whose
relief valves (cracking pressure ``p_load``) set how hard it resists motion. A chamber
cannot be pulled below tank pressure (0 Pa gauge): cavitation floor as in the
valve-cylinder model.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from functools import cached_property

from hydrahil.errors import ConfigError
from hydrahil.jit import Kernel, jitable, larger, smaller
from hydrahil.plants.base import Plant
from hydrahil.plants.command_guard import CommandGuard
from hydrahil.plants.end_stops import stop_at_ends
from hydrahil.plants.integrators import substeps_for
from hydrahil.plants.lag import lagged
from hydrahil.plants.parameters import Overridable, check_parameters
from hydrahil.plants.valve_cylinder import symmetric_clip

STATE_NAMES = ("x", "v", "p1", "p2", "w")
RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)

#: Position bounds [m] of the book's tests (references within +-0.1 m): the output
#: constraint of the NDC law and the bounds the reports count violations of.
OUTPUT_BOUNDS = (-0.105, 0.105)

#: |lambda h| allowed for the real (friction and load) decay rates: RK4's amplification
#: at lambda h = -1 is 0.375 against exp(-1) = 0.368, well inside its stability limit 2.78.
RK4_REAL_LAMBDA_H = 1.0


@dataclass(frozen=True)
class PumpCylinderParams(Overridable):
    """Physical parameters, SI units.

    The book gives no numbers for this drive; every default below is a small
    industrial set chosen for it: a 50/28 mm cylinder with 0.3 m stroke, a 1 cm^3/rad
    (6.3 cm^3/rev) gear pump on a servo motor of 1500 rpm at 10 V, oil with hoses.
    """

    m: float = 100.0              # moving mass [kg]
    A1: float = 1.9635e-3         # piston-side area, 50 mm bore [m^2]
    A2: float = 1.3477e-3         # rod-side area, 28 mm rod [m^2]
    L: float = 0.3                # stroke [m], x from -L/2 to L/2
    V_line: float = 5e-5          # hose and pump volume per side [m^3]
    beta: float = 8e8             # effective bulk modulus with hoses [Pa]
    D: float = 1.0e-6             # pump displacement [m^3/rad]
    etaV: float = 0.95            # volumetric efficiency [-]
    Kdr: float = 15.707963        # driver gain: motor speed per volt [rad/s/V] (1500 rpm at 10 V)
    u_max: float = 10.0           # driver input range [V]
    CLi: float = 1e-12            # internal leakage coefficient [m^3/(s Pa)]
    b1: float = 1.5e4             # viscous friction, seals and the test rig's load cylinder [N s/m]
    Fc: float = 100.0             # Coulomb friction [N]
    v_c: float = 0.01             # velocity smoothing the Coulomb friction [m/s]
    A_load: float = 1.9635e-3     # area of the opposing load cylinder [m^2]
    p_load: float = 2e5           # cracking pressure of the load cylinder's relief valves [Pa] (low load)
    v_load: float = 0.03          # velocity smoothing the load force [m/s]
    F0: float = 0.0               # constant load force [N]
    sigma: float = 1000.0         # slope of the check valves' smooth switch [s/m]
    p_relief: float = 120e5       # cracking pressure of both relief valves [Pa]
    K_relief: float = 5e-10       # relief valve flow gain above cracking [m^3/(s Pa)] (3 bar at full pump flow)
    p0: float = 10e5              # rod-side pressure at rest at start (pre-charge) [Pa]
    tau_m: float = 0.0            # motor speed lag [s] (0: ideal driver, as the book)
    J_m: float = 2e-3             # motor and pump inertia [kg m^2]
    Kt: float = 1.0               # motor torque constant [N m/A]
    eta_m: float = 0.9            # pump mechanical efficiency [-]

    def __post_init__(self):
        check_parameters(self, positive=("m", "A1", "A2", "L", "V_line", "beta", "D", "etaV", "Kdr",
                                         "u_max", "v_c", "v_load", "sigma", "p_relief", "Kt", "eta_m"),
                         nonnegative=("CLi", "b1", "Fc", "A_load", "p_load", "K_relief", "p0",
                                      "tau_m", "J_m"))
        if self.A2 >= self.A1:
            raise ConfigError("single-rod cylinder needs A1 > A2")
        if self.p0 >= self.p_relief:
            raise ConfigError("pre-charge p0 must be below the relief pressure")

    @cached_property
    def V10(self) -> float:
        """Piston-side volume at mid-stroke [m^3]."""
        return self.V_line + self.A1 * self.L / 2.0

    @cached_property
    def V20(self) -> float:
        """Rod-side volume at mid-stroke [m^3]."""
        return self.V_line + self.A2 * self.L / 2.0

    @cached_property
    def w_max(self) -> float:
        """Motor speed at full driver input [rad/s]."""
        return self.Kdr * self.u_max

    @cached_property
    def F_load(self) -> float:
        """Force of the relief-valve loaded opposing cylinder while moving [N]."""
        return self.A_load * self.p_load


#: Index of each parameter in :attr:`PumpCylinderParams.kernel_values` (its field order).
INDEX = {f.name: i for i, f in enumerate(fields(PumpCylinderParams))}
# the indices the law, the sensors and the compiled loop read by name
I_M, I_A1, I_A2, I_L, I_D, I_KDR = INDEX["m"], INDEX["A1"], INDEX["A2"], INDEX["L"], INDEX["D"], INDEX["Kdr"]
I_U_MAX, I_B1, I_TAU_M, I_J_M, I_KT, I_ETA_M = (INDEX["u_max"], INDEX["b1"], INDEX["tau_m"], INDEX["J_m"],
                                                INDEX["Kt"], INDEX["eta_m"])


def saturate_speed(w_cmd: float, p: PumpCylinderParams) -> float:
    """Motor speed command clipped to the driver's range [rad/s]."""
    return symmetric_clip(w_cmd, p.w_max)


def driver_rpm(u: float, p: PumpCylinderParams) -> float:
    """Motor speed setpoint [rpm] for driver input ``u`` [V], clipped to +-u_max."""
    return setpoint_rpm(u, p.u_max, p.Kdr)


@jitable
def setpoint_rpm(u: float, u_max: float, Kdr: float) -> float:
    """:func:`driver_rpm` for the driver range ``u_max`` [V] and gain ``Kdr`` [rad/s per V]."""
    return smaller(larger(u, -u_max), u_max) * Kdr * RPM_PER_RAD_S


@jitable
def command_rpm_limit(values: tuple[float, ...]) -> float:
    """The largest motor speed command [rpm] the plant holds unclipped; ``values`` is
    :attr:`PumpCylinderParams.kernel_values` (full driver input; the rpm conversion may round up)."""
    return values[I_KDR] * values[I_U_MAX] * RPM_PER_RAD_S * (1.0 + 1e-9)


@jitable
def held_speed(rpm: float, values: tuple[float, ...]) -> float:
    """The motor speed command [rad/s] the plant holds for a finite setpoint ``rpm`` [rpm]
    (:meth:`PumpCylinderPlant.apply_command`: clipped to :func:`command_rpm_limit`)."""
    limit = command_rpm_limit(values)
    return smaller(larger(rpm, -limit), limit) / RPM_PER_RAD_S


@jitable
def smooth_switch(v: float, sigma: float) -> float:
    """``1 / (1 + exp(-sigma v))`` without overflow [-]."""
    return 0.5 * (1.0 + math.tanh(0.5 * sigma * v))


def chamber_volumes(x: float, p: PumpCylinderParams) -> tuple[float, float]:
    """Piston-side and rod-side volumes at position ``x`` [m^3]."""
    return p.V10 + p.A1 * x, p.V20 - p.A2 * x


@jitable
def switched_flows(v: float, sigma: float, A1: float, A2: float) -> tuple[float, float]:
    """:func:`check_valve_flows` for the switch slope ``sigma`` and the areas ``A1``, ``A2``."""
    switch = smooth_switch(v, sigma)
    difference = (A1 - A2) * v
    return difference * (1.0 - switch), difference * switch


def check_valve_flows(v: float, p: PumpCylinderParams) -> tuple[float, float]:
    """``(Qcv1, Qcv2)`` [m^3/s]: the area difference returned while retracting, drawn while extending."""
    return switched_flows(v, p.sigma, p.A1, p.A2)


def net_force_rate(x: float, v: float, p1: float, p2: float, p: PumpCylinderParams) -> tuple[float, float]:
    """``(f3, g3)`` with ``d(A1 p1 - A2 p2)/dt = f3 + g3 w`` below the relief pressure.

    ``f3`` [N/s] collects piston motion, leakage and check-valve flows; ``g3``
    [N/s per rad/s] is the pump's share per unit of shaft speed.
    """
    return net_force_rates(x, v, p1, p2, p.kernel_values)


@jitable
def net_force_rates(x: float, v: float, p1: float, p2: float, values: tuple[float, ...]) -> tuple[float, float]:
    """:func:`net_force_rate` with ``values`` :attr:`PumpCylinderParams.kernel_values`."""
    (_m, A1, A2, L, V_line, beta, D, etaV, _Kdr, _u_max, CLi, _b1, _Fc, _v_c, _A_load, _p_load, _v_load, _F0,
     sigma, _p_relief, _K_relief, _p0, _tau_m, _J_m, _Kt, _eta_m) = values
    v1, v2 = V_line + A1 * L / 2.0 + A1 * x, V_line + A2 * L / 2.0 - A2 * x
    q_leak = CLi * (p1 - p2)
    q_cv1, q_cv2 = switched_flows(v, sigma, A1, A2)
    f3 = beta * (A1 / v1 * (-A1 * v - q_leak + q_cv1) - A2 / v2 * (A2 * v + q_leak + q_cv2))
    g3 = beta * etaV * D * (A1 / v1 + A2 / v2)
    return f3, g3


@jitable
def resistance(v: float, b1: float, Fc: float, v_c: float, F_load: float, v_load: float, F0: float) -> float:
    """:func:`resisting_force` from the friction and load parameters [N]."""
    return (b1 * v + Fc * math.tanh(v / v_c) + F_load * math.tanh(v / v_load) + F0)


def resisting_force(v: float, p: PumpCylinderParams) -> float:
    """Friction and load opposing the motion at velocity ``v`` [N]."""
    return resistance(v, p.b1, p.Fc, p.v_c, p.F_load, p.v_load, p.F0)


@jitable
def state_rates(x: float, v: float, p1: float, p2: float, w: float, w_cmd: float,
                values: tuple[float, ...]) -> tuple[float, float, float, float, float]:
    """``(dx, dv, dp1, dp2, dw)`` [SI per s] at the state with speed command ``w_cmd`` [rad/s];
    ``values`` is :attr:`PumpCylinderParams.kernel_values`."""
    (m, A1, A2, L, V_line, beta, D, etaV, Kdr, u_max, CLi, b1, Fc, v_c, A_load, p_load, v_load, F0, sigma,
     p_relief, K_relief, _p0, tau_m, _J_m, _Kt, _eta_m) = values
    w, dw = lagged(symmetric_clip(w_cmd, Kdr * u_max), w, tau_m)
    v1, v2 = V_line + A1 * L / 2.0 + A1 * x, V_line + A2 * L / 2.0 - A2 * x
    q_pump = etaV * D * w
    q_leak = CLi * (p1 - p2)
    q_cv1, q_cv2 = switched_flows(v, sigma, A1, A2)
    q_rv1 = K_relief * larger(p1 - p_relief, 0.0)
    q_rv2 = K_relief * larger(p2 - p_relief, 0.0)
    dp1 = beta / v1 * (q_pump - A1 * v - q_leak + q_cv1 - q_rv1)
    dp2 = beta / v2 * (-q_pump + A2 * v + q_leak + q_cv2 - q_rv2)
    if p1 <= 0.0 and dp1 < 0.0:  # a chamber cannot be pulled below tank pressure
        dp1 = 0.0
    if p2 <= 0.0 and dp2 < 0.0:
        dp2 = 0.0
    dv = (A1 * p1 - A2 * p2 - resistance(v, b1, Fc, v_c, A_load * p_load, v_load, F0)) / m
    return v, dv, dp1, dp2, dw


def derivatives(t: float, state: Sequence[float], u: Sequence[float], p: PumpCylinderParams) -> list[float]:
    """Right-hand side ``f(t, x, u, params)``; ``u[0]`` is the motor speed command [rad/s]."""
    x, v, p1, p2, w = state
    return list(state_rates(x, v, p1, p2, w, u[0], p.kernel_values))


def rest_state(p: PumpCylinderParams, x0: float = 0.0) -> list[float]:
    """Rest state at ``x0`` [m]: rod side at the pre-charge ``p0``, piston side balancing ``F0``."""
    p1 = (p.p0 * p.A2 + p.F0) / p.A1
    return [x0, 0.0, p1, p.p0, 0.0]


def net_force(state: Sequence[float], p: PumpCylinderParams) -> float:
    """Hydraulic force ``A1 p1 - A2 p2`` [N] (the book's state x3)."""
    return p.A1 * state[2] - p.A2 * state[3]


@jitable
def decay_rates(x: float, p1: float, p2: float, values: tuple[float, ...]) -> tuple[float, float]:
    """:func:`rates` on floats; ``values`` is :attr:`PumpCylinderParams.kernel_values`."""
    (m, A1, A2, L, V_line, beta, _D, _etaV, _Kdr, _u_max, CLi, b1, Fc, v_c, A_load, p_load, v_load, _F0, _sigma,
     p_relief, K_relief, _p0, tau_m, _J_m, _Kt, _eta_m) = values
    v1 = larger(V_line + A1 * L / 2.0 + A1 * x, V_line)
    v2 = larger(V_line + A2 * L / 2.0 - A2 * x, V_line)
    coupling = 1.23 * (A1 - A2)
    a1, a2 = A1 + coupling, A2 + coupling
    omega_h = math.sqrt(beta * (a1 * a1 / v1 + a2 * a2 / v2) / m)
    relief_open = larger(p1, p2) > 0.9 * p_relief
    decay = beta / smaller(v1, v2) * (2.0 * CLi + (K_relief if relief_open else 0.0))
    damping = (b1 + Fc / v_c + A_load * p_load / v_load) / m
    lag = 1.0 / tau_m if tau_m > 0.0 else 0.0
    return omega_h, decay + damping + lag


def rates(state: Sequence[float], w_cmd: float, p: PumpCylinderParams) -> tuple[float, float]:
    """``(oscillatory, real)`` bounds of the Jacobian's eigenvalues near ``state`` [rad/s].

    Oscillatory: hydraulic natural frequency with the check valves' velocity coupling
    (at most 1.23 (A1 - A2) per side) added to both areas. Real: the leakage and relief
    decay of the smaller chamber, the viscous, Coulomb and load slopes over the mass
    and the motor lag rate; these modes are overdamped decays.
    """
    return decay_rates(state[0], state[2], state[3], p.kernel_values)


def spectral_bound(state: Sequence[float], w_cmd: float, p: PumpCylinderParams) -> float:
    """Upper bound of the Jacobian's spectral radius near ``state`` [rad/s]."""
    return sum(rates(state, w_cmd, p))


@jitable
def substep_count(x: float, p1: float, p2: float, values: tuple[float, ...], dt: float) -> int:
    """:func:`substeps` on floats."""
    oscillatory, real = decay_rates(x, p1, p2, values)
    return max(substeps_for(oscillatory, dt), math.ceil(real * dt / RK4_REAL_LAMBDA_H), substeps_for(0.0, dt))


def substeps(state: Sequence[float], w_cmd: float, p: PumpCylinderParams, dt: float) -> int:
    """RK4 substeps per ``dt`` [s]: ``|lambda h|`` at most 0.25 (oscillatory) and 1 (real)."""
    return substep_count(state[0], state[2], state[3], p.kernel_values, dt)


@jitable
def stop_in_stroke(x: float, v: float, p1: float, p2: float, stroke: float) -> tuple:
    """``(x, v, p1, p2, touched)``: chambers not below tank, the piston stopped at the ends of ``stroke`` [m]."""
    p1, p2 = larger(p1, 0.0), larger(p2, 0.0)
    half = stroke / 2.0
    x, v, touched = stop_at_ends(x, v, -half, half)
    return x, v, p1, p2, touched


def hold_in_stroke(state: list[float], p: PumpCylinderParams) -> bool:
    """Stop the piston at the ends of the stroke, chambers not below tank; True at an end stop."""
    state[0], state[1], state[2], state[3], touched = stop_in_stroke(*state[:4], p.L)
    return touched


def advance_held(x: float, v: float, p1: float, p2: float, w: float, w_cmd: float, values: tuple[float, ...],
                 dt: float) -> tuple[float, float, float, float, float, int, bool]:
    """One held-command interval of ``dt`` [s]: the RK4 substep count, the substeps with
    end stops and the tank floor after each, the ideal motor set at the end.

    Returns ``(x, v, p1, p2, w, substeps, touched)``.
    """
    n = substep_count(x, p1, p2, values, dt)
    stroke, w_max, tau_m = values[I_L], values[I_KDR] * values[I_U_MAX], values[I_TAU_M]
    h = dt / n
    half = h / 2
    sixth = h / 6
    touched = False
    for _ in range(n):
        a = state_rates(x, v, p1, p2, w, w_cmd, values)
        b = state_rates(x + half * a[0], v + half * a[1], p1 + half * a[2], p2 + half * a[3], w + half * a[4],
                        w_cmd, values)
        c = state_rates(x + half * b[0], v + half * b[1], p1 + half * b[2], p2 + half * b[3], w + half * b[4],
                        w_cmd, values)
        e = state_rates(x + h * c[0], v + h * c[1], p1 + h * c[2], p2 + h * c[3], w + h * c[4], w_cmd, values)
        x = x + sixth * (a[0] + 2 * b[0] + 2 * c[0] + e[0])
        v = v + sixth * (a[1] + 2 * b[1] + 2 * c[1] + e[1])
        p1 = p1 + sixth * (a[2] + 2 * b[2] + 2 * c[2] + e[2])
        p2 = p2 + sixth * (a[3] + 2 * b[3] + 2 * c[3] + e[3])
        w = w + sixth * (a[4] + 2 * b[4] + 2 * c[4] + e[4])
        x, v, p1, p2, hit = stop_in_stroke(x, v, p1, p2, stroke)
        touched = touched or hit
    if tau_m == 0.0:
        w = symmetric_clip(w_cmd, w_max)
    return x, v, p1, p2, w, n, touched


@jitable
def readings(x: float, v: float, p1: float, p2: float, w: float, w_cmd: float,
             values: tuple[float, ...]) -> tuple[float, float, float, float, float, float]:
    """The sensor signals in DBC units of the state with speed command ``w_cmd`` [rad/s]:
    position [m], velocity [m/s], pressures A and B [bar], motor speed [rpm] and motor current
    [A] (pump torque over the mechanical efficiency plus inertia torque, over the torque constant)."""
    _, accel = lagged(symmetric_clip(w_cmd, values[I_KDR] * values[I_U_MAX]), w, values[I_TAU_M])
    current = (values[I_D] * (p1 - p2) / values[I_ETA_M] + values[I_J_M] * accel) / values[I_KT]
    return x, v, p1 * 1e-5, p2 * 1e-5, w * RPM_PER_RAD_S, current


#: :func:`advance_held`, compiled where numba is available (see :mod:`hydrahil.jit`).
ADVANCE_HELD = Kernel(advance_held, "(float64, float64, float64, float64, float64, float64, UniTuple(float64, 26), "
                                    "float64)")


class PumpCylinderPlant(Plant):
    """The chapter-4 drive as the emulator runs it.

    Parameters
    ----------
    params : PumpCylinderParams, optional
    x0 : float
        Initial position from mid-stroke [m], at rest.

    Attributes
    ----------
    w_cmd : float
        Motor speed command held now [rad/s].
    guard : CommandGuard
        Counts of saturated and rejected (non-finite) commands.
    """

    name = "pump-cylinder"
    state_names = STATE_NAMES
    state_units = ("m", "m/s", "Pa", "Pa", "rad/s")
    held_command_names = ("w_cmd",)
    held_command_units = ("rad/s",)
    command_signal = "MotorSpeedCommand"

    def __init__(self, params: PumpCylinderParams | None = None, x0: float = 0.0):
        super().__init__()
        self.params = params or PumpCylinderParams()
        p = self.params
        if not -p.L / 2.0 <= x0 <= p.L / 2.0:
            raise ConfigError(f"initial position {x0} m is outside the stroke -{p.L / 2}..{p.L / 2} m")
        self.state = rest_state(p, x0)
        if self.state[2] >= p.p_relief:
            raise ConfigError(f"the relief pressure cannot hold the load F0={p.F0} N at rest")
        rpm_max = command_rpm_limit(p.kernel_values)
        self.guard = CommandGuard({self.command_signal: (-rpm_max, rpm_max)})
        self.w_cmd = 0.0
        self.end_stop = False
        self.substeps_used = 0

    @property
    def held_commands(self) -> tuple[float, ...]:
        """Commands held now [SI]: the motor speed command [rad/s]."""
        return (self.w_cmd,)

    def apply_command(self, signals: dict[str, float]) -> None:
        """Hold ``MotorSpeedCommand`` [rpm]; out of range clipped, non-finite stops the motor."""
        rpm = self.guard.admit(self.command_signal, signals[self.command_signal])
        self.w_cmd = rpm / RPM_PER_RAD_S

    def fail_safe(self) -> None:
        """Stop the motor: the pump holds the oil in both chambers."""
        self.w_cmd = 0.0

    def motor_current(self) -> float:
        """Motor current [A]: pump torque over the mechanical efficiency plus inertia torque."""
        return self.sensors()["MotorCurrent"]

    def sensors(self) -> dict[str, float]:
        """Sensor signals in DBC units: m, m/s, bar, bar, rpm, A."""
        x, v, pa, pb, speed, current = readings(*self.state, self.w_cmd, self.params.kernel_values)
        return {"PistonPosition": x, "PistonVelocity": v, "PressureA": pa, "PressureB": pb, "MotorSpeed": speed,
                "MotorCurrent": current}

    def _advance(self, dt: float) -> None:
        *state, self.substeps_used, self.end_stop = ADVANCE_HELD(*self.state, self.w_cmd,
                                                                 self.params.kernel_values, dt)
        self.state = state
