"""Neural-disturbance-observer control with an output constraint (book chapter 4).

The law, with ``e = x - xd`` and ``m dv/dt = x3 - f2 + d2``, ``dx3/dt = f3 + g3 u + d3``:

    z, dz  = constrained_error(...)                 (unbounded at the position bounds)
    s      = k1 z + m de/dt                         (sliding surface) [N s]
    x3d    = -k1 dz + m d2xd/dt2 + f2 - k2 s - d2^  (virtual force) [N]
    e3     = x3 - x3d
    u      = (dx3d/dt - f3 - (W^T r3 + d3^) - c s) / g3 - k3 e3       [V]

``f2 = b1 v`` and ``f3``, ``g3`` come from the nominal model
(:func:`~hydrahil.plants.pump_cylinder.net_force_rate`); ``d2^`` from the high-order
force observer, ``W^T r3 + d3^`` from the neural pressure observer
(:mod:`hydrahil.controllers.disturbance_observers`), which here learn what the nominal
``f3`` misses rather than all of it. ``c s`` cancels the cross term of the Lyapunov
function ``s^2/2 + e3^2/2``. Reference derivatives and ``dx3d/dt`` are those of the
interpolating polynomial through the newest samples (smooth references only: a step
gives impulses). The observers integrate with the command held over each interval,
i.e. the one sent a cycle earlier (the nodes' one cycle of transport).

The arithmetic of a step is in ``jitable`` functions (:func:`surface_terms`,
:func:`virtual_force`, :func:`ndc_voltage`, the observers' steps), which the compiled
lockstep loop (:func:`hydrahil.sim.compiled.laws.ndc_step`) calls too.

Gains: the printed ones are the start (:data:`PRINTED_GAINS`); retuned where this
plant's values (not given by the book) and a 1 ms sampled loop with one cycle of delay
require it, chosen on the two book tests (sine, smooth multistep under the hard load):

* k1, k2: printed 5000 N s/m and 10 1/s put the position poles at k1/m = 50 and
  k2 = 10 rad/s with m = 100 kg; under the hard (relief-valve) load that leaves a
  slow hunting of some millimetres. Doubled: k1 = 1e4 (100 rad/s), k2 = 20.
* k3: printed 0.5 V/N makes the pressure-loop rate ``k3 g3`` about 6.6e4 1/s here
  (g3 ~ 1.3e5 N/s per V), beyond what one cycle of delay allows; 2e-3 V/N gives
  about 260 1/s.
* l21, l22, l23: printed 5000 each puts two observer poles near 1 rad/s and one at
  5000 rad/s, which forward Euler at 1 ms cannot integrate; retuned to a triple pole
  at 200 rad/s (l21 = 600, l22 = 1.2e5, l23 = 8e6). l24 = 5000 and gamma2 = 0.2 kept.
* l31: printed 1 1/s leaves the pressure observer almost undamped with l32 = 2e4;
  280 1/s gives damping 1. l34: printed 2e5 with regressors of order one adds to l32
  and pushes the observer beyond the sampling rate; 2e4. l30 (not printed legibly):
  0. l32, l33, l35, gamma3 = 0.1, eta3 = 0.2 kept.
"""
from __future__ import annotations

from collections import deque

from hydrahil.controllers.base import ControlLaw
from hydrahil.controllers.disturbance_observers import HighOrderForceObserver, NeuralPressureObserver
from hydrahil.controllers.output_constraint import constrained_error
from hydrahil.controllers.reference_derivatives import PolynomialDerivatives
from hydrahil.controllers.smooth_references import smooth_reference_derivatives
from hydrahil.errors import ConfigError
from hydrahil.jit import jitable, larger, smaller
from hydrahil.plants.pump_cylinder import (
    I_A1,
    I_A2,
    I_B1,
    I_KDR,
    I_M,
    I_U_MAX,
    OUTPUT_BOUNDS,
    PumpCylinderParams,
    driver_rpm,
    net_force_rates,
)

PA_PER_BAR = 1e5

#: The book's gains as printed (several symbols are illegible in the print).
PRINTED_GAINS = {"k1": 5000.0, "k2": 10.0, "k3": 0.5, "l21": 5000.0, "l22": 5000.0, "l23": 5000.0,
                 "l24": 5000.0, "gamma2": 0.2, "l31": 1.0, "l32": 2e4, "l33": 8e4, "l34": 2e5,
                 "l35": 1e5, "gamma3": 0.1, "eta3": 0.2}

#: The gains used by default (see the module docstring for what changed and why).
GAINS = {**PRINTED_GAINS, "k1": 1e4, "k2": 20.0, "k3": 2e-3, "l21": 600.0, "l22": 1.2e5,
         "l23": 8e6, "l30": 0.0, "l31": 280.0, "l34": 2e4, "coupling": 1.0}

#: Velocity centres [m/s] and width [m/s] of the neural regressors.
REGRESSOR_CENTRES = (-0.08, -0.04, 0.0, 0.04, 0.08)
REGRESSOR_WIDTH = 0.04
#: Distance [m] the reference is held inside the position bounds.
BOUND_MARGIN = 1e-6


@jitable
def surface_terms(x: float, v: float, p1: float, p2: float, xd: float, dxd: float, low: float, high: float,
                  k1: float, values: tuple[float, ...]) -> tuple[float, float, float, float, float, float, float]:
    """The law's terms before its observers, for position ``x`` [m], velocity ``v`` [m/s],
    chamber pressures ``p1``, ``p2`` [Pa] and the reference ``xd`` [m], ``dxd`` [m/s] held inside
    the bounds ``(low, high)`` [m]; ``values`` is the nominal :attr:`PumpCylinderParams.kernel_values`.

    Returns ``(x3 [N], dz [m/s], s [N s], f2 [N], f3 [N/s], g3 [N/s per V])``, and the
    constrained error ``z`` [m] first.
    """
    x3 = values[I_A1] * p1 - values[I_A2] * p2
    xd = smaller(larger(xd, low + BOUND_MARGIN), high - BOUND_MARGIN)
    z, dz = constrained_error(x, xd, dxd, v, low, high)
    s = k1 * z + values[I_M] * (v - dxd)
    f2 = values[I_B1] * v
    f3, g3_speed = net_force_rates(x, v, p1, p2, values)
    return z, x3, dz, s, f2, f3, g3_speed * values[I_KDR]


@jitable
def virtual_force(dz: float, ddxd: float, s: float, f2: float, d2: float, k1: float, k2: float,
                  values: tuple[float, ...]) -> float:
    """``x3d`` [N] from ``dz/dt`` [m/s], ``d2xd/dt2`` [m/s^2], the surface ``s`` [N s], ``f2`` [N]
    and the force observer's ``d2^`` [N]."""
    return -k1 * dz + values[I_M] * ddxd + f2 - k2 * s - d2


@jitable
def ndc_voltage(x3: float, x3d: float, dx3d: float, f3: float, residual: float, s: float, g3: float,
                coupling: float, k3: float, values: tuple[float, ...]) -> tuple[float, float]:
    """``(u [V], e3 [N])``: the driver input, clipped to its range, from the net force ``x3`` and
    its virtual target ``x3d`` [N] with rate ``dx3d`` [N/s], ``f3`` [N/s], the pressure observer's
    ``W^T r3 + d3^`` [N/s], the surface ``s`` [N s] and ``g3`` [N/s per V]."""
    e3 = x3 - x3d
    u = (dx3d - f3 - residual - coupling * s) / g3 - k3 * e3
    u_max = values[I_U_MAX]
    return smaller(larger(u, -u_max), u_max), e3


class NeuralDisturbanceObserverControl(ControlLaw):
    """The NDC law over the pump-cylinder CAN signals.

    Parameters
    ----------
    params : PumpCylinderParams, optional
        Nominal plant (mass, areas, volumes, pump and driver gains, friction).
    cycle_s : float
        Controller cycle [s].
    bounds : tuple of float
        ``(low, high)`` position bounds [m] the output must stay in.
    **gains
        Overrides of :data:`GAINS` by name.
    """

    name = "ndc"
    signals_used = ("PistonPosition", "PistonVelocity", "PressureA", "PressureB")

    def __init__(self, params: PumpCylinderParams | None = None, cycle_s: float = 1e-3,
                 bounds: tuple[float, float] = OUTPUT_BOUNDS, **gains: float):
        super().__init__(cycle_s)
        unknown = set(gains) - set(GAINS)
        if unknown:
            raise TypeError(f"unknown NDC gain(s): {', '.join(sorted(unknown))}")
        self.params = params or PumpCylinderParams()
        self.bounds = (float(bounds[0]), float(bounds[1]))
        if not self.bounds[0] < self.bounds[1]:
            raise ConfigError(f"bounds must be (low, high) with low < high, got {bounds}")
        self.gains = {**GAINS, **gains}
        g = self.gains
        self.force_observer = HighOrderForceObserver(cycle_s, g["l21"], g["l22"], g["l23"], g["l24"],
                                                     g["gamma2"])
        self.pressure_observer = NeuralPressureObserver(
            cycle_s, REGRESSOR_CENTRES, REGRESSOR_WIDTH, g["l30"], g["l31"], g["l32"], g["l33"],
            g["l34"], g["l35"], g["gamma3"], g["eta3"])
        self.reference_rates = smooth_reference_derivatives(2, cycle_s)
        self.virtual_force_rate = PolynomialDerivatives(1, cycle_s)
        self.reset()

    def reset(self) -> None:
        """Zero observers, histories and the held command."""
        self.force_observer.reset()
        self.pressure_observer.reset()
        self.reference_rates.reset()
        self.virtual_force_rate.reset()
        self.held = deque([0.0], maxlen=1)
        self.last: dict[str, float] = {}

    def step(self, signals: dict[str, float], reference: float) -> dict[str, float]:
        p, g = self.params, self.gains
        values = p.kernel_values
        x, v = signals["PistonPosition"], signals["PistonVelocity"]
        p1, p2 = signals["PressureA"] * PA_PER_BAR, signals["PressureB"] * PA_PER_BAR
        xd, dxd, ddxd = self.reference_rates.update(reference)
        low, high = self.bounds
        z, x3, dz, s, f2, f3, g3 = surface_terms(x, v, p1, p2, xd, dxd, low, high, g["k1"], values)
        d2 = self.force_observer.update(p.m * v, x3, f2)
        self.pressure_observer.update(x3, f3, g3 * self.held[-1], v)
        residual = self.pressure_observer.estimate()
        x3d = virtual_force(dz, ddxd, s, f2, d2, g["k1"], g["k2"], values)
        _, dx3d = self.virtual_force_rate.update(x3d)
        u, e3 = ndc_voltage(x3, x3d, dx3d, f3, residual, s, g3, g["coupling"], g["k3"], values)
        self.held.append(u)
        self.last = {"z": z, "s": s, "x3d": x3d, "e3": e3, "d2": d2, "residual": residual, "u": u}
        return {"MotorSpeedCommand": driver_rpm(u, p)}
