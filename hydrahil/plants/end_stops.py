"""End stops of a position state: clipped to its travel, its rate zeroed there."""
from __future__ import annotations


def hold_in_stroke(state: list[float], stroke: float, low: float = 0.0) -> bool:
    """Clip ``state[0]`` to ``[low, stroke]`` [m] and stop ``state[1]`` there; True when it touched."""
    if low <= state[0] <= stroke:
        return False
    state[0] = min(max(state[0], low), stroke)
    state[1] = 0.0
    return True
