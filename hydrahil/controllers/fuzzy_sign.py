"""A single-input fuzzy map that stands in for sign(s) in a sliding-mode law (book ch. 3).

Input sets on ``z = s / scale``: negative (1 for z <= -1, falling to 0 at z = 0), zero
(triangle -1, 0, 1) and positive (mirror of negative). Rules: negative -> negative,
zero -> zero, positive -> positive. Output sets are triangles of half-width 1 centred
at -1, 0 and +1. Each output set is clipped at its rule's firing strength (min), the
clipped sets are joined (max), and the centroid of the union is the output: 0 at
s = 0, +-1 for |s| >= scale, smooth and odd in between. The map is static: it is
tabulated once on 1001 points of z in [0, 1] (0 at z = 0 by symmetry), interpolated
linearly per call and mirrored for z < 0.
"""
from __future__ import annotations

import numpy as np

from hydrahil.errors import ConfigError

#: Output universe [-2, 2]: each output set lies inside it whole.
_Y = np.linspace(-2.0, 2.0, 401)
_OUTPUT_SETS = np.maximum(0.0, 1.0 - np.abs(_Y[None, :] - np.array([-1.0, 0.0, 1.0])[:, None]))
_TABLE_POINTS = 1001


def memberships(z: float) -> np.ndarray:
    """Firing strengths of the negative, zero and positive input sets at ``z`` [-]."""
    z = min(max(z, -1.0), 1.0)
    return np.array([max(-z, 0.0), 1.0 - abs(z), max(z, 0.0)])


def centroid(z: float) -> float:
    """Defuzzified output for the normalised input ``z`` [-]."""
    union = np.minimum(_OUTPUT_SETS, memberships(z)[:, None]).max(axis=0)
    return float(union @ _Y / union.sum())


_TABLE = [0.0] + [centroid(z) for z in np.linspace(0.0, 1.0, _TABLE_POINTS)[1:]]


class FuzzySign:
    """``fuzz(s)`` in [-1, 1]; ``scale`` is where the input saturates [unit of s]."""

    def __init__(self, scale: float):
        if not scale > 0:
            raise ConfigError(f"fuzzy input scale must be > 0, got {scale}")
        self.scale = float(scale)

    def __call__(self, s: float) -> float:
        z = abs(s) / self.scale
        if z >= 1.0:
            value = 1.0
        else:
            position = z * (_TABLE_POINTS - 1)
            i = min(int(position), _TABLE_POINTS - 2)
            value = _TABLE[i] + (position - i) * (_TABLE[i + 1] - _TABLE[i])
        return value if s >= 0.0 else -value
