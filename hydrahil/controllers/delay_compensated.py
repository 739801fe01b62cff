"""Laws of the voltage-driven drives that aim where their command will act.

Over CAN the plant applies a command at its next tick: the command computed from the
samples of ``t_k`` acts on ``[t_{k+d}, t_{k+d+1})`` with ``d = delay_cycles`` (1 for the
emulator's nodes; 0 in the book's simulations). The book's laws are designed for
``d = 0``; with ``d = 1`` the printed PID of chapter 3 is unstable at 1 kHz (spectral
radius 1.027 on the identified model). This base class therefore predicts the plant
state ``d`` cycles ahead with the drive's own model (the plant module's own
integration over each cycle, under the commands sent and not yet applied), takes the
reference derivatives at that time, and hands both to the law: on an exact model the
loop is then the book's delay-free sampled loop, shifted by ``d`` cycles.

Reference derivatives of smooth references come from a least-squares polynomial of
degree ``max(3, order)`` over the last ``REFERENCE_WINDOW_S``: the controller node
samples the reference at frame arrival times, which over a 1 Mbit/s link wander by a
few microseconds (bit stuffing) and now and then by a status frame's length; with
interpolation through the last ``order + 1`` samples that wander drives the FSMC
command across its full range.
"""
from __future__ import annotations

from collections import deque
from typing import Any, Protocol

import numpy as np

from hydrahil.controllers.base import ControlLaw
from hydrahil.controllers.reference_derivatives import (
    PolynomialDerivatives,
    PrefilterDerivatives,
    ReferenceDerivatives,
)
from hydrahil.errors import ConfigError

#: Length of the least-squares fit for the derivatives of a smooth reference [s].
REFERENCE_WINDOW_S = 0.04
#: Degree of that fit (at least the highest derivative needed).
REFERENCE_DEGREE = 3


class PlantModel(Protocol):
    """What a law predicts with: a plant module's (``plants.eha``, ``plants.identified``) state functions.

    ``p`` is that module's own parameter class, hence ``Any`` here.
    """

    def advance_state(self, state: list[float], u: float, p: Any, dt: float,
                      t: float = 0.0) -> tuple[Any, ...]:
        """Integrate ``dt`` [s] with the voltage ``u`` [V] held; the new state [SI] first."""
        ...

    def state_from_signals(self, signals: dict[str, float], p: Any) -> list[float]:
        """State [SI] from the sensor signals [DBC units]."""
        ...


class DelayCompensatedLaw(ControlLaw):
    """A law on the predicted state, returning ``{"ValveVoltage": volts}``.

    Subclasses set ``reference_order`` and ``plant_model`` (the plant module: its
    ``advance_state`` and ``state_from_signals``) and implement :meth:`control`.

    Parameters
    ----------
    params :
        Parameters of the drive's model (the law's model of the plant).
    cycle_s : float
        Controller cycle [s].
    delay_cycles : int
        Cycles between sampling and the command acting (1 over CAN, 0 ideal).
    reference_bandwidth : float, optional
        None: reference derivatives from a least-squares polynomial (smooth
        references); else a prefilter of this bandwidth [rad/s] shapes the reference.
    """

    #: Highest reference derivative :meth:`control` needs.
    reference_order = 0
    #: The plant module the law predicts with (set by every subclass).
    plant_model: PlantModel

    def __init__(self, params: Any, cycle_s: float = 1e-3, delay_cycles: int = 1,
                 reference_bandwidth: float | None = None):
        super().__init__(cycle_s)
        if delay_cycles < 0:
            raise ConfigError(f"delay_cycles must be >= 0, got {delay_cycles}")
        self.params = params
        self.delay_cycles = int(delay_cycles)
        self.reference: ReferenceDerivatives
        if reference_bandwidth is None:
            degree = max(REFERENCE_DEGREE, self.reference_order)
            window = max(round(REFERENCE_WINDOW_S / self.cycle_s), degree + 2)
            self.reference = PolynomialDerivatives(
                self.reference_order, self.cycle_s, ahead_s=self.delay_cycles * self.cycle_s,
                window=window, degree=degree)
        else:
            self.reference = PrefilterDerivatives(self.reference_order, self.cycle_s,
                                                  reference_bandwidth)
        self.reset()

    def reset(self) -> None:
        """Forget the reference, the commands in flight and the law's own state."""
        self.in_flight = deque([0.0] * self.delay_cycles)
        self.started = False

    def predict(self, state: list[float]) -> list[float]:
        """State ``delay_cycles`` cycles ahead under the commands in flight [SI]."""
        for u in self.in_flight:
            state = self.plant_model.advance_state(state, u, self.params, self.cycle_s)[0]
        return state

    def step(self, signals: dict[str, float], reference: float) -> dict[str, float]:
        measured = self.plant_model.state_from_signals(signals, self.params)
        if not self.started:
            self.reference.reset(start=measured[0])
            self.started = True
        refs = self.reference.update(reference)
        state = self.predict(measured)
        limit = self.params.u_max
        u = min(max(self.control(state, refs), -limit), limit)
        if self.delay_cycles:
            self.in_flight.popleft()
            self.in_flight.append(u)
        return {"ValveVoltage": u}

    def control(self, state: list[float], refs: np.ndarray) -> float:
        """Valve voltage [V] from the (predicted) state [SI] and ``[r, r', ...]`` [m, m/s, ...]."""
        raise NotImplementedError
