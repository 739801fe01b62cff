"""Robust-stability checks over the operating points of the design set.

The operating points are those of :func:`~hydrahil.tuning.sampled_design.operating_points`:
the 162-point grid x stroke positions (0, 0.1 m, L/2) x loaded flow gain (extending,
retracting), 864 points for Table 1.

Continuous time (the book's setting): the printed law
``x_v = -K2 int(r - x_p) - K1 [x_p, v_p, P_L]`` closes the linearised plant into

    p(s) = s^4 + a1 s^3 + a2 s^2 + a3 s + a4,   b = c Kq (flow gain as loaded)
    a1 = (d + m g) / m,                          g = b k3 + c Cl (leakage Cl)
    a2 = (k + d g + c A^2 + A b k2) / m
    a3 = (k g + A b k1) / m
    a4 = -A b K2 / m

affine in ``f = [k1, k2, k3, K2]``. ``a4 > 0`` needs ``K2 < 0``, so the printed
negative K2 is the stable reading of the printed sign convention. Numbers:

* Eq. (39) as printed: Hurwitz at all 864 points; largest real part -0.163 rad/s, a
  pair at -0.163 +- 8.4j rad/s (Ps 18.6 MPa, m 13.4 kg, d 200 N s/m, beta 345 MPa,
  k 1 kN/m; nearly the same at every position). Fastest pole -1.48e6 rad/s at the
  nominal point, x0 = 0: the pressure gain k3 = 8.88e-8 m/Pa through the valve flow
  gain and the oil stiffness, ``-c Kq k3``.
* Eq. (35) as printed: not Hurwitz at 36 of 864 points, all with k = 1 kN/m,
  m = 13.4 kg, d = 200 N s/m: a pair at +0.086 +- 8.8j rad/s.
* K2 with its sign flipped: unstable at every point (a real pole at +0.23 rad/s or
  more; +0.46 rad/s at the nominal point).
* Sampled at 1 ms (forward-Euler integral), the printed law is unstable at every point:
  spectral radius 12-46 with one cycle of delay, 145-2140 without. ``T`` times the
  1.5e6 rad/s pole is three decades beyond what a sampled loop tolerates.

Sampled with delay: spectral radius per point of the closed loop of
:mod:`hydrahil.tuning.sampled_design`.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from hydrahil.plants.valve_cylinder import ValveCylinderParams, linearised_matrices
from hydrahil.tuning.sampled_design import OperatingPoint, SampledPIGains, operating_points, spectral_radii


@dataclass(frozen=True)
class ContinuousRobustness:
    """Continuous-time check of the printed law over the operating points.

    Attributes
    ----------
    stable : bool
        Hurwitz at every point.
    worst_point : dict
        :meth:`OperatingPoint.describe` of the point with the largest real part.
    worst_real_part : float
        Largest closed-loop pole real part over all points [rad/s].
    points : list of OperatingPoint
        The points checked (:func:`operating_points`).
    real_parts : ndarray
        Largest real part per point [rad/s].
    """

    stable: bool
    worst_point: dict
    worst_real_part: float
    points: list = field(repr=False)
    real_parts: np.ndarray = field(repr=False)


@dataclass(frozen=True)
class SampledRobustness:
    """Sampled-data check over the operating points.

    Attributes
    ----------
    stable : bool
        Spectral radius below 1 at every point.
    worst_point : dict
        :meth:`OperatingPoint.describe` of the point with the largest radius.
    worst_radius : float
        Largest spectral radius [-].
    points : list of OperatingPoint
        The points checked (:func:`operating_points`).
    radii : ndarray
        Spectral radius per point [-].
    """

    stable: bool
    worst_point: dict
    worst_radius: float
    points: list = field(repr=False)
    radii: np.ndarray = field(repr=False)


def printed_closed_loop_matrix(point: OperatingPoint, k1: Sequence[float], k2: float) -> np.ndarray:
    """State matrix of the printed law's closed loop, states ``[x, v, P_L, int(r - x)]``."""
    a, b = linearised_matrices(point.params, point.x0)
    b = b * point.flow_scale
    state_gains = np.asarray(k1, dtype=float)
    acl = np.zeros((4, 4))
    acl[:3, :3] = a - b @ state_gains[None, :]
    acl[:3, 3] = -b[:, 0] * k2
    acl[3, 0] = -1.0
    return acl


def printed_characteristic_polynomial(point: OperatingPoint, k1: Sequence[float], k2: float) -> np.ndarray:
    """Coefficients ``[1, a1, a2, a3, a4]`` of the printed law's closed loop.

    Parameters
    ----------
    point : OperatingPoint
        Linearisation point.
    k1 : array_like
        ``K1`` on ``[x_p, v_p, P_L]`` [m/m, m s/m, m/Pa].
    k2 : float
        ``K2`` [1/s], multiplying ``int(r - x_p)``.
    """
    p = point.params
    a, b = linearised_matrices(p, point.x0)
    c_area = -a[2, 1]                          # c A
    gain = b[2, 0] * point.flow_scale          # c Kq
    f1, f2, f3 = np.asarray(k1, dtype=float)
    pole = gain * f3 - a[2, 2]                 # pressure feedback plus leakage, c (Kq k3 + Cl)
    return np.array([
        1.0,
        (p.d + p.m * pole) / p.m,
        (p.k + p.d * pole + p.A * c_area + p.A * gain * f2) / p.m,
        (p.k * pole + p.A * gain * f1) / p.m,
        -p.A * gain * k2 / p.m,
    ])


def hurwitz(coefficients: ArrayLike) -> bool:
    """Routh-Hurwitz test: all roots of the polynomial in the open left half-plane."""
    c = np.asarray(coefficients, dtype=float)
    c = c / c[0]
    if np.any(c <= 0.0):
        return False
    width = (len(c) + 1) // 2
    upper = np.pad(c[0::2], (0, width - len(c[0::2])))
    lower = np.pad(c[1::2], (0, width - len(c[1::2])))
    for _ in range(len(c) - 2):
        if lower[0] <= 0.0:
            return False
        new = np.zeros(width)
        new[:-1] = (lower[0] * upper[1:] - upper[0] * lower[1:]) / lower[0]
        upper, lower = lower, new
    return bool(lower[0] > 0.0)


def printed_sampled_gains(k1: Sequence[float], k2: float, cycle_s: float) -> SampledPIGains:
    """The printed law in the sampled-design form (reference through the integral only)."""
    f1, f2, f3 = (float(v) for v in k1)
    return SampledPIGains(kr=0.0, kx=f1, kv=f2, kp=f3, ki=-float(k2), ku=0.0, cycle_s=cycle_s)


def continuous_robustness(k1: Sequence[float], k2: float, params: ValveCylinderParams | None = None,
                          positions: Sequence[float] | None = None) -> ContinuousRobustness:
    """Hurwitz check of the printed law at every operating point.

    Parameters
    ----------
    k1, k2 :
        Printed gains (see :func:`printed_characteristic_polynomial`).
    params : ValveCylinderParams, optional
        Nominal plant defining the grid.
    positions : sequence of float, optional
        Linearisation positions [m]; :func:`~hydrahil.tuning.sampled_design.design_positions`
        by default.
    """
    points = operating_points(params, positions)
    coefficients = [printed_characteristic_polynomial(point, k1, k2) for point in points]
    real = np.array([np.roots(c).real.max() for c in coefficients])
    stable = all(hurwitz(c) for c in coefficients)
    worst = int(np.argmax(real))
    return ContinuousRobustness(stable, points[worst].describe(), float(real[worst]), points, real)


def sampled_robustness(gains: SampledPIGains, params: ValveCylinderParams | None = None,
                       positions: Sequence[float] | None = None, delay_cycles: int = 1) -> SampledRobustness:
    """Spectral radius of the sampled loop at every operating point.

    Parameters
    ----------
    gains : SampledPIGains
        Law gains, with the cycle they run at.
    params : ValveCylinderParams, optional
        Nominal plant defining the grid.
    positions : sequence of float, optional
        Linearisation positions [m]; :func:`~hydrahil.tuning.sampled_design.design_positions`
        by default.
    delay_cycles : int
        Transport delay in cycles.
    """
    points = operating_points(params, positions)
    radii = spectral_radii(points, gains, delay_cycles)
    worst = int(np.argmax(radii))
    return SampledRobustness(bool(radii.max() < 1.0), points[worst].describe(),
                             float(radii[worst]), points, radii)
