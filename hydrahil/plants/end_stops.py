"""End stops of a position state: clipped to its travel, its rate zeroed there."""
from __future__ import annotations

from hydrahil.jit import jitable, larger, smaller


@jitable
def stop_at_ends(x: float, v: float, low: float, high: float) -> tuple[float, float, bool]:
    """``(x, v, touched)``: position ``x`` clipped to ``[low, high]`` [m], rate ``v`` zeroed where it was."""
    if low <= x <= high:
        return x, v, False
    return smaller(larger(x, low), high), 0.0, True


def hold_in_stroke(state: list[float], stroke: float, low: float = 0.0) -> bool:
    """Clip ``state[0]`` to ``[low, stroke]`` [m] and stop ``state[1]`` there; True when it touched."""
    state[0], state[1], touched = stop_at_ends(state[0], state[1], low, stroke)
    return touched
