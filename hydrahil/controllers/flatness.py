"""Flatness-based control of the EHA in successive loops (book chapter 2).

The model of :mod:`hydrahil.plants.eha` is in strict-feedback form
``x_i' = f_i + g_i x_{i+1}`` (i = 1..3), ``x_4' = f_4 + g_4 u`` with

    f1 = 0,  g1 = 1
    f2 = (-k x1 - b x2 - FL) / m,  g2 = Ap / m
    f3 = -(4 be / Vt) (Ap x2 + Ctl x3),  g3 = (4 be Cd w / (Vt sqrt(rho))) R(Ps - sgn(x4) x3)
    f4 = -x4 / Tsv,  g4 = Ksv / Tsv

Each loop inverts one row for a virtual input, with gains K_i > 0 [1/s]:

    x2* = r' - K1 (x1 - r)
    x3* = (x2*' - f2 - K2 (x2 - x2*)) / g2
    x4* = (x3*' - f3 - K3 (x3 - x3*)) / g3
    u   = (x4*' - f4 - K4 (x4 - x4*)) / g4

so that ``e4' = -K4 e4``, ``e3' = -K3 e3 + g3 e4``, ``e2' = -K2 e2 + g2 e3`` and
``e1' = -K1 e1 + e2`` with ``e_i = x_i - x_i*`` (``x1* = r``).

Derivatives of the virtual inputs are analytic: each is differentiated along the model
with the measured state, ``x_i' = f_i + g_i x_{i+1}`` (``g3`` with the measured spool's
sign, ``R`` differentiated with :func:`~hydrahil.plants.eha.orifice_slope`; the piston
held still where it presses on an end stop, as in the plant). That needs r' .. r''''
(:mod:`hydrahil.controllers.reference_derivatives`): by default a least-squares fit of
the sampled reference, meant for smooth setpoints such as ``smoothstep:`` (a step
saturates the valve for a few cycles, then settles); ``reference_bandwidth`` shapes
setpoints with jumps through a prefilter instead. ``g3`` of ``x4*`` is taken on the
metering edge the demanded spool opens (the sign of the numerator), and guarded: its
root is held at ``sqrt(dp_guard)`` or more when the drop ``Ps -+ x3`` nears zero, so
``x4*`` stays finite (the voltage then saturates).

Gains are not given. The loops are coupled through large factors
(``e1 ~ g2 g3 e4 / (K1 K2 K3)``, g3 near 1e13 Pa/(s m)), so the small spool error
left by holding ``u`` for a cycle reaches the position unless the gains are high: on
``smoothstep:0,0.05,0.15,0.1,0.02@1.5:0.5`` the ideal 1 kHz loop tracks to 0.36 mm RMS
with K = (25, 60, 150, 250) and to 0.010 mm with the default K = (50, 150, 400, 600)
1/s. The valve loop stays stable while ``K4 Tsv < 6`` at 1 ms. The law predicts the
state over the transport delay (:mod:`hydrahil.controllers.delay_compensated`). It has
no integral action: a wrong spring rate or supply pressure in its model leaves a
tracking error (on the same setpoints 23 mm RMS with k = 60 kN/m in the plant and
30 kN/m in the law, 1.4 mm with Ps = 13.8 MPa against 17 MPa).
"""
from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from hydrahil.controllers.delay_compensated import DelayCompensatedLaw
from hydrahil.errors import ConfigError
from hydrahil.jit import jitable
from hydrahil.plants import eha
from hydrahil.plants.eha import EHAParams, edge_drop, orifice_slope, pressure_gain_of
from hydrahil.plants.valve_cylinder import orifice_root

#: Loop gains K1..K4 [1/s] (not given).
GAINS = (50.0, 150.0, 400.0, 600.0)
#: Smallest metering-edge drop used for g3 [Pa] (not given: the orifice's laminar transition).
DP_GUARD = 1e5


class FlatnessLaw(DelayCompensatedLaw):
    """Successive-loop flatness control, valve voltage out.

    Parameters
    ----------
    K1, K2, K3, K4 : float
        Loop gains [1/s].
    dp_guard : float
        Floor of the metering-edge drop in g3 [Pa].
    params, cycle_s, delay_cycles, reference_bandwidth :
        As :class:`~hydrahil.controllers.delay_compensated.DelayCompensatedLaw`
        (``params``: the law's model of the plant, ``FL`` included).
    """

    name = "flatness"
    gain_box: ClassVar[dict[str, tuple[float, float]]] = {"K1": (5.0, 100.0), "K2": (10.0, 300.0), "K3": (20.0, 800.0), "K4": (40.0, 1500.0)}
    gain_defaults = "default"
    reference_order = 4
    plant_model = eha

    def __init__(self, params: EHAParams | None = None, cycle_s: float = 1e-3,
                 K1: float = GAINS[0], K2: float = GAINS[1], K3: float = GAINS[2],
                 K4: float = GAINS[3], dp_guard: float = DP_GUARD, delay_cycles: int = 1,
                 reference_bandwidth: float | None = None):
        gains = (K1, K2, K3, K4)
        if not all(k > 0 for k in gains):
            raise ConfigError(f"loop gains must be > 0, got {gains}")
        self.K1, self.K2, self.K3, self.K4 = (float(k) for k in gains)
        self.root_floor = math.sqrt(dp_guard)
        super().__init__(params or EHAParams(), cycle_s, delay_cycles, reference_bandwidth)

    def control(self, state: list[float], refs: np.ndarray) -> float:
        x1, x2, x3, x4 = state
        r0, r1, r2, r3, r4 = refs
        return flatness_voltage(x1, x2, x3, x4, r0, r1, r2, r3, r4, self.K1, self.K2, self.K3, self.K4,
                                self.root_floor, self.params.kernel_values)


@jitable
def flatness_voltage(x1: float, x2: float, x3: float, x4: float, r0: float, r1: float, r2: float, r3: float,
                     r4: float, K1: float, K2: float, K3: float, K4: float, root_floor: float,
                     values: tuple[float, ...]) -> float:
    """:meth:`FlatnessLaw.control` (and the compiled loop's, :mod:`hydrahil.sim.compiled`): the
    valve voltage [V], unclipped, at the state ``x1..x4`` [m, m/s, Pa, m] for the reference
    and its derivatives ``r0..r4`` [m, m/s, ...], loop gains ``K1..K4`` [1/s], the floor of
    g3's root ``root_floor`` [sqrt(Pa)] and the law's model (:attr:`EHAParams.kernel_values`)."""
    Ps, m, b, k, Ap, be, _Cd, _w, _rho, L, Vt, Ctl, Tsv, Ksv, _u_max, FL, dp_lam = values
    pressure_gain = pressure_gain_of(values)
    g2 = Ap / m
    stiffness = 4.0 * be / Vt
    # model derivatives along the measured state
    f2 = (-k * x1 - b * x2 - FL) / m
    dx2 = f2 + g2 * x3
    f3 = -stiffness * (Ap * x2 + Ctl * x3)
    dx3 = f3 + pressure_gain * orifice_root(edge_drop(x3, x4, Ps), dp_lam) * x4
    stopped = (x1 <= 0.0 and dx2 <= 0.0) or (x1 >= L and dx2 >= 0.0)
    if stopped:  # held at an end stop, as the plant is
        dx2 = 0.0
    df2 = (-k * x2 - b * dx2) / m
    d2x2 = 0.0 if stopped else df2 + g2 * dx3
    d2f2 = (-k * dx2 - b * d2x2) / m
    df3 = -stiffness * (Ap * dx2 + Ctl * dx3)
    # loop 1: velocity
    x2s = r1 - K1 * (x1 - r0)
    dx2s = r2 - K1 * (x2 - r1)
    d2x2s = r3 - K1 * (dx2 - r2)
    d3x2s = r4 - K1 * (d2x2 - r3)
    # loop 2: load pressure
    x3s = (dx2s - f2 - K2 * (x2 - x2s)) / g2
    dx3s = (d2x2s - df2 - K2 * (dx2 - dx2s)) / g2
    d2x3s = (d3x2s - d2f2 - K2 * (d2x2 - d2x2s)) / g2
    # loop 3: spool, on the metering edge the demand opens
    demand = dx3s - f3 - K3 * (x3 - x3s)
    d_demand = d2x3s - df3 - K3 * (dx3 - dx3s)
    drop = edge_drop(x3, demand, Ps)
    root = orifice_root(drop, dp_lam)
    if root > root_floor:
        g3 = pressure_gain * root
        dg3 = pressure_gain * orifice_slope(drop, dp_lam) * (-dx3 if demand >= 0.0 else dx3)
    else:
        g3, dg3 = pressure_gain * root_floor, 0.0
    x4s = demand / g3
    dx4s = (d_demand - x4s * dg3) / g3
    # loop 4: valve voltage
    return Tsv / Ksv * (dx4s + x4 / Tsv - K4 * (x4 - x4s))
