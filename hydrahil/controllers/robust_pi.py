"""Robust integral state feedback for the valve cylinder (book chapter 1).

Two laws over the same CAN signals, both returning ``{"ValveCommand": percent}``
with ``percent = 100 x_v / xv_max`` clipped at +-100 %:

* :class:`RobustPIPrinted`: the book's continuous law with its printed gains, run at
  the controller cycle with a forward-Euler integral. Eq. (39) is robustly stable in
  continuous time only, and Eq. (35) not even there at every grid point (see
  :mod:`hydrahil.tuning.robustness`); kept as the book baseline.
* :class:`RobustPI` (the project default): gains designed for the sampled loop with
  one cycle of transport delay (:func:`hydrahil.tuning.sampled_design.design_robust_pi`),
  no pressure feedback, integral with conditional-integration anti-windup.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hydrahil.controllers.base import ControlLaw, GainSpace
from hydrahil.errors import ConfigError
from hydrahil.jit import jitable, larger, smaller
from hydrahil.plants.valve_cylinder import ValveCylinderParams
from hydrahil.tuning.design_cache import cached_gains
from hydrahil.tuning.sampled_design import SampledPIGains

#: Printed gains ``(K1, K2)``: K1 on ``[x_p, v_p, P_L]`` [m/m, m s/m, m/Pa], K2 [1/s].
PRINTED_GAINS = {
    "eq35": ((4.43951e-5, 6.65927e-6, 8.87902e-8), -2.21976),
    "eq39": ((4.43952e-5, 6.65927e-6, 8.87902e-8), -1.9402),
}

PA_PER_BAR = 1e5
#: The printed gains the searches scale: ``x = [k1, k2, k3, K2]`` multiplies these.
SEARCHED_FROM = "eq35"


def gains_from_multipliers(multipliers: Sequence[float] | np.ndarray) -> tuple[tuple[float, ...], float]:
    """``(K1, K2)`` for the multipliers of Eq. (35)'s ``[k1, k2, k3, K2]``."""
    k1, k2 = PRINTED_GAINS[SEARCHED_FROM]
    m = np.asarray(multipliers, dtype=float)
    return tuple(float(v) for v in np.asarray(k1) * m[:3]), float(k2 * m[3])


def multipliers_of(k1: Sequence[float] | np.ndarray, k2: float) -> np.ndarray:
    """Inverse of :func:`gains_from_multipliers`."""
    b1, b2 = PRINTED_GAINS[SEARCHED_FROM]
    return np.append(np.asarray(k1, dtype=float) / np.asarray(b1), k2 / b2)


def _load_pressure(signals: dict[str, float]) -> float:
    """P_L [Pa] from the load pressure [bar] where the signals carry one (a CiA 408 valve's
    0x6381), else from the chamber pressures [bar]."""
    if "LoadPressure" in signals:
        return signals["LoadPressure"] * PA_PER_BAR
    return (signals["PressureA"] - signals["PressureB"]) * PA_PER_BAR


@jitable(inline=True)
def printed_pi_step(r: float, x: float, v: float, p_load: float, integral: float, k1_x: float, k1_v: float,
                    k1_p: float, k2: float, cycle_s: float, xv_max: float) -> tuple[float, float]:
    """One step of :class:`RobustPIPrinted` (and of the compiled loop, :mod:`hydrahil.sim.compiled`).

    ``r``, ``x`` [m], ``v`` [m/s], ``p_load`` [Pa]; ``integral`` of ``r - x`` [m s]; gains
    ``K1 = (k1_x, k1_v, k1_p)`` [m/m, m s/m, m/Pa] and ``k2`` [1/s]; cycle [s]; rated
    opening ``xv_max`` [m]. Returns the command [%] clipped at +-100 and the next integral.
    """
    xv = -k2 * integral - (k1_x * x + k1_v * v + k1_p * p_load)
    integral += cycle_s * (r - x)
    return smaller(larger(100.0 * xv / xv_max, -100.0), 100.0), integral


@jitable(inline=True)
def robust_pi_step(r: float, x: float, v: float, p_load: float, integral: float, previous: float,
                   kr: float, kx: float, kv: float, kp: float, ki: float, ku: float, anti_windup: bool,
                   cycle_s: float, xv_max: float) -> tuple[float, float, float]:
    """One step of :class:`RobustPI` (and of the compiled loop, :mod:`hydrahil.sim.compiled`).

    ``r``, ``x`` [m], ``v`` [m/s], ``p_load`` [Pa] (read only when ``kp``); ``integral`` [m s];
    ``previous`` command after saturation [m]; gains as :class:`RobustPI`'s; cycle [s]; rated
    opening ``xv_max`` [m]. Returns the command [%], the next integral and the saturated
    command [m].
    """
    error = r - x
    u = kr * r - kx * x + ki * integral - kv * v - ku * previous
    if kp:
        u -= kp * p_load
    clipped = smaller(larger(u, -xv_max), xv_max)
    drives_out = (u > xv_max and ki * error > 0.0) or (u < -xv_max and ki * error < 0.0)
    if not (anti_windup and drives_out):
        integral += cycle_s * error
    return 100.0 * clipped / xv_max, integral, clipped


class RobustPIPrinted(ControlLaw):
    """``x_v = -K2 int(r - x_p) - K1 [x_p, v_p, P_L]`` with the book's gains.

    Parameters
    ----------
    params : ValveCylinderParams, optional
        Plant parameters; ``xv_max`` [m] scales the command to percent.
    cycle_s : float
        Controller cycle [s].
    gains : str
        ``"eq39"`` (default) or ``"eq35"``.

    Attributes
    ----------
    equation : str
        Which printed gains are used.
    K1 : ndarray
        State gains [m/m, m s/m, m/Pa].
    K2 : float
        Integral gain [1/s].
    """

    name = "robust-pi-printed"
    signals_used = ("PistonPosition", "PistonVelocity", "LoadPressure")
    printed_gain_sets = tuple(PRINTED_GAINS)

    @classmethod
    def gain_space(cls) -> GainSpace:
        """Multipliers of Eq. (35)'s ``[k1, k2, k3, K2]``, half to twice (box not given)."""
        printed = {eq: tuple(float(m) for m in multipliers_of(*gains)) for eq, gains in PRINTED_GAINS.items()}
        return GainSpace(("k1", "k2", "k3", "K2"), (0.5,) * 4, (2.0,) * 4, printed)

    def __init__(self, params: ValveCylinderParams | None = None, cycle_s: float = 1e-3,
                 gains: str = "eq39"):
        super().__init__(cycle_s)
        if gains not in PRINTED_GAINS:
            raise ConfigError(f"unknown printed gains {gains!r}; choose one of "
                              f"{', '.join(sorted(PRINTED_GAINS))}")
        self.params = params or ValveCylinderParams()
        self.equation = gains
        k1, self.K2 = PRINTED_GAINS[gains]
        self.K1 = np.array(k1)
        self.reset()

    def reset(self) -> None:
        """Zero the integral."""
        self.integral = 0.0

    def step(self, signals: dict[str, float], reference: float) -> dict[str, float]:
        k1 = self.K1
        percent, self.integral = printed_pi_step(reference, signals["PistonPosition"], signals["PistonVelocity"],
                                                 _load_pressure(signals), self.integral, k1[0], k1[1], k1[2],
                                                 self.K2, self.cycle_s, self.params.xv_max)
        return {"ValveCommand": percent}


class RobustPI(ControlLaw):
    """Sampled-data integral feedback designed for one cycle of delay (project default).

    ``u_k = kr r_k - kx x_k + ki xi_k - kv v_k - kp P_L,k - ku u_{k-1}`` with
    ``xi_{k+1} = xi_k + T (r_k - x_k)``; ``u`` is the spool command [m] and
    ``u_{k-1}`` the previous command after saturation. The default design has
    ``kp = 0``: pressure is not fed back, so only position and velocity are needed and
    pressure-sensor quantisation (0.01 bar per chamber) does not enter the loop.

    Anti-windup by conditional integration: ``xi`` is frozen in a cycle whose
    unclipped command lies beyond the rated opening on the side the error drives it.

    Parameters
    ----------
    params : ValveCylinderParams, optional
        Nominal plant for the design; ``xv_max`` [m] scales the command.
    cycle_s : float
        Controller cycle [s]; the design is computed once per cycle and parameter set
        and cached on disk (:mod:`hydrahil.tuning.design_cache`).
    anti_windup : bool
        Conditional integration on (default) or off.
    gains : SampledPIGains, optional
        Use these gains instead of the design.

    Attributes
    ----------
    kr, kx, kv, kp, ki, ku : float
        Gains [m/m, m/m, m s/m, m/Pa, m/(m s), -].
    """

    name = "robust-pi"
    signals_used = ("PistonPosition", "PistonVelocity")

    def __init__(self, params: ValveCylinderParams | None = None, cycle_s: float = 1e-3,
                 anti_windup: bool = True, gains: SampledPIGains | None = None):
        super().__init__(cycle_s)
        self.params = params or ValveCylinderParams()
        if isinstance(gains, str):
            raise ConfigError(f"printed gain set {gains!r} belongs to robust-pi-printed; "
                              "robust-pi designs its gains for the cycle")
        if gains is None:
            gains = cached_gains(self.params, self.cycle_s)
        self.gains = gains
        self.kr, self.kx, self.kv = gains.kr, gains.kx, gains.kv
        self.kp, self.ki, self.ku = gains.kp, gains.ki, gains.ku
        self.anti_windup = anti_windup
        self.reset()

    def reset(self) -> None:
        """Zero the integral and the previous command."""
        self.integral = 0.0
        self.previous = 0.0

    def step(self, signals: dict[str, float], reference: float) -> dict[str, float]:
        percent, self.integral, self.previous = robust_pi_step(
            reference, signals["PistonPosition"], signals["PistonVelocity"],
            _load_pressure(signals) if self.kp else 0.0, self.integral, self.previous,
            self.kr, self.kx, self.kv, self.kp, self.ki, self.ku, self.anti_windup, self.cycle_s, self.params.xv_max)
        return {"ValveCommand": percent}
