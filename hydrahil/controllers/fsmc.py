"""Fuzzy sliding-mode law for the identified model (book chapter 3), printed PSO gains.

With ``e = r - x_p`` in mm (the book's unit, see :mod:`hydrahil.plants.identified`):

    s = lam^2 e + 2 lam e' + e''
    u = (lam^2 e' + 2 lam e'' + r''' + a2 x'' + a3 x' + eps fuzz(s) + k s) / a1

which makes ``s' = -eps fuzz(s) - k s`` on the model (exponential reaching law with
:class:`~hydrahil.controllers.fuzzy_sign.FuzzySign` for sign(s)); on the surface the
error decays with a double pole at ``-lam``. Velocity and acceleration come from the
bus, the reference derivatives from :mod:`hydrahil.controllers.reference_derivatives`,
and the state is predicted over the transport delay
(:mod:`hydrahil.controllers.delay_compensated`).

The width of the fuzzy input sets is not given: ``s_scale`` = 100 mm/s^2 by default,
lam^2 times 1.5 um, just above the 1 um position resolution of the bus, so that the
fuzzy sign does not chatter on quantisation.
"""
from __future__ import annotations

from typing import ClassVar

import numpy as np

from hydrahil.controllers.delay_compensated import DelayCompensatedLaw
from hydrahil.controllers.fuzzy_sign import FuzzySign
from hydrahil.plants import identified
from hydrahil.plants.identified import BOOK_POSITION_UNIT_M, IdentifiedParams

#: Printed PSO gains (chapter 3, Table 2): lam [1/s], eps [mm/s^3], k [1/s].
PRINTED_GAINS = {"lam": 259.30, "eps": 3.08, "k": 10.97}
#: Half-width of the fuzzy input universe [mm/s^2] (not given).
S_SCALE = 100.0


class FSMC(DelayCompensatedLaw):
    """Fuzzy sliding-mode control on the position error in mm.

    Parameters
    ----------
    lam, eps, k : float
        Surface gain [1/s], fuzzy reaching gain [mm/s^3], proportional reaching gain [1/s].
    s_scale : float
        Where the fuzzy sign saturates [mm/s^2].
    params, cycle_s, delay_cycles, reference_bandwidth :
        As :class:`~hydrahil.controllers.delay_compensated.DelayCompensatedLaw`
        (``params``: the law's model a1, a2, a3 and the input range, the book's by default).
    """

    name = "fsmc"
    gain_box: ClassVar[dict[str, tuple[float, float]]] = {"lam": (10.0, 500.0), "eps": (0.0, 10.0), "k": (0.0, 50.0)}
    reference_order = 3
    plant_model = identified

    def __init__(self, params: IdentifiedParams | None = None, cycle_s: float = 1e-3,
                 lam: float = PRINTED_GAINS["lam"], eps: float = PRINTED_GAINS["eps"],
                 k: float = PRINTED_GAINS["k"], s_scale: float = S_SCALE, delay_cycles: int = 1,
                 reference_bandwidth: float | None = None):
        self.lam, self.eps, self.k = float(lam), float(eps), float(k)
        self.fuzz = FuzzySign(s_scale)
        super().__init__(params or IdentifiedParams(), cycle_s, delay_cycles, reference_bandwidth)

    def surface(self, state: list[float], refs: np.ndarray) -> float:
        """Sliding variable ``s`` [mm/s^2]."""
        scale = 1.0 / BOOK_POSITION_UNIT_M
        e, de, d2e = ((refs[i] - state[i]) * scale for i in range(3))
        return self.lam ** 2 * e + 2.0 * self.lam * de + d2e

    def control(self, state: list[float], refs: np.ndarray) -> float:
        p = self.params
        scale = 1.0 / BOOK_POSITION_UNIT_M
        _, v, a = (value * scale for value in state)
        de = refs[1] * scale - v
        d2e = refs[2] * scale - a
        s = self.surface(state, refs)
        a1 = p.a1 * scale
        return (self.lam ** 2 * de + 2.0 * self.lam * d2e + refs[3] * scale + p.a2 * a + p.a3 * v
                + self.eps * self.fuzz(s) + self.k * s) / a1
