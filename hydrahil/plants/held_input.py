"""One interval between CAN frames with the input held: fixed RK4 substeps."""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

from hydrahil.plants.integrators import rk4_step


def integrate_held(derivatives: Callable[..., list[float]], state: list[float], u: Any, p: Any, dt: float,
                   substeps: int, t: float = 0.0,
                   constrain: Callable[[list[float]], bool] | None = None) -> tuple[list[float], bool]:
    """Integrate ``dx/dt = derivatives(t, x, u, p)`` over ``dt`` [s] in ``substeps`` RK4 steps.

    ``constrain(state)``, when given, runs after every substep (end stops) and returns
    True when it changed the state. Returns ``(state, constrained)``.
    """
    h = dt / substeps
    constrained = False
    for i in range(substeps):
        state = rk4_step(derivatives, t + i * h, state, u, p, h)
        if constrain is not None:
            constrained = constrain(state) or constrained
    return state, constrained
