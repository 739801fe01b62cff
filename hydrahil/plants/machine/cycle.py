"""Operator profiles: section commands over time, as piecewise-linear key frames.

:data:`DIGGING_CYCLE` is an excavator's truck-loading cycle (dig, lift and swing to the
truck, dump, swing back and lower: about 14 s); :data:`TRACTOR_CYCLE` works the four
remote valves of the tractor preset with more demand than its fixed pump delivers.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

#: Function -> ``(time [s], command [%])`` key frames of a digging cycle.
DIGGING_CYCLE: dict[str, tuple[tuple[float, float], ...]] = {
    # dig: arm in, bucket curls, boom a little down; lift: boom up while swinging; dump; return
    "boom": ((0.0, 0.0), (0.5, 0.0), (1.0, -30.0), (3.0, -30.0), (3.5, 100.0), (7.0, 100.0), (7.5, 0.0),
             (10.5, 0.0), (11.0, -70.0), (13.5, -70.0), (14.0, 0.0)),
    "arm": ((0.0, 0.0), (0.5, 0.0), (1.0, 100.0), (3.0, 100.0), (3.5, 0.0), (8.0, 0.0), (8.5, -100.0),
            (9.5, -100.0), (10.0, 0.0), (14.0, 0.0)),
    "bucket": ((0.0, 0.0), (1.5, 0.0), (2.0, 100.0), (3.5, 100.0), (4.0, 0.0), (8.0, 0.0), (8.5, -100.0),
               (9.3, -100.0), (9.6, 0.0), (14.0, 0.0)),
    "swing": ((0.0, 0.0), (3.5, 0.0), (4.0, 100.0), (5.5, 100.0), (6.5, -40.0), (7.5, 0.0), (10.0, 0.0),
              (10.5, -100.0), (11.8, -100.0), (12.8, 40.0), (13.5, 0.0), (14.0, 0.0)),
}

#: Function -> key frames for the tractor preset: lift, tilt, top link and fan together.
TRACTOR_CYCLE: dict[str, tuple[tuple[float, float], ...]] = {
    "lift": ((0.0, 0.0), (0.3, 0.0), (0.5, 100.0), (2.5, 100.0), (3.0, -60.0), (4.5, -60.0), (5.0, 0.0)),
    "tilt": ((0.0, 0.0), (0.8, 0.0), (1.0, 100.0), (2.0, 100.0), (2.2, -100.0), (3.4, -100.0), (3.6, 0.0),
             (5.0, 0.0)),
    "top_link": ((0.0, 0.0), (1.2, 0.0), (1.4, 80.0), (2.4, 80.0), (2.6, -80.0), (3.6, -80.0), (3.8, 0.0),
                 (5.0, 0.0)),
    "fan": ((0.0, 0.0), (0.2, 0.0), (0.6, 100.0), (4.0, 100.0), (4.5, 0.0), (5.0, 0.0)),
}


def commands_at(profile: Mapping[str, Sequence[tuple[float, float]]], t: float) -> dict[str, float]:
    """Each function's command at time ``t`` [s] [%], linear between key frames, held after the last."""
    return {name: float(np.interp(t, [k[0] for k in frames], [k[1] for k in frames]))
            for name, frames in profile.items()}


def duration(profile: Mapping[str, Sequence[tuple[float, float]]]) -> float:
    """Time of the profile's last key frame [s]."""
    return max(frames[-1][0] for frames in profile.values())
