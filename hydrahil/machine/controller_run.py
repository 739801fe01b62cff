"""``hydrahil controller --machine``: the machine controller alone on a python-can bus, for an
emulated or a real machine, and the cycle file its closed loop may follow.

A cycle file (``--profile``) is TOML: the start positions and per function its section
commands as ``[t, command]`` key frames [s, %], linear in between::

    [start]                       # optional, m or rad (default 0)
    boom = 0.5
    [cycle]
    boom = [[0.0, 0.0], [1.0, -30.0], [3.0, -30.0], [3.5, 100.0]]
    arm = [[0.0, 0.0], [1.0, 100.0]]

Functions the file leaves out hold still. The reference is the machine model's response to
it (:func:`~.controller_reference.profile_reference`).
"""
from __future__ import annotations

import math
import threading
import tomllib
from pathlib import Path

import can

from hydrahil.bus.j1939 import ClaimState
from hydrahil.errors import ConfigError
from hydrahil.machine.controller import MachineController
from hydrahil.machine.controller_reference import MachineReference, profile_reference
from hydrahil.plants.machine.presets import preset
from hydrahil.runtime.realtime import run_realtime


def load_cycle(path: str | Path, preset_name: str) -> tuple[dict[str, tuple[tuple[float, float], ...]],
                                                             dict[str, float]]:
    """The key frames per function and the start positions of a cycle file; each mistake one
    :class:`ConfigError` naming it."""
    path, names = Path(path), preset(preset_name).names
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(f"cannot read cycle file {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path.name}: not TOML: {exc}") from None
    unknown = set(data) - {"start", "cycle"}
    if unknown:
        raise ConfigError(f"{path.name}: unknown key(s) {', '.join(sorted(unknown))} (start, cycle)")
    tables = {key: data.get(key, {}) for key in ("start", "cycle")}
    for key, table in tables.items():
        if not isinstance(table, dict):
            raise ConfigError(f"{path.name}: [{key}] must be a table of functions")
        if set(table) - set(names):
            raise ConfigError(f"{path.name}: [{key}] names no function {', '.join(sorted(set(table) - set(names)))}; "
                              f"the {preset_name} has {', '.join(names)}")
    if not tables["cycle"]:
        raise ConfigError(f"{path.name}: [cycle] gives no function's key frames")
    start: dict[str, float] = {}
    for name, value in tables["start"].items():
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ConfigError(f"{path.name}: start of {name} must be a number [m or rad], got {value!r}")
        start[name] = float(value)
    cycle: dict[str, tuple[tuple[float, float], ...]] = {name: ((0.0, 0.0), (1.0, 0.0)) for name in names}
    for name, frames in tables["cycle"].items():
        cycle[name] = _key_frames(frames, f"{path.name}: cycle of {name}")
    return cycle, start


def _key_frames(frames: object, where: str) -> tuple[tuple[float, float], ...]:
    if not isinstance(frames, list) or not frames:
        raise ConfigError(f"{where}: give a list of [t, command] pairs")
    out: list[tuple[float, float]] = []
    for frame in frames:
        if (not isinstance(frame, list) or len(frame) != 2
                or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in frame)):
            raise ConfigError(f"{where}: each key frame is [t, command], got {frame!r}")
        t, command = float(frame[0]), float(frame[1])
        if not (math.isfinite(t) and t >= 0 and -100.0 <= command <= 100.0):
            raise ConfigError(f"{where}: need t >= 0 s and a command in [-100, 100] %, got [{t:g}, {command:g}]")
        if out and t <= out[-1][0]:
            raise ConfigError(f"{where}: t = {t:g} s does not follow {out[-1][0]:g} s")
        out.append((t, command))
    return tuple(out)


def machine_reference(preset_name: str, mode: str, cycle_file: str | None) -> MachineReference:
    """The reference of ``mode`` for ``preset_name``: its own cycle, or the cycle file's."""
    if cycle_file is None:
        return profile_reference(preset_name, scaled=mode == "closed-loop")
    cycle, start = load_cycle(cycle_file, preset_name)
    return profile_reference(preset_name, cycle, start, scaled=mode == "closed-loop")


def run_machine_controller(preset_name: str, mode: str, bus: can.BusABC, duration_s: float | None,
                           cycle_file: str | None = None, stop: threading.Event | None = None,
                           logger: can.Listener | None = None) -> tuple[dict, str | None]:
    """Run the controller of ``preset_name`` in ``mode`` on ``bus`` for ``duration_s`` [s] (None: until
    ``stop``); its summary and, when it did not do its job, the ``error:`` text."""
    controller = MachineController(preset(preset_name), mode, machine_reference(preset_name, mode, cycle_file))
    stats = run_realtime(controller, bus, duration_s, stop=stop, logger=logger)
    summary = controller.summary()
    summary["ticks_late"] = stats.overruns + stats.skipped
    if controller.claim.state != ClaimState.CLAIMED:
        return summary, f"the machine controller did not claim address {controller.address:#04x}"
    if controller.start_time is None:
        what = "every joystick (BJM1)" if mode == "operator" else "every function's position (POSnn)"
        return summary, f"the machine controller never heard {what}"
    return summary, None
