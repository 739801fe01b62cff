"""PID position law for the identified model (book chapter 3), printed PSO gains.

``u = kp e + ki int(e) + kd de`` [V] with ``e = r - x_p`` in mm: the book's
transfer function and gains are per millimetre (see :mod:`hydrahil.plants.identified`),
so the law converts the metres of the bus. ``de = r' - v`` uses the measured velocity
and the reference derivative (:mod:`hydrahil.controllers.reference_derivatives`).

Two additions for the deployment path, both inactive in the book's setting:

* the state is predicted over the transport delay (:mod:`hydrahil.controllers.delay_compensated`);
  without it the printed gains are unstable over CAN at 1 kHz;
* conditional integration: the integral is frozen in a cycle whose command is clipped
  at the input range on the side the error drives it (large steps only; the book's
  trajectories never saturate the valve).
"""
from __future__ import annotations

from typing import ClassVar

import numpy as np

from hydrahil.controllers.delay_compensated import DelayCompensatedLaw
from hydrahil.plants import identified
from hydrahil.plants.identified import BOOK_POSITION_UNIT_M, IdentifiedParams

#: Printed PSO gains (chapter 3, Table 2): kp [V/mm], ki [V/(mm s)], kd [V s/mm].
PRINTED_GAINS = {"kp": 20.57, "ki": 15.07, "kd": 2.22}


class PID(DelayCompensatedLaw):
    """PID on the position error in mm.

    Parameters
    ----------
    kp, ki, kd : float
        Gains [V/mm, V/(mm s), V s/mm]; the book's by default.
    params, cycle_s, delay_cycles, reference_bandwidth :
        As :class:`~hydrahil.controllers.delay_compensated.DelayCompensatedLaw`
        (``params``: the identified model, the book's by default).
    """

    name = "pid"
    gain_box: ClassVar[dict[str, tuple[float, float]]] = {"kp": (0.0, 50.0), "ki": (0.0, 50.0), "kd": (0.0, 5.0)}
    reference_order = 1
    plant_model = identified

    def __init__(self, params: IdentifiedParams | None = None, cycle_s: float = 1e-3,
                 kp: float = PRINTED_GAINS["kp"], ki: float = PRINTED_GAINS["ki"],
                 kd: float = PRINTED_GAINS["kd"], delay_cycles: int = 1,
                 reference_bandwidth: float | None = None):
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        super().__init__(params or IdentifiedParams(), cycle_s, delay_cycles, reference_bandwidth)

    def reset(self) -> None:
        """Zero the integral."""
        super().reset()
        self.integral = 0.0

    def control(self, state: list[float], refs: np.ndarray) -> float:
        scale = 1.0 / BOOK_POSITION_UNIT_M
        error = (refs[0] - state[0]) * scale
        rate = (refs[1] - state[1]) * scale
        u = self.kp * error + self.ki * self.integral + self.kd * rate
        limit = self.params.u_max
        drives_out = (u > limit and error > 0.0) or (u < -limit and error < 0.0)
        if not drives_out:
            self.integral += self.cycle_s * error
        return u
