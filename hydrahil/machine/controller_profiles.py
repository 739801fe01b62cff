"""The shipped operator profiles: each preset's cycle as the two joysticks' levers (TOML in
``hydrahil/machine/data/``), and how they are made from the cycle's section commands.

A lever position gives, through the controller's deadband, the cycle's command: ``lever =
sign(c) (band + c (100 - band) / 100)`` at every key frame (0 stays 0); between key frames
the lever moves linearly. ``python -m hydrahil.machine.controller_profiles`` writes the files.
"""
from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from hydrahil.devices.joystick import OperatorProfile, load_profile
from hydrahil.machine.controller_laws import DEADBAND_PERCENT, LEFT, RIGHT, joystick_pattern
from hydrahil.machine.controller_reference import PRESET_CYCLES
from hydrahil.plants.machine.presets import preset

DATA = Path(__file__).resolve().parent / "data"
SIDES = (LEFT, RIGHT)


def profile_path(preset_name: str, side: str) -> Path:
    """The shipped profile of ``side``'s joystick for ``preset_name``'s cycle."""
    return DATA / f"{preset_name}_{side}.toml"


def lever(command_percent: float, band_percent: float = DEADBAND_PERCENT) -> float:
    """The lever position [%] that the deadband turns into ``command_percent`` [%]."""
    if command_percent == 0.0:
        return 0.0
    return math.copysign(band_percent + abs(command_percent) * (100.0 - band_percent) / 100.0, command_percent)


def profile_text(cycle: Mapping[str, Sequence[tuple[float, float]]], pattern: Mapping[str, tuple[str, str]],
                 side: str, title: str) -> str:
    """The TOML of ``side``'s joystick: a point at every key frame of its two axes' functions."""
    axes = {axis: name for name, (joystick, axis) in pattern.items() if joystick == side}
    times = sorted({t for name in axes.values() for t, _ in cycle[name]})
    lines = [f"# {title}: the {side} joystick ({', '.join(f'{a} {n}' for a, n in sorted(axes.items()))}).",
             "# Written by python -m hydrahil.machine.controller_profiles.", ""]
    for t in times:
        values = {}
        for axis in ("x", "y"):
            name = axes.get(axis)
            frames = cycle[name] if name else ((0.0, 0.0),)
            command = float(np.interp(t, [k[0] for k in frames], [k[1] for k in frames]))
            values[axis] = lever(command)
        lines += ["[[point]]", f"t = {t:g}", f"x = {values['x']:.4g}", f"y = {values['y']:.4g}", ""]
    return "\n".join(lines)


def shipped_text(preset_name: str, side: str) -> str:
    """What the shipped file of ``preset_name``'s ``side`` joystick holds, made anew from its cycle."""
    cycle, _ = PRESET_CYCLES[preset_name]
    return profile_text(cycle, joystick_pattern(preset(preset_name).names), side, f"{preset_name} cycle")


def operator_profiles(preset_name: str) -> dict[str, OperatorProfile]:
    """The shipped profiles of ``preset_name``, by joystick."""
    return {side: load_profile(profile_path(preset_name, side)) for side in SIDES}


def main(argv: list[str] | None = None) -> int:
    """Write every preset's profiles into :data:`DATA`."""
    for name in PRESET_CYCLES:
        for side in SIDES:
            path = profile_path(name, side)
            path.write_text(shipped_text(name, side))
            print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
