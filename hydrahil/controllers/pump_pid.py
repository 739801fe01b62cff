"""PID baseline of the pump-controlled cylinder (book chapter 4) with the printed gains.

``u = KP e + KI int(e) + KD de/dt`` with ``e = xd - x`` [m] and ``u`` the driver input
[V], clipped at +-u_max and sent as the motor speed setpoint ``u Kdr`` [rpm]. Units:
KP [V/m], KI [V/(m s)], KD [V s/m]. Read this way, the printed KP = 6000 gives a
position-loop gain ``KP etaV D Kdr / A1`` of about 46 1/s on the default plant; with
the plant's viscous friction (b1 = 1.5e4 N s/m, damping ratio about 0.17 at the
430 rad/s hydraulic resonance) that loop is stable, so the printed numbers serve
unchanged. With b1 = 2000 N s/m the same gains drive a limit cycle between the motor
speed limits. ``de/dt`` is ``d xd/dt - v`` with the measured velocity; the reference
derivative comes from :mod:`hydrahil.controllers.reference_derivatives`. The integral
is frozen while the output is clipped and the error drives it further out
(conditional integration).
"""
from __future__ import annotations

from hydrahil.controllers.base import ControlLaw
from hydrahil.controllers.smooth_references import smooth_reference_derivatives
from hydrahil.plants.pump_cylinder import PumpCylinderParams, driver_rpm

PRINTED_GAINS = {"KP": 6000.0, "KI": 20.0, "KD": 50.0}


class PumpPID(ControlLaw):
    """Printed PID on position, output as motor speed setpoint.

    Parameters
    ----------
    params : PumpCylinderParams, optional
        Nominal plant: ``Kdr`` [rad/s/V] and ``u_max`` [V] scale the output.
    cycle_s : float
        Controller cycle [s].
    KP, KI, KD : float
        Gains [V/m, V/(m s), V s/m]; the printed ones by default.
    """

    name = "pid"
    signals_used = ("PistonPosition", "PistonVelocity")

    def __init__(self, params: PumpCylinderParams | None = None, cycle_s: float = 1e-3,
                 KP: float = PRINTED_GAINS["KP"], KI: float = PRINTED_GAINS["KI"],
                 KD: float = PRINTED_GAINS["KD"]):
        super().__init__(cycle_s)
        self.params = params or PumpCylinderParams()
        self.KP, self.KI, self.KD = float(KP), float(KI), float(KD)
        self.reference_rates = smooth_reference_derivatives(1, cycle_s)
        self.reset()

    def reset(self) -> None:
        """Zero the integral and forget the reference history."""
        self.integral = 0.0
        self.reference_rates.reset()

    def step(self, signals: dict[str, float], reference: float) -> dict[str, float]:
        xd, dxd = self.reference_rates.update(reference)
        error = xd - signals["PistonPosition"]
        u = self.KP * error + self.KI * self.integral + self.KD * (dxd - signals["PistonVelocity"])
        limit = self.params.u_max
        drives_out = (u > limit and error > 0.0) or (u < -limit and error < 0.0)
        if not drives_out:
            self.integral += self.cycle_s * error
        return {"MotorSpeedCommand": driver_rpm(u, self.params)}
