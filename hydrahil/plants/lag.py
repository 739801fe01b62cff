"""First-order actuator lag that degenerates to the ideal actuator at zero time constant."""
from __future__ import annotations

from hydrahil.jit import jitable


@jitable
def lagged(target: float, state: float, tau: float) -> tuple[float, float]:
    """``(value, rate)``: the lag state and ``(target - state) / tau``, or ``(target, 0)`` when ``tau == 0``."""
    if tau > 0.0:
        return state, (target - state) / tau
    return target, 0.0
