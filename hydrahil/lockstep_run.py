"""One lockstep run of a :class:`~hydrahil.run_spec.RunSpec`, whichever engine runs it.

:func:`run_lockstep` is the one way to run a spec on the virtual clock: the compiled
loop (:mod:`hydrahil.sim.compiled`, the same numbers) where it models the
run, else the spec's nodes on its modelled link
(:func:`~hydrahil.runtime.lockstep.drive_nodes`) with its faults attached and its
frames recorded, or, for a CANopen :attr:`~hydrahil.run_spec.RunSpec.device`, the
devices and hydrahil's master. ``hydrahil demo --clock virtual``, the study, the
sweep, the gain searches and the benches all run through it.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Union

import can

from hydrahil.errors import ConfigError
from hydrahil.run_spec import RunSpec
from hydrahil.runtime.lockstep import drive_nodes

if TYPE_CHECKING:
    from hydrahil.bus.link import CanLink
    from hydrahil.devices.canopen_master import CanopenMaster
    from hydrahil.faults import FaultSession
    from hydrahil.nodes.controller_node import ControllerNode
    from hydrahil.nodes.plant_node import PlantNode
    from hydrahil.sim.compiled.run import CompiledRun


@dataclass
class LockstepRun:
    """One lockstep run of a :class:`RunSpec` on the nodes: its nodes and link after the run.

    ``stats`` are the tick statistics per node, ``faults`` the fault session (None
    without faults), ``wall_s`` the wall time of the run [s], ``devices`` the drive's
    nodes by name (default: ``{"plant": plant}``; ``plant`` is the first).
    """

    spec: RunSpec
    plant: PlantNode
    controller: ControllerNode
    link: CanLink
    stats: dict
    faults: FaultSession | None
    wall_s: float
    devices: dict = field(default_factory=dict)
    #: Nodes that run beside the loop by name (a rest bus), driven with it.
    beside: dict = field(default_factory=dict)

    def __post_init__(self):
        if not self.devices:
            self.devices = {"plant": self.plant}

    def run(self, timing: dict | None = None, logger: can.Listener | None = None,
            progress: Callable[[float], None] | None = None) -> LockstepRun:
        """Run the nodes in lockstep for the spec's duration; this run, with its stats and wall time.

        ``timing`` (node name -> :class:`~hydrahil.runtime.lockstep.NodeTiming`), ``logger``
        (a python-can listener; default: the recorder of the spec's ``log``) and
        ``progress(t)`` as :func:`~hydrahil.runtime.lockstep.drive_nodes` takes them. With
        faults, the frames still in flight at the end are recorded too and the reactions
        still pending judged.
        """
        duration, faults = self.spec.duration_s, self.faults
        assert duration is not None  # a lockstep RunSpec has one (build_lockstep)
        traced = {**self.devices, "controller": self.controller}   # their traces go into an .mf4 log
        nodes = dict(traced) if faults is None else faults.nodes()
        nodes.update(self.beside)
        with self.spec.frame_logger(traced) if logger is None else nullcontext(logger) as recorder:
            if faults is not None:
                recorder = faults.recording(recorder)
            wall = time.perf_counter()
            self.stats = drive_nodes(nodes, self.link, duration, timing=timing, logger=recorder, progress=progress)
            if faults is not None:
                faults.finish_lockstep(self.link, duration)
            self.wall_s = time.perf_counter() - wall
        return self


@dataclass
class CanopenRun:
    """One lockstep run of a :class:`RunSpec` with a CANopen :attr:`~RunSpec.device`: the device
    nodes (behind the configuration exchange), the master and the link after the run.

    ``stats`` are the tick statistics per node (the master's under ``controller``),
    ``wall_s`` the wall time of the run [s]; no faults (refused on CANopen devices).
    """

    spec: RunSpec
    devices: dict
    master: CanopenMaster
    link: CanLink
    stats: dict
    wall_s: float
    faults: None = None

    @property
    def controller(self) -> CanopenMaster:
        """The master, which runs the law (as the controller node of a native run)."""
        return self.master

    @property
    def plant(self):
        """The first device node (the valve or drive)."""
        return next(iter(self.devices.values()))


#: A lockstep run, by the engine that ran it.
AnyRun = Union[LockstepRun, CanopenRun, "CompiledRun"]


def _check(spec: RunSpec) -> None:
    if spec.clock != "virtual":
        raise ConfigError(f"a lockstep run is a run on the virtual clock, not {spec.clock!r}")
    if spec.duration_s is None:
        raise ConfigError("a lockstep run needs a duration")


def run_lockstep(spec: RunSpec, *, compiled: bool = True, timing: dict | None = None,
                 logger: can.Listener | None = None, progress: Callable[[float], None] | None = None) -> AnyRun:
    """``spec``'s run on the virtual clock (``spec.clock == "virtual"``), by the engine that models it.

    Parameters
    ----------
    spec : RunSpec
        The run, with its drive, law and gains, matrix (and resolution), link, faults and log.
    compiled : bool
        Let the compiled loop run it where it models the run (same numbers, no per-node
        objects); False: the nodes always.
    timing : dict, optional
        Node name -> :class:`~hydrahil.runtime.lockstep.NodeTiming` (on the nodes).
    logger : python-can listener, optional
        Records every frame (default: the recorder of ``spec.log``, if any).
    progress : callable, optional
        ``progress(t)`` about every simulated second [s] (on the nodes).

    Returns
    -------
    LockstepRun, CanopenRun or CompiledRun
        Each has the spec, the link's counters and bus time and the wall time; a native run
        also the plant's state and fail-safe entries, the controller's trace and the faults.
    """
    _check(spec)
    if spec.canopen:
        return run_canopen(spec, logger=logger, progress=progress)
    if compiled and timing is None and logger is None and spec.log is None and spec.stimulus is None:
        from hydrahil.sim.compiled.run import run_compiled

        run = run_compiled(spec)
        if run is not None:
            return run
    return build_lockstep(spec).run(timing=timing, logger=logger, progress=progress)


def build_lockstep(spec: RunSpec) -> LockstepRun:
    """``spec``'s nodes, link and faults for :meth:`LockstepRun.run`, not yet run (a soak
    watching the nodes while they run builds them first)."""
    _check(spec)
    if spec.canopen:
        raise ConfigError(f"device {spec.device} runs as CANopen devices and a master (run_canopen)")
    if spec.topology is not None and spec.faults:
        raise ConfigError("faults act on a one-node plant; give a binding without [[device]]")
    devices = spec.device_nodes()
    plant, controller = next(iter(devices.values())), spec.controller_node()
    link = spec.link.build()
    faults = spec.fault_session(plant, controller, bitrate=link.bitrate)
    return LockstepRun(spec, plant, controller, link, {}, faults, math.nan, devices)


def run_canopen(spec: RunSpec, logger: can.Listener | None = None, progress: Callable[[float], None] | None = None) -> CanopenRun:
    """The CANopen devices of ``spec`` and hydrahil's master in lockstep on ``spec.link``.

    The master configures the devices at t = 0 through a
    :class:`~hydrahil.devices.config_exchange.DirectExchange` (SDO answers within the
    request's instant), then SYNC, PDOs and heartbeats travel over the modelled link.
    ``logger`` (default: the recorder of ``spec.log``) records the frames of the link
    (not those of the configuration).
    """
    from hydrahil.devices.config_exchange import DirectExchange

    _check(spec)
    duration = spec.duration_s
    assert duration is not None  # checked by _check
    exchange = DirectExchange()
    devices = exchange.attach(spec.canopen_devices())
    master = spec.canopen_master(exchange)
    link = spec.link.build()
    with spec.frame_logger({**devices, "controller": master}) if logger is None else nullcontext(logger) as recorder:
        wall = time.perf_counter()
        stats = drive_nodes({**devices, "controller": master}, link, duration, logger=recorder, progress=progress)
        wall = time.perf_counter() - wall
    return CanopenRun(spec, devices, master, link, stats, wall)
