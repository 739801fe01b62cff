"""Flatness-based control in successive loops for the two-joint arm (book chapter 2, second case).

The 8-state model is triangular in 2x2 blocks: angles ``z12``, rates ``z34``, load
pressures ``z56``, spools ``z78``, inputs ``u``. Each loop inverts one block row with a
virtual input so that its error obeys ``de/dt = -K e``:

    w*   = dthd - K1 (th - thd)                                   (rates)
    pl*  = Dr^-1 (M(th) (dw* - K2 (w - w*)) + C + G + B w)        (load pressures)
    xv*_i = (dpl*_i - f3_i - K3 (pl_i - pl*_i)) / g3_i            (spools)
    u_i  = (dxv*_i - f4_i - K4 (xv_i - xv*_i)) / g4               (valve commands, %)

with ``f3_i = -(4 be / Vt_i)(Dr_i w_i + Ctl pl_i)``,
``g3_i = 4 be Cd w R(Ps - sgn(xv*_i) pl_i) / (Vt_i sqrt(rho))``, ``f4 = -xv / Tsv``,
``g4 = Ksv / Tsv``. ``dw*`` is analytic (``dthd2 - K1 (w - dthd)``, the angle rate
being measured). ``dpl*`` and ``dxv*`` are derivatives of the interpolating polynomial
through the newest samples of the virtual inputs themselves (numerical: the analytic
forms need the joint accelerations and their rates, which no sensor gives); the
setpoint derivatives come from
:func:`~hydrahil.controllers.smooth_references.smooth_reference_derivatives`. ``g3`` is
held away from zero by evaluating the root at no less than :data:`MIN_DROP` of the supply.

Gains (not given by the book): poles at 20, 50, 120 and 300 rad/s, outer to inner,
each loop faster than the one it serves and the innermost below what a 1 ms loop with
one cycle of delay holds.
"""
from __future__ import annotations

import math

import numpy as np

from hydrahil.controllers.base import ControlLaw
from hydrahil.controllers.reference_derivatives import PolynomialDerivatives
from hydrahil.controllers.smooth_references import smooth_reference_derivatives
from hydrahil.errors import ConfigError
from hydrahil.plants.arm2 import COMMAND_SIGNALS, Arm2Params, bias_torques, mass_matrix
from hydrahil.plants.valve_cylinder import orifice_root

PA_PER_BAR = 1e5

#: Loop gains K1..K4 [1/s].
GAINS = (20.0, 50.0, 120.0, 300.0)

#: Smallest metering drop used in g3, as a fraction of the supply pressure [-].
MIN_DROP = 0.05


class Arm2Flatness(ControlLaw):
    """Successive-loop flatness control of both joints.

    Parameters
    ----------
    params : Arm2Params, optional
        Nominal arm and actuator model.
    cycle_s : float
        Controller cycle [s].
    gains : sequence of 4 float
        K1..K4 [1/s].

    Notes
    -----
    The reference is a pair ``(th1d, th2d)`` [rad] (a scalar is used for both joints).
    """

    name = "flatness"

    def __init__(self, params: Arm2Params | None = None, cycle_s: float = 1e-3,
                 gains: tuple[float, ...] = GAINS):
        super().__init__(cycle_s)
        self.params = params or Arm2Params()
        if len(gains) != 4 or min(gains) <= 0:
            raise ConfigError(f"gains must be four numbers > 0, got {gains}")
        self.K1, self.K2, self.K3, self.K4 = (float(k) for k in gains)
        self.setpoints = [smooth_reference_derivatives(2, cycle_s) for _ in range(2)]
        self.pressure_targets = [PolynomialDerivatives(1, cycle_s) for _ in range(2)]
        self.spool_targets = [PolynomialDerivatives(1, cycle_s) for _ in range(2)]
        self.reset()

    def reset(self) -> None:
        """Forget the sampled histories."""
        for history in (*self.setpoints, *self.pressure_targets, *self.spool_targets):
            history.reset()
        self.last: dict[str, np.ndarray] = {}

    def step(self, signals: dict[str, float], reference: float | tuple[float, float]) -> dict[str, float]:
        p = self.params
        th = np.array([signals["Joint1Angle"], signals["Joint2Angle"]])
        w = np.array([signals["Joint1Velocity"], signals["Joint2Velocity"]])
        pl = np.array([signals["Joint1LoadPressure"], signals["Joint2LoadPressure"]]) * PA_PER_BAR
        xv = np.array([signals["Joint1SpoolPosition"], signals["Joint2SpoolPosition"]]) * p.Ksv
        targets = np.broadcast_to(np.asarray(reference, dtype=float), (2,))
        thd, dthd, ddthd = np.array([h.update(r) for h, r in zip(self.setpoints, targets, strict=False)]).T
        w_star = dthd - self.K1 * (th - thd)
        dw_star = ddthd - self.K1 * (w - dthd)
        m11, m12, m22 = mass_matrix(th[1], p)
        accel = dw_star - self.K2 * (w - w_star)
        bias = bias_torques(th[0], w[0], th[1], w[1], p)
        torque = np.array([m11 * accel[0] + m12 * accel[1], m12 * accel[0] + m22 * accel[1]]) + bias
        displacement = np.array([p.Dr1, p.Dr2])
        stiffness = 4.0 * p.be / np.array([p.Vt1, p.Vt2])
        pl_star = torque / displacement
        commands = {}
        for i, name in enumerate(COMMAND_SIGNALS):
            _, dpl_star = self.pressure_targets[i].update(pl_star[i])
            f3 = -stiffness[i] * (displacement[i] * w[i] + p.Ctl * pl[i])
            needed = dpl_star - f3 - self.K3 * (pl[i] - pl_star[i])
            drop = max(p.Ps - math.copysign(1.0, needed) * pl[i], MIN_DROP * p.Ps)
            g3 = stiffness[i] * p.Cd * p.w * orifice_root(drop, p.dp_lam) / math.sqrt(p.rho)
            xv_star = needed / g3
            _, dxv_star = self.spool_targets[i].update(xv_star)
            u = (dxv_star + xv[i] / p.Tsv - self.K4 * (xv[i] - xv_star)) * p.Tsv / p.Ksv
            commands[name] = min(max(float(u), -100.0), 100.0)
        self.last = {"pl_star": pl_star}
        return commands
