"""Identified third-order model of an electro-hydraulic actuator (book chapter 3).

Grey-box transfer function from valve voltage to piston position,

    Xp(s) / U(s) = a1 / (s (s^2 + a2 s + a3)),   i.e.  x''' = a1 u - a2 x'' - a3 x'

States (SI): ``x`` position [m], ``v`` velocity [m/s], ``a`` acceleration [m/s^2].
Input: ``u`` valve voltage [V], saturated at the input range.

Output unit. The book prints a1 = 144400, a2 = 372.3, a3 = 7855 and shows positions in
mm. Read in metres, the velocity gain a1 / a3 would be 18 m/s per volt, which no
actuator of this kind has; read in millimetres it is 18.4 mm/s per volt (184 mm/s at
10 V). The model's output is therefore mm, and here a1 is stored in SI as
144.4 m V^-1 s^-3; the printed gains of the chapter-3 laws are per mm (see
:mod:`hydrahil.controllers.pid`).

The model is linear about its operating point: position 0 is where the run starts, no
stroke or end stops are given (the CAN matrix reports +-0.5 m).
"""
from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from hydrahil.plants.held_input import integrate_held
from hydrahil.plants.integrators import substeps_for
from hydrahil.plants.parameters import Overridable, check_parameters
from hydrahil.plants.voltage_input import VoltageDrivenPlant, saturate_voltage

STATE_NAMES = ("x", "v", "a")
#: Position unit of the book's transfer function [m].
BOOK_POSITION_UNIT_M = 1e-3


@dataclass(frozen=True)
class IdentifiedParams(Overridable):
    """Transfer-function coefficients (SI) and the valve input range.

    Values the book does not give are marked.
    """

    a1: float = 144400.0 * BOOK_POSITION_UNIT_M  # gain [m V^-1 s^-3] (book: 144400 mm V^-1 s^-3)
    a2: float = 372.3        # [1/s]
    a3: float = 7855.0       # [1/s^2]
    u_max: float = 10.0      # valve input range +-u_max [V] (not given: the usual +-10 V)

    def __post_init__(self):
        check_parameters(self, positive=[f.name for f in fields(self)])


def derivatives(t: float, state: Sequence[float], u: Sequence[float], p: IdentifiedParams) -> list[float]:
    """Right-hand side ``f(t, x, u, params)``; ``u[0]`` is the valve voltage [V]."""
    _, v, a = state
    return [v, a, p.a1 * saturate_voltage(u[0], p) - p.a2 * a - p.a3 * v]


def state_matrices(p: IdentifiedParams) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of the companion form, states ``[x, v, a]``, input voltage [V]."""
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, -p.a3, -p.a2]])
    b = np.array([0.0, 0.0, p.a1])
    return a, b


@functools.lru_cache(maxsize=64)
def spectral_radius(p: IdentifiedParams) -> float:
    """Largest pole modulus of the model [rad/s] (349 rad/s for the book's values)."""
    return float(np.abs(np.roots([1.0, p.a2, p.a3])).max())


def advance_state(state: list[float], u: float, p: IdentifiedParams, dt: float,
                  t: float = 0.0) -> tuple[list[float], int]:
    """Integrate ``dt`` [s] with the voltage ``u`` [V] held; returns ``(state, substeps)``."""
    n = substeps_for(spectral_radius(p), dt)
    return integrate_held(derivatives, state, (u,), p, dt, n, t)[0], n


def state_from_signals(signals: dict[str, float], p: IdentifiedParams) -> list[float]:
    """State ``[x, v, a]`` [SI] from the sensor signals [DBC units]."""
    return [signals["PistonPosition"], signals["PistonVelocity"], signals["PistonAcceleration"]]


class IdentifiedPlant(VoltageDrivenPlant):
    """The chapter-3 drive as the emulator runs it, from rest at ``x0`` [m].

    ``params`` (:class:`IdentifiedParams`) are the book's coefficients by default.
    """

    name = "identified"
    state_names = STATE_NAMES
    state_units = ("m", "m/s", "m/s^2")
    held_command_names = ("u",)
    held_command_units = ("V",)

    def __init__(self, params: IdentifiedParams | None = None, x0: float = 0.0):
        super().__init__(params or IdentifiedParams())
        self.state = [float(x0), 0.0, 0.0]

    def sensors(self) -> dict[str, float]:
        """Sensor signals in DBC units: m, m/s, m/s^2."""
        x, v, a = self.state
        return {"PistonPosition": x, "PistonVelocity": v, "PistonAcceleration": a}

    def _advance(self, dt: float) -> None:
        self.state, self.substeps_used = advance_state(self.state, self.voltage, self.params,
                                                       dt, self.t)
