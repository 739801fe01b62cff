"""What every position reference is: a callable r(t) [m] with its text form and jump times."""
from __future__ import annotations


class Reference:
    """A reference trajectory; call it with a time [s] (scalar or array) to get r [m]."""

    def __init__(self, text: str):
        self.text = text

    def __call__(self, t):
        raise NotImplementedError

    def breaks(self, t_end: float) -> list[float]:
        """Times in (0, t_end) where r jumps [s]; integrators restart there."""
        return []

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.text!r})"
