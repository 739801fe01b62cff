"""Output-constraint transform: a free variable that grows without bound at the error's limits.

For ``e = x - xd`` with ``x`` kept in ``[low, high]`` the error lives in
``[low - xd, high - xd]``. With ``b = high - xd`` for ``e >= 0`` and ``b = xd - low``
otherwise, ``z = e b / (b - |e|)`` equals ``e`` to first order near zero (slope 1 on
both sides, so the transform is C1), and tends to infinity as ``x`` approaches a
bound; keeping ``z`` bounded keeps ``x`` inside.
"""
from __future__ import annotations

from hydrahil.jit import jitable

#: Fraction of the distance to a bound past which the error is held for the transform.
INSIDE = 1.0 - 1e-4


@jitable
def constrained_error(x: float, xd: float, dxd: float, v: float, low: float, high: float) -> tuple[float, float]:
    """``(z, dz/dt)`` of the transform for position ``x``, velocity ``v`` and reference ``xd``, ``dxd``.

    Parameters are in one length unit (m) and its rate (m/s); ``low < xd < high``.
    An error at or beyond a bound (possible only after a disturbance) is held just
    inside it, so ``z`` stays finite and large.
    """
    e, de = x - xd, v - dxd
    if e >= 0.0:
        b, db = high - xd, -dxd
    else:
        b, db = xd - low, dxd
    b = max(b, 1e-12)
    magnitude = min(abs(e), INSIDE * b)
    e = magnitude if e >= 0.0 else -magnitude
    gap = b - magnitude
    z = e * b / gap
    dz = (b * b * de - e * magnitude * db) / (gap * gap)
    return z, dz
