"""Picklable gain-search objectives: gains -> cost, for the searches of chapters 1 and 3.

They run a drive's law in a simulated loop (:mod:`hydrahil.sim`), so they sit above
the simulation layers; the searches themselves and the gain design stay in
:mod:`hydrahil.tuning`, below the laws.

:class:`PrintedGainObjective` (chapter 1): the printed integral state feedback of the
valve cylinder, position ``x`` = multipliers of the Eq. (35) gains ``[k1, k2, k3, K2]``.
A 0.1 m step over 10 s at each point of the 162-point grid (or the nominal point),
evaluated

* ``linear``: the loop linearised at x = 0 (the book's design model), ITSE in closed
  form and errors in modal form (:mod:`hydrahil.tuning.linear_step`); a candidate
  whose characteristic polynomial is not Hurwitz at every point costs ``inf``;
* ``ideal``: the nonlinear plant in continuous time (scipy Radau, about 0.4 s a point);
* ``lockstep``: the sampled law over CAN at 1 kHz (every printed-form candidate with
  the book's pressure gain is unstable there).

:class:`LawGainObjective` (chapter 3, any drive): a law's keyword gains, one run on a
trajectory, evaluated on the ideal sampled loop (:mod:`hydrahil.sim.drive_loop`, no
delay: the book's 1 ms Simulink loop) or in lockstep over CAN.

Both return the cost (:mod:`hydrahil.tuning.costs`) combined over the plants by
``aggregate``; a diverging or refused candidate costs ``inf``.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from hydrahil.errors import ConfigError, HydrahilError
from hydrahil.tuning.costs import aggregate as combine
from hydrahil.tuning.costs import cost_function, evaluate_cost

if TYPE_CHECKING:
    from hydrahil.controllers.base import GainSpace
    from hydrahil.controllers.reference_base import Reference
    from hydrahil.plants.valve_cylinder import ValveCylinderParams

#: Gains or gain multipliers as given: a sequence or an array of floats.
Gains = Sequence[float] | np.ndarray

EVALUATIONS = ("linear", "ideal", "lockstep")
#: Chapter-3 trajectories (amplitudes not given in the book): a 20 mm, 0.5 Hz sine and
#: a Lorenz x component with |x_L| = 20 -> 20 mm at 0.5 Lorenz time units per second,
#: which gives both about the same peak speed (63 and 62 mm/s).
TRAJECTORIES = {"sine": "sine:0.02:0.5:0", "chaotic": "lorenz:0.02:0.5:0"}


def make_trajectory(spec: str, duration_s: float = 100.0) -> Reference:
    """A reference from a name of :data:`TRAJECTORIES`, a ``lorenz:AMP:SCALE:OFFSET``
    text or any :func:`~hydrahil.controllers.references.parse_reference` form."""
    from hydrahil.controllers.lorenz_reference import LorenzReference
    from hydrahil.controllers.references import parse_reference

    text = TRAJECTORIES.get(spec, spec)
    kind, _, body = text.partition(":")
    if kind == "lorenz":
        try:
            values = [float(v) for v in body.split(":")] if body else []
        except ValueError:
            values = [math.nan] * 4  # refused below
        if len(values) > 3 or not all(math.isfinite(v) for v in values):
            raise ConfigError(f"bad chaotic trajectory {text!r}; use lorenz:AMP:SCALE:OFFSET "
                              "(at most three finite numbers)")
        return LorenzReference(**dict(zip(("amplitude", "time_scale", "offset"), values, strict=False)), duration_s=duration_s)
    return parse_reference(text)


def gain_space(model: str, law: str) -> GainSpace | None:
    """The :class:`~hydrahil.controllers.base.GainSpace` the law ``law`` of ``model`` declares, or None."""
    from hydrahil.drives import get_drive

    drive = get_drive(model)
    if law not in drive.laws:
        return None
    return drive.law_class(law).gain_space()


#: A gain closer to a bound of its search box than this share of the box's width is on it [-].
ON_BOUND_SHARE = 1e-6


def gains_on_bounds(space: GainSpace, values: Gains) -> list[str]:
    """``"NAME = VALUE (lower bound)"`` (or upper) for every gain of ``values`` on a bound of ``space``."""
    found = []
    for name, value, low, high in zip(space.names, np.asarray(values, dtype=float), space.low, space.high,
                                      strict=True):
        tolerance = ON_BOUND_SHARE * (high - low)
        for bound, side in ((low, "lower"), (high, "upper")):
            if abs(value - bound) <= tolerance:
                found.append(f"{name} = {value:g} ({side} bound)")
                break
    return found


def bound_warning(space: GainSpace, values: Gains) -> str | None:
    """One line naming every gain of ``values`` that ended on a search bound (None: none did)."""
    on_bounds = gains_on_bounds(space, values)
    if not on_bounds:
        return None
    box = ", ".join(f"{name} {low:g}..{high:g}" for name, low, high in zip(space.names, space.low, space.high,
                                                                          strict=True))
    return (f"the search ended on its bounds: {', '.join(on_bounds)} (box {box}); the best gains may lie "
            "outside the box, or the cost does not depend on those gains here: try another --cost or "
            "--trajectory, more --iterations or another --seed")


def searchable_laws() -> list[tuple[str, str]]:
    """Every ``(model, law)`` whose law declares a gain space."""
    from hydrahil.drives import DRIVES

    return [(model, law) for model, drive in DRIVES.items() for law in drive.laws
            if gain_space(model, law) is not None]


def grid_points(points: str) -> list[ValveCylinderParams]:
    """Valve-cylinder parameter sets: the 162-point ``grid`` or the ``nominal`` point."""
    from hydrahil.plants.valve_cylinder import ValveCylinderParams, uncertainty_grid

    if points == "grid":
        return uncertainty_grid()
    if points == "nominal":
        return [ValveCylinderParams()]
    raise ConfigError(f"unknown point set {points!r}; choose grid or nominal")


@dataclass(frozen=True)
class PrintedGainObjective:
    """Cost of the chapter-1 printed law with gains ``multipliers * Eq. (35)``.

    Attributes
    ----------
    cost : str
        ``itse``, ``sum-abs`` or ``mse``.
    aggregate : str
        ``mean`` or ``max`` over the points.
    evaluation : str
        ``linear``, ``ideal`` or ``lockstep``.
    points : str
        ``grid`` (162 points) or ``nominal``.
    step : float
        Reference step [m].
    horizon_s : float
        Run length [s].
    """

    cost: str = "itse"
    aggregate: str = "mean"
    evaluation: str = "linear"
    points: str = "grid"
    step: float = 0.1
    horizon_s: float = 10.0

    def __post_init__(self):
        cost_function(self.cost)
        combine(self.aggregate, [0.0])
        if self.evaluation not in EVALUATIONS:
            raise ConfigError(f"unknown evaluation {self.evaluation!r}; choose from: {', '.join(EVALUATIONS)}")
        grid_points(self.points)

    @staticmethod
    def gains(multipliers: Gains) -> tuple[tuple[float, ...], float]:
        """``(K1, K2)`` for the multipliers of Eq. (35)'s ``[k1, k2, k3, K2]``."""
        from hydrahil.controllers.robust_pi import gains_from_multipliers

        return gains_from_multipliers(multipliers)

    @staticmethod
    def multipliers(k1: Gains, k2: float) -> np.ndarray:
        """Inverse of :meth:`gains`."""
        from hydrahil.controllers.robust_pi import multipliers_of

        return multipliers_of(k1, k2)

    def __call__(self, multipliers: Gains) -> float:
        k1, k2 = self.gains(multipliers)
        params = grid_points(self.points)
        if self.evaluation == "linear":
            values = self._linear(params, k1, k2)
        else:
            values = [self._run(p, k1, k2) for p in params]
        return combine(self.aggregate, values)

    def _linear(self, params, k1, k2):
        from hydrahil.tuning.linear_step import step_errors, step_itse
        from hydrahil.tuning.robustness import hurwitz, printed_characteristic_polynomial, printed_closed_loop_matrix
        from hydrahil.tuning.sampled_design import OperatingPoint

        points = [OperatingPoint(p) for p in params]
        if not all(hurwitz(printed_characteristic_polynomial(pt, k1, k2)) for pt in points):
            return [math.inf]
        a = np.array([printed_closed_loop_matrix(pt, k1, k2) for pt in points])
        b, c = np.array([0.0, 0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0, 0.0])
        if self.cost == "itse":
            return step_itse(a, b, c, self.step, self.horizon_s)
        t = np.arange(0.0, self.horizon_s + 5e-4, 1e-3)
        return [evaluate_cost(self.cost, t, e) for e in step_errors(a, b, c, self.step, t)]

    def _run(self, p: ValveCylinderParams, k1: Gains, k2: float) -> float:
        from hydrahil.controllers.references import StepReference

        reference = StepReference(f"step:{self.step:g}", self.step)
        try:
            if self.evaluation == "ideal":
                from hydrahil.sim.ideal import simulate_continuous_printed

                res = simulate_continuous_printed(p, (k1, k2), reference, t_end=self.horizon_s, dt_out=1e-3)
                t, e = res.t, res.reference - res.position
            else:
                t, e = _printed_over_can(p, k1, k2, reference, self.horizon_s)
        except (HydrahilError, RuntimeError, ArithmeticError):
            return math.inf
        return evaluate_cost(self.cost, t, e)


def _printed_over_can(p, k1, k2, reference, duration_s):
    """``(t, r - x)`` of the printed law with gains ``(k1, k2)`` in lockstep over CAN (1 Mbit/s)
    against the plant ``p`` (by the compiled loop where it models the run: the same numbers)."""
    from hydrahil.lockstep_run import run_lockstep
    from hydrahil.metrics.tracking import measured_errors
    from hydrahil.run_spec import RunSpec

    overrides = {name: getattr(p, name) for name in ("Ps", "m", "d", "beta", "k")}
    spec = RunSpec(model="valve-cylinder", law="robust-pi-printed", reference=reference.text, params=overrides,
                   law_settings={"K1": tuple(float(v) for v in k1), "K2": float(k2)}, duration_s=duration_s,
                   clock="virtual")
    return measured_errors(run_lockstep(spec).controller.trace)


@dataclass(frozen=True)
class LawGainObjective:
    """Cost of a drive's law with the gains ``gain_names = x``.

    Attributes
    ----------
    model, law : str
        Drive and law names.
    gain_names : tuple of str
        Keyword options of the law the position sets.
    trajectory : str
        See :func:`make_trajectory`.
    duration_s : float
        Run length [s].
    cost : str
        ``itse``, ``sum-abs`` or ``mse``.
    evaluation : str
        ``ideal`` (sampled loop, no delay, exact states) or ``lockstep`` (over CAN).
    options : dict
        Further fixed law options.
    """

    model: str = "identified"
    law: str = "fsmc"
    gain_names: tuple = ("lam", "eps", "k")
    trajectory: str = "chaotic"
    duration_s: float = 2.0
    cost: str = "sum-abs"
    evaluation: str = "ideal"
    options: dict = field(default_factory=dict)

    def __post_init__(self):
        cost_function(self.cost)
        if self.evaluation not in ("ideal", "lockstep"):
            raise ConfigError(f"evaluation of a law's gains is ideal or lockstep, not {self.evaluation!r}")
        make_trajectory(self.trajectory, self.duration_s)  # a bad trajectory is refused before any search

    def errors(self, x):
        """``(t, r - x)`` of one run with gains ``x`` [s, m]."""
        from hydrahil.drives import get_drive

        gains = dict(zip(self.gain_names, (float(v) for v in x), strict=False))
        reference = make_trajectory(self.trajectory, self.duration_s)
        if self.evaluation == "lockstep":
            from hydrahil.lockstep_run import run_lockstep
            from hydrahil.metrics.tracking import measured_errors
            from hydrahil.run_spec import RunSpec

            spec = RunSpec(model=self.model, law=self.law, reference=reference, law_settings={**self.options, **gains},
                           duration_s=self.duration_s, clock="virtual")
            return measured_errors(run_lockstep(spec).controller.trace)
        from hydrahil.sim.drive_loop import run_sampled_loop

        drive = get_drive(self.model)
        law = drive.make_law(self.law, 1e-3, delay_cycles=0, **self.options, **gains)
        run = run_sampled_loop(drive.make_plant(), law, reference, self.duration_s)
        return run.t, run.error

    def __call__(self, x: Gains) -> float:
        try:
            t, e = self.errors(x)
        except (HydrahilError, ValueError, ArithmeticError):
            return math.inf
        return evaluate_cost(self.cost, t, e)
