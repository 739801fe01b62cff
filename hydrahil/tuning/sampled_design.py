"""Sampled-data integral feedback for the valve cylinder, designed for one cycle of delay.

Why a sampled design
--------------------
The valve-controlled cylinder is an integrator (critical-centre valve, no leakage) in
series with a lightly damped hydraulic resonance: oil-column stiffness against the load
mass, ``w_h = sqrt(c A**2 / m + k / m)`` with ``c = beta (A L + 2 V0) / (V1 V2)``, is
about 290-720 rad/s over the box and the stroke (highest at the stroke ends, where one
chamber is small, lowest at mid-stroke; 557 rad/s nominal at x = 0), damped by the
viscous term only (``zeta`` 0.01-0.04). At a 1 ms cycle ``w_h T`` is 0.3-0.7 rad and
one cycle of delay costs up to 40 deg there. The book's gains make the valve a pressure source with a
closed-loop pole near 1.5e6 rad/s (see :mod:`hydrahil.tuning.robustness`), which no
sampled loop can follow; the deployable law is designed on the discrete model itself.

Loop model
----------
Per operating point the linearised plant (states ``x, v, P_L``, spool input) is
discretised with a zero-order hold at the cycle ``T``. The command computed from the
samples at ``t_k`` acts during ``[t_{k+d}, t_{k+d+1})``. Loop state
``z_k = [x, v, P_L, xi, u_{k-1}, ..., u_{k-max(d,1)}]``, forward-Euler integral
``xi_{k+1} = xi_k + T (r_k - x_k)``, law

    u_k = kr r_k - kx x_k + ki xi_k - kv v_k - kp P_L,k - ku u_{k-1}

``ku`` acts on the controller's own previous command (exactly known in the ECU); the
designs come out with ``ku`` near -0.8, a first-order roll-off of the command that keeps
the resonance from being excited across the delay. ``kr`` < ``kx`` weights the
reference into the proportional path less than the measurement, which removes the
overshoot that error feedback with an integrator would give. ``kp`` is 0 by default:
letting the design use pressure feedback did not lower the worst-case ITSE (1 ms:
9.3e-6 with it, 7.5e-6 without), and without it the law needs no pressure sensors and
no 0.01 bar quantisation enters the loop.

Operating points
----------------
``linearised_matrices`` linearises at ``P_L = 0``. At rest at ``x0`` the spring needs
``P_L0 = (k x0 + F0) / A``, which leaves ``Ps -+ P_L0`` across the metering edges: the
flow gain is scaled by ``sqrt(1 -+ P_L0 / Ps)`` (extending / retracting). On a 13.8 MPa
supply with k = 60 kN/m this is 0.56 at the end of the 0.1 m step; a design that
ignores it overshoots by up to 4 % there. The operating points are the 162-point grid
x stroke positions ``x0`` = 0 (start of the step, stiffest oil column), 0.1 m (its end)
and ``L/2`` (softest) x both flow-gain factors, leaving out positions the supply cannot
hold (stiff spring far out on a low supply).

Design
------
Minimise the worst-case ITSE of the linear response to the design step (0.1 m) over
the points on the step's stroke (x0 in [0, step]), subject to

- every mode decaying at ``min_decay`` 1/s or faster at every point, i.e. spectral
  radius at most ``exp(-min_decay T)`` (robust stability with margin);
- stability with margin also with two cycles of delay (a late frame on the bus);
- no more than the rated spool opening and no more than ``max_overshoot`` in the linear
  step response at the points on the step's stroke: the design step is taken without
  saturating the valve.

The start is a discrete LQR (``solve_discrete_are``, heavy spool weight, no pressure
feedback) on the nominal plant at mid-stroke: slow but stable everywhere. SLSQP on the
epigraph form (minimise ``t`` with ``log ITSE_i <= t``) refines it, with a Nelder-Mead
pass on a penalised cost when SLSQP stalls. The points are handled as an active set:
the optimiser sees the worst points found so far and the whole set is rechecked after
each pass. If the targets cannot all be met (cycles of 5 ms and more) the decay target
is relaxed by ``RELAX_FACTOR`` and the design repeated.

Spectral radius, ITSE, peak command and overshoot all come from one eigendecomposition
of the closed loop per point: with ``e_k = sum_i a_i lam_i**k``,
``sum_k k e_k**2 = sum_ij a_i a_j mu_ij / (1 - mu_ij)**2``, ``mu_ij = lam_i lam_j``.

Results (Table 1 box, rated opening 1 mm): all targets met at 0.5, 1 and 2 ms
(worst radius ``exp(-10 T)``); at 5 and 10 ms the decay target drops to 7 and 4.9 1/s.
"""
from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from scipy.optimize import minimize

from hydrahil.errors import ConfigError
from hydrahil.plants.valve_cylinder import UNCERTAINTY_BOX, ValveCylinderParams, linearised_matrices, uncertainty_grid

#: Linear response horizon for the peak spool command and the overshoot [s].
PEAK_HORIZON_S = 0.5
#: Active-set passes of the design before giving up.
MAX_PASSES = 8
#: Bound on the scaled gains searched by the design [-].
THETA_BOUND = 100.0
#: Stand-in for log(ITSE) of an unstable point.
LOG_ITSE_CAP = 10.0
#: Overshoot (fraction of the step) that weighs like the whole rated spool opening.
OVERSHOOT_SCALE = 0.1
#: Tries with a relaxed decay target when the targets cannot all be met.
RELAX_ATTEMPTS = 4
RELAX_FACTOR = 0.7
#: Constraint slack accepted as met (scaled units).
TOLERANCE = 1e-6


@dataclass(frozen=True)
class SampledPIGains:
    """Gains of ``u = kr r - kx x + ki xi - kv v - kp P_L - ku u_prev``, ``u`` spool [m].

    Attributes
    ----------
    kr : float
        Reference gain [m/m] (``kr = kx`` is plain error feedback).
    kx : float
        Position gain [m/m].
    kv : float
        Velocity gain [m s/m].
    kp : float
        Load-pressure gain [m/Pa].
    ki : float
        Integral gain on ``r - x`` [m/(m s)].
    ku : float
        Gain on the previous command [-].
    cycle_s : float
        Cycle the gains were designed for [s].
    """

    kr: float
    kx: float
    kv: float
    kp: float
    ki: float
    ku: float
    cycle_s: float

    def feedback_row(self) -> np.ndarray:
        """Row ``K`` of ``u = -K z + kr r`` for ``z = [x, v, P_L, xi, u_prev]``."""
        return np.array([self.kx, self.kv, self.kp, -self.ki, self.ku])


@dataclass(frozen=True)
class DesignReport:
    """Outcome of :func:`design_robust_pi` over the design set.

    Radii cover every operating point; ITSE, peak and overshoot the points on the
    design step's stroke.

    Attributes
    ----------
    gains : SampledPIGains
        Designed gains.
    worst_radius : float
        Largest closed-loop spectral radius, one cycle of delay [-].
    worst_radius_two_cycles : float
        Largest spectral radius with two cycles of delay [-].
    worst_itse : float
        Largest linear ITSE for the design step [m^2 s^2].
    worst_peak : float
        Largest spool command of the linear step response [m].
    worst_overshoot : float
        Largest overshoot of the linear step response, fraction of the step [-].
    min_decay : float
        Decay-rate target that was met together with the other targets [1/s];
        0 when none of the tried ones was.
    """

    gains: SampledPIGains
    worst_radius: float
    worst_radius_two_cycles: float
    worst_itse: float
    worst_peak: float
    worst_overshoot: float
    min_decay: float


def design_positions(params: ValveCylinderParams, step: float = 0.1) -> tuple[float, ...]:
    """Stroke positions of the design set [m]: start and end of the design step, mid-stroke."""
    return (0.0, min(step, params.L), params.L / 2.0)


def flow_gain_factors(params: ValveCylinderParams, x0: float) -> tuple[float, float]:
    """Valve flow gain at rest at ``x0`` relative to the unloaded one, (extending, retracting).

    The load pressure that holds the piston, ``P_L0 = (k x0 + F0) / A``, leaves
    ``Ps - P_L0`` across the metering edges when extending and ``Ps + P_L0`` when
    retracting; the gain scales with the square root of that.
    """
    ratio = (params.k * x0 + params.F0) / params.A / params.Ps
    return math.sqrt(max(1.0 - ratio, 0.0)), math.sqrt(max(1.0 + ratio, 0.0))


def holds(params: ValveCylinderParams, x0: float) -> bool:
    """Whether the supply pressure can hold the piston at rest at ``x0``."""
    return abs(params.k * x0 + params.F0) < params.A * (params.Ps - params.Pt)


@dataclass(frozen=True)
class OperatingPoint:
    """A linearisation point of the design set.

    Attributes
    ----------
    params : ValveCylinderParams
        Plant parameters.
    x0 : float
        Stroke position [m].
    flow_scale : float
        Valve flow gain relative to the unloaded one [-].
    """

    params: ValveCylinderParams
    x0: float = 0.0
    flow_scale: float = 1.0

    def describe(self) -> dict:
        """Uncertain parameters (SI), ``x0`` [m] and ``flow_scale`` [-]."""
        point = {name: getattr(self.params, name) for name in UNCERTAINTY_BOX}
        point.update(x0=self.x0, flow_scale=self.flow_scale)
        return point


def operating_points(params: ValveCylinderParams | None = None,
                     positions: Sequence[float] | None = None) -> list[OperatingPoint]:
    """Grid x positions x (extending, retracting) flow gain, in that nesting order.

    Positions where the supply pressure cannot hold the load (stiff spring far out
    on a low supply) are left out.

    Parameters
    ----------
    params : ValveCylinderParams, optional
        Nominal plant defining the 162-point grid.
    positions : sequence of float, optional
        Stroke positions [m]; :func:`design_positions` by default.
    """
    params = params or ValveCylinderParams()
    positions = design_positions(params) if positions is None else tuple(positions)
    return [OperatingPoint(p, x0, scale) for p in uncertainty_grid(params) for x0 in positions
            if holds(p, x0) for scale in flow_gain_factors(p, x0)]


def _expm(m: np.ndarray) -> np.ndarray:
    """Matrix exponential of matrices stacked on the leading axes.

    Scaling and squaring with a degree-12 Taylor series on matrices scaled to an
    infinity norm of at most 1/4 (truncation below 1e-17). Plain numpy: stacked small
    products avoid the per-call BLAS threading cost of ``scipy.linalg.expm``.
    """
    norm = float(np.abs(m).sum(axis=-1).max()) if m.size else 0.0
    squarings = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0
    scaled = m / 2.0 ** squarings
    eye = np.broadcast_to(np.eye(m.shape[-1]), m.shape)
    term = eye
    result = eye.copy()
    for order in range(1, 13):
        term = term @ scaled / order
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def _discrete_plants(points: Sequence[OperatingPoint], cycle_s: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH ``(Ad, Bd)`` stacked for a sequence of :class:`OperatingPoint`.

    The exponential is taken with ``P_L`` in units of ``Ps`` and the spool in units of
    ``xv_max``, which keeps the entries within a few decades.
    """
    blocks = np.zeros((len(points), 4, 4))
    scales = np.empty((len(points), 3))
    xv_max = np.empty(len(points))
    for block, scale, i, point in zip(blocks, scales, range(len(points)), points, strict=False):
        p = point.params
        a, b = linearised_matrices(p, point.x0)
        scale[:] = (1.0, 1.0, p.Ps)
        xv_max[i] = p.xv_max
        block[:3, :3] = a * scale[None, :] / scale[:, None] * cycle_s
        block[:3, 3] = b[:, 0] * point.flow_scale * p.xv_max / scale * cycle_s
    e = _expm(blocks)
    ad = e[:, :3, :3] * scales[:, :, None] / scales[:, None, :]
    bd = e[:, :3, 3] * scales / xv_max[:, None]
    return ad, bd


def discrete_plant(point: OperatingPoint, cycle_s: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretisation ``(Ad, Bd)`` of the linearised plant (states ``x, v, P_L``)."""
    ad, bd = _discrete_plants([point], cycle_s)
    return ad[0], bd[0]


def _augment(ad: np.ndarray, bd: np.ndarray, cycle_s: float,
             delay_cycles: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if delay_cycles < 0:
        raise ConfigError("delay_cycles must be >= 0")
    n_u = max(delay_cycles, 1)
    n = 4 + n_u
    f = np.zeros((n, n))
    g = np.zeros(n)
    h = np.zeros(n)
    f[:3, :3] = ad
    f[3, 3] = 1.0
    f[3, 0] = -cycle_s
    h[3] = cycle_s
    if delay_cycles == 0:
        g[:3] = bd
    else:
        f[:3, 3 + delay_cycles] = bd
    g[4] = 1.0
    for j in range(n_u - 1):
        f[5 + j, 4 + j] = 1.0
    return f, g, h


def augmented_loop(point: OperatingPoint, cycle_s: float,
                   delay_cycles: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Open loop ``z+ = F z + G u + H r`` with integral and delayed-command states.

    Returns
    -------
    F, G, H : ndarray
        ``z = [x, v, P_L, xi, u_{k-1}, ..., u_{k-n}]``, ``n = max(delay_cycles, 1)``.
    """
    return _augment(*discrete_plant(point, cycle_s), cycle_s, delay_cycles)


def closed_loop(point: OperatingPoint, gains: SampledPIGains,
                delay_cycles: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Closed loop ``z+ = Phi z + g r`` at the cycle the gains were designed for."""
    f, g, h = augmented_loop(point, gains.cycle_s, delay_cycles)
    k = np.zeros(len(f))
    k[:5] = gains.feedback_row()
    return f - np.outer(g, k), h + g * gains.kr


def closed_loop_matrix(point: OperatingPoint, gains: SampledPIGains,
                       delay_cycles: int = 1) -> np.ndarray:
    """Closed-loop transition matrix ``Phi``."""
    return closed_loop(point, gains, delay_cycles)[0]


def spectral_radius(point: OperatingPoint, gains: SampledPIGains, delay_cycles: int = 1) -> float:
    """Largest eigenvalue modulus of the closed loop [-]; below 1 means stable."""
    return float(np.abs(np.linalg.eigvals(closed_loop_matrix(point, gains, delay_cycles))).max())


def spectral_radii(points: Sequence[OperatingPoint], gains: SampledPIGains, delay_cycles: int = 1) -> np.ndarray:
    """:func:`spectral_radius` of many operating points at once [-]."""
    f, g = _open_loops(points, gains.cycle_s, delay_cycles)
    k = np.zeros(f.shape[-1])
    k[:5] = gains.feedback_row()
    return np.abs(np.linalg.eigvals(f - g[:, :, None] * k[None, None, :])).max(axis=1)


def _open_loops(points: Sequence[OperatingPoint], cycle_s: float,
                delay_cycles: int) -> tuple[np.ndarray, np.ndarray]:
    """``F`` and ``G`` of :func:`augmented_loop`, stacked over the points."""
    loops = [_augment(ad, bd, cycle_s, delay_cycles)
             for ad, bd in zip(*_discrete_plants(points, cycle_s), strict=False)]
    return np.array([f for f, _, _ in loops]), np.array([g for _, g, _ in loops])


def _modal_figures(phi, g, k_row, step, cycle_s, n_peak):
    """Batched spectral radius, linear ITSE, peak command and overshoot for a step of ``step``.

    ``phi``: (n, m, m), ``g``: (n, m). Deviation from the equilibrium decays
    modally; ITSE uses the closed-form geometric sums.
    """
    n, m = g.shape
    lam, vec = np.linalg.eig(phi)
    radius = np.abs(lam).max(axis=1)
    eye = np.eye(m)
    z_eq = np.linalg.solve(eye[None] - phi, g[..., None] * step)[..., 0]
    coef = np.linalg.solve(vec, -z_eq[..., None])[..., 0]
    a_e = -vec[:, 0, :] * coef                 # e_k = r - x_k = -(x_k - x_eq)
    a_u = -(k_row[None, :] @ vec)[:, 0, :] * coef
    mu = lam[:, :, None] * lam[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.einsum("ni,nj,nij->n", a_e, a_e, mu / (1.0 - mu) ** 2).real
    itse = cycle_s ** 2 * s
    unstable = radius >= 1.0
    itse[unstable] = np.inf
    lam = np.where(unstable[:, None], 0.0, lam)  # their peak figures are meaningless
    powers = np.ones((n, m, n_peak), dtype=complex)
    powers[:, :, 1:] = lam[:, :, None]
    powers = np.cumprod(powers, axis=2)
    u = np.einsum("ni,nik->nk", a_u, powers).real
    past = -np.einsum("ni,nik->nk", a_e, powers).real / step
    peak = np.where(unstable, np.inf, np.abs(u).max(axis=1))
    over = np.where(unstable, np.inf, np.maximum(past.max(axis=1), 0.0))
    return radius, itse, peak, over


class _DesignSet:
    """Open-loop matrices of every design point, stacked."""

    def __init__(self, params: ValveCylinderParams, cycle_s: float, step: float):
        self.cycle_s = cycle_s
        self.points = operating_points(params, design_positions(params, step))
        # step-response figures count where the design step runs: from 0 to ``step``
        self.on_step = np.array([0.0 <= pt.x0 <= step for pt in self.points])
        # with a delay the command enters through the delay line: G is the same everywhere
        self.f1, g1 = _open_loops(self.points, cycle_s, 1)
        self.f2, g2 = _open_loops(self.points, cycle_s, 2)
        self.g1, self.g2 = g1[0], g2[0]
        self.h1 = np.zeros(len(self.g1))
        self.h1[3] = cycle_s

    def figures(self, k_row, kr, idx, step, n_peak):
        """Radius (1 and 2 cycles of delay), ITSE, peak command, overshoot per point.

        The last three are 0 at points off the design step's stroke.
        """
        phi = self.f1[idx] - np.outer(self.g1, k_row)[None]
        g = np.broadcast_to(self.h1 + self.g1 * kr, (len(idx), len(self.g1)))
        radius, itse, peak, over = _modal_figures(phi, g, k_row, step, self.cycle_s, n_peak)
        k2 = np.append(k_row, 0.0)
        radius2 = np.abs(np.linalg.eigvals(self.f2[idx] - np.outer(self.g2, k2)[None])).max(axis=1)
        off = ~self.on_step[idx]
        itse[off] = peak[off] = over[off] = 0.0
        return radius, radius2, itse, peak, over


def _lqr_start(params: ValveCylinderParams, cycle_s: float, step: float) -> np.ndarray:
    """Discrete LQR row on the nominal plant at mid-stroke, pressure state not fed back.

    Heavy spool weight: a slow start, meant to be stable over the whole box.
    """
    f, g, _ = augmented_loop(OperatingPoint(params, params.L / 2.0), cycle_s, 1)
    f = np.delete(np.delete(f, 2, axis=0), 2, axis=1)
    g = np.delete(g, 2)
    q = np.diag([1.0 / step ** 2, 0.0, 100.0 / step ** 2, 0.0]) * cycle_s
    r = np.array([[100.0 / params.xv_max ** 2]]) * cycle_s
    x = scipy.linalg.solve_discrete_are(f, g[:, None], q, r)
    k = np.linalg.solve(r + g[None, :] @ x @ g[:, None], g[None, :] @ x @ f)[0]
    return np.insert(k, 2, 0.0)


@functools.lru_cache(maxsize=32)
def design_robust_pi(cycle_s: float = 1e-3, params: ValveCylinderParams | None = None,
                     step: float = 0.1, min_decay: float = 10.0, max_overshoot: float = 0.02,
                     pressure_feedback: bool = False) -> DesignReport:
    """Design the sampled integral state feedback for ``cycle_s`` (see module docstring).

    Parameters
    ----------
    cycle_s : float
        Controller cycle, also the transport delay [s].
    params : ValveCylinderParams, optional
        Nominal plant; its uncertainty grid spans the design set. Table 1 by default.
    step : float
        Design step from ``x = 0`` [m].
    min_decay : float
        Slowest allowed modal decay rate at every design point [1/s].
    max_overshoot : float
        Largest allowed linear step overshoot at the samples, fraction of the step [-].
    pressure_feedback : bool
        Let ``kp`` be designed; ``False`` (default) fixes it at 0.

    Returns
    -------
    DesignReport
        Gains and their worst-case figures over the design set. When the targets
        cannot all be met, ``min_decay`` is relaxed by ``RELAX_FACTOR`` up to
        ``RELAX_ATTEMPTS`` times; the report gives the one that held.

    Raises
    ------
    RuntimeError
        The best gains found leave some design point unstable.
    """
    if not cycle_s > 0:
        raise ConfigError(f"cycle must be > 0 s, got {cycle_s}")
    params = params or ValveCylinderParams()
    ds = _DesignSet(params, cycle_s, step)
    n_peak = max(round(PEAK_HORIZON_S / cycle_s), 10)
    kx_scale = params.xv_max / step
    # theta -> [kr, kx, kv, kp, -ki, ku] in these units
    scale = np.array([kx_scale, kx_scale, kx_scale * 1e-2, params.xv_max / params.Ps,
                      kx_scale * 10.0, 1.0])
    free = np.array([True, True, True, pressure_feedback, True, True])

    def unpack(theta):
        k = np.zeros(6)
        k[free] = theta * scale[free]
        return k[1:], k[0]

    def evaluate(theta, idx):
        k_row, kr = unpack(theta)
        return ds.figures(k_row, kr, idx, step, n_peak)

    k0 = _lqr_start(params, cycle_s, step)
    theta = np.concatenate(([0.0], k0))[free] / scale[free]
    decay = min_decay
    for _attempt in range(RELAX_ATTEMPTS):
        targets = _Targets(cycle_s, decay, max_overshoot, params.xv_max)
        theta, met = _optimise(evaluate, targets, theta, len(ds.points))
        if met:
            break
        decay *= RELAX_FACTOR
    radius, radius2, itse, peak, over = evaluate(theta, np.arange(len(ds.points)))
    if radius.max() >= 1.0:
        raise RuntimeError(f"no robust sampled design found for a {cycle_s * 1e3:g} ms cycle "
                           f"(worst spectral radius {radius.max():.5f})")
    (kx, kv, kp, minus_ki, ku), kr = unpack(theta)
    gains = SampledPIGains(kr=float(kr), kx=float(kx), kv=float(kv), kp=float(kp),
                           ki=float(-minus_ki), ku=float(ku), cycle_s=float(cycle_s))
    return DesignReport(gains, float(radius.max()), float(radius2.max()), float(itse.max()),
                        float(peak.max()), float(over.max()), decay if met else 0.0)


@dataclass(frozen=True)
class _Targets:
    """Design constraints turned into margins that are >= 0 when met."""

    cycle_s: float
    min_decay: float
    max_overshoot: float
    xv_max: float

    def slack(self, figures):
        radius, radius2, itse, peak, over = figures
        limit1 = math.exp(-self.min_decay * self.cycle_s)
        limit2 = math.exp(-0.5 * self.min_decay * self.cycle_s)
        log_itse = np.log(np.where(np.isfinite(itse), np.maximum(itse, 1e-40), math.exp(LOG_ITSE_CAP)))
        margins = np.concatenate([
            (limit1 - radius) / (1.0 - limit1), (limit2 - radius2) / (1.0 - limit2),
            1.0 - peak / self.xv_max, (self.max_overshoot - over) / OVERSHOOT_SCALE])
        return log_itse, np.maximum(margins, -1e3)


#: Figures of :meth:`_DesignSet.figures`: radius (1 and 2 cycles of delay), ITSE, peak command, overshoot.
_Figures = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _optimise(evaluate: Callable[[np.ndarray, np.ndarray], _Figures], targets: _Targets, theta: np.ndarray,
              n_points: int) -> tuple[np.ndarray, bool]:
    """Active-set minimisation of the worst log-ITSE under the targets' constraints."""

    def slack(th, idx):
        return targets.slack(evaluate(th, idx))

    def epigraph(x, idx):
        log_itse, margins = slack(x[:-1], idx)
        return np.concatenate([margins, x[-1] - log_itse])

    def penalised(th, idx):
        log_itse, margins = slack(th, idx)
        return log_itse.max() + 100.0 * np.maximum(-margins, 0.0).sum()

    def better(candidate, th, idx):
        return candidate if penalised(candidate, idx) < penalised(th, idx) else th

    def polish(th, idx):
        x = np.append(th, min(slack(th, idx)[0].max() + 1.0, LOG_ITSE_CAP))
        bounds = [(-THETA_BOUND, THETA_BOUND)] * len(th) + [(-100.0, LOG_ITSE_CAP)]
        x = minimize(lambda y: y[-1], x, jac=lambda y: np.eye(len(y))[-1], method="SLSQP",
                     bounds=bounds,
                     constraints=[{"type": "ineq", "fun": epigraph, "args": (idx,)}],
                     options={"maxiter": 200, "ftol": 1e-6}).x
        return better(x[:-1], th, idx)

    everything = np.arange(n_points)
    active: list[int] = []
    stuck = False
    met = False
    for _ in range(MAX_PASSES):
        figures = evaluate(theta, everything)
        worst = {int(np.argmax(np.nan_to_num(f, nan=np.inf))) for f in figures}
        met = targets.slack(figures)[1].min() >= -TOLERANCE
        new = worst - set(active)
        if active and (met or stuck) and not new:
            break
        active.extend(sorted(new))
        before = theta
        idx = np.array(active)
        theta = polish(theta, idx)
        if slack(theta, idx)[1].min() < -TOLERANCE:
            candidate = minimize(penalised, theta, args=(idx,), method="Nelder-Mead",
                                 options={"maxfev": 1500, "xatol": 1e-4, "fatol": 1e-4,
                                          "adaptive": True}).x
            theta = polish(better(candidate, theta, idx), idx)
        stuck = np.array_equal(theta, before)
    else:
        met = slack(theta, everything)[1].min() >= -TOLERANCE
    return theta, met
