"""``hydrahil demo --machine``: the emulated machine, two joysticks and the machine controller
on one 250 kbit/s J1939 bus, in lockstep on the modelled link or in real time.

:func:`build_machine_demo` puts the nodes together (the machine of
:func:`~hydrahil.machine.emulator.build_machine_emulator` from the cycle's start, the
shipped operator profiles on joysticks 0x2C and 0x2D, the controller, faults on a
schedule); :func:`run_machine_lockstep` and :func:`run_machine_realtime` run them;
:func:`machine_summary` (:mod:`.demo_summary`) reads the run.
"""
from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import can
import numpy as np

from hydrahil.bus.link import CanLink
from hydrahil.bus.node import Clock, Send, TickedNode
from hydrahil.devices.joystick import JoystickNode
from hydrahil.errors import ConfigError
from hydrahil.machine.controller import JOYSTICK_ADDRESSES, MachineController
from hydrahil.machine.controller_profiles import SIDES, operator_profiles
from hydrahil.machine.controller_reference import PRESET_CYCLES, MachineReference, profile_reference
from hydrahil.machine.demo_record import BusRecord
from hydrahil.machine.emulator import MachineEmulator, build_machine_emulator
from hydrahil.machine.emulator_faults import MachineFault, parse_fault
from hydrahil.machine.emulator_group import NodeGroup
from hydrahil.plants.machine.presets import preset
from hydrahil.plants.machine.run import MachineRun
from hydrahil.runtime.lockstep import drive_nodes
from hydrahil.runtime.realtime import TickStats

BITRATE = 250_000
#: Time the run goes on after the reference's end [s]: address claims, the last moves.
TAIL_S = 1.0


@dataclass(frozen=True)
class TimedFault:
    """``fault`` over [``start_s``, ``end_s``) [s of the run]."""

    fault: MachineFault
    start_s: float = 0.0
    end_s: float = math.inf

    def __str__(self) -> str:
        return f"{self.fault}@{self.start_s:g}" + ("" if math.isinf(self.end_s) else f"-{self.end_s:g}")


def parse_timed_fault(text: str, preset_name: str) -> TimedFault:
    """``KIND:FUNCTION[@START_S[-END_S]]`` or ``KIND[@START_S[-END_S]]`` (kinds and functions:
    :mod:`~hydrahil.machine.emulator_faults`); from the start to the end of the run by default."""
    what, _, when = text.partition("@")
    fault = parse_fault(what, preset(preset_name))
    start, _, end = when.partition("-")
    try:
        start_s = float(start) if start else 0.0
        end_s = float(end) if end else math.inf
    except ValueError:
        raise ConfigError(f"--fault {text}: after @ give START_S or START_S-END_S in seconds, got {when!r}") from None
    if not 0.0 <= start_s < end_s or math.isnan(end_s):
        raise ConfigError(f"--fault {text}: need 0 <= start < end, got {start_s:g} and {end_s:g} s")
    return TimedFault(fault, start_s, end_s)


class FaultSchedule(TickedNode):
    """A node beside the hydraulics that sends nothing: it starts each fault on the machine at its
    time and samples the plant every tick (the figure's data).

    Parameters
    ----------
    emulator : MachineEmulator
    faults : sequence of TimedFault

    Attributes
    ----------
    samples : list of tuple
        ``(t [s of the run], state list, commands array, flows array)`` per tick.
    """

    period_s = 0.01

    def __init__(self, emulator: MachineEmulator, faults: Sequence[TimedFault]):
        self.emulator = emulator
        self.pending = sorted([(f.start_s, True, f.fault) for f in faults]
                              + [(f.end_s, False, f.fault) for f in faults if math.isfinite(f.end_s)],
                              key=lambda step: step[0])
        self.phase_s: float | None = 0.0
        self.frame_due: float | None = None
        self.overruns = 0
        self.started: list[tuple[float, str]] = []
        self.samples: list[tuple[float, list[float], np.ndarray, np.ndarray]] = []
        self._start = 0.0

    def start(self, now: float, send: Send, clock: Clock | None = None) -> None:
        """Times count from ``now`` [s]."""
        self._start = now

    def on_frame(self, msg: can.Message, now: float) -> None:
        """It hears nothing."""

    def on_tick(self, now: float) -> None:
        """Start and end the faults due; sample the plant."""
        while self.pending and self.pending[0][0] <= now - self._start + 1e-9:
            _, active, fault = self.pending.pop(0)
            self.emulator.inject(fault, active)
            self.started.append((now - self._start, f"{fault} {'starts' if active else 'ends'}"))
        plant = self.emulator.plant
        self.samples.append((now - self._start, list(plant.state), plant.commands.copy(), plant.flows()))

    def machine_run(self) -> MachineRun:
        """The samples as a :class:`~hydrahil.plants.machine.run.MachineRun` (times of the run)."""
        t, states, commands, flows = zip(*self.samples, strict=True)
        return MachineRun(np.array(t), np.array(states), np.array(commands), np.array(flows),
                          self.emulator.plant.params.names)

    def stop(self, now: float) -> None:
        """Nothing to release."""

    def on_send_error(self, exc: Exception) -> None:
        """It sends nothing."""

    def duration_store(self) -> list[float]:
        """Lateness of each tick [s]."""
        return []


@dataclass
class MachineDemo:
    """The nodes of one machine run and what reads them.

    Attributes: ``preset``, ``mode``; ``emulator``; ``joysticks`` by side; ``controller``;
    ``reference``; ``schedule`` of faults; ``record`` (:class:`~.demo_record.BusRecord`);
    ``duration_s``; after a run ``wall_s`` [s] and ``stats`` (tick statistics by node).
    """

    preset: str
    mode: str
    emulator: MachineEmulator
    joysticks: dict[str, JoystickNode]
    controller: MachineController
    reference: MachineReference
    schedule: FaultSchedule
    record: BusRecord
    duration_s: float
    clock: str = ""
    wall_s: float = 0.0
    stats: dict[str, TickStats] = field(default_factory=dict)
    link: CanLink | None = None

    @property
    def start(self) -> dict[str, float]:
        """Positions the machine starts from [m or rad]."""
        return PRESET_CYCLES[self.preset][1]


def build_machine_demo(preset_name: str, mode: str = "closed-loop", faults: Sequence[TimedFault] = (),
                       seed: int = 0, duration_s: float | None = None, period_s: float = 0.02) -> MachineDemo:
    """The nodes of a run of ``preset_name``'s cycle in ``mode`` (``operator``, ``closed-loop``)."""
    if preset_name not in PRESET_CYCLES:
        raise ConfigError(f"no machine preset {preset_name!r}; presets are {', '.join(PRESET_CYCLES)}")
    params = preset(preset_name)
    _, start = PRESET_CYCLES[preset_name]
    reference = profile_reference(preset_name, scaled=mode == "closed-loop")
    emulator = build_machine_emulator(preset_name, seed=seed, positions=start)
    profiles = operator_profiles(preset_name)
    joysticks = {side: JoystickNode(profiles[side], address=JOYSTICK_ADDRESSES[side]) for side in SIDES}
    controller = MachineController(params, mode, reference, period_s=period_s)
    duration = reference.duration_s + TAIL_S if duration_s is None else duration_s
    return MachineDemo(preset_name, mode, emulator, joysticks, controller, reference,
                       FaultSchedule(emulator, faults), BusRecord(params.names, BITRATE), duration)


def run_machine_lockstep(demo: MachineDemo, seed: int = 0) -> MachineDemo:
    """Run ``demo`` in lockstep on a modelled 250 kbit/s link (seeded); its wall time in ``demo.wall_s``."""
    nodes = {**demo.emulator.nodes, **{f"joystick-{s}": j for s, j in demo.joysticks.items()},
             "controller": demo.controller, "faults": demo.schedule}
    demo.link = CanLink(BITRATE, seed=seed)
    demo.record.t0 = 0.0   # the virtual clock's start
    began = time.perf_counter()
    demo.stats = drive_nodes(nodes, demo.link, demo.duration_s, logger=demo.record)
    demo.wall_s, demo.clock = time.perf_counter() - began, "lockstep"
    return demo


def run_machine_realtime(demo: MachineDemo) -> MachineDemo:
    """Run ``demo`` in real time on python-can's in-process bus: the machine (and the fault schedule)
    as one node at 1 ms ticks, each joystick and the controller in threads of their own."""
    from hydrahil.runtime.inprocess import run_nodes

    machine = NodeGroup({**demo.emulator.nodes, "faults": demo.schedule})
    nodes = {"machine": machine, **{f"joystick-{s}": j for s, j in demo.joysticks.items()},
             "controller": demo.controller}
    began = time.perf_counter()
    demo.stats = run_nodes(nodes, demo.duration_s, logger=demo.record, logged="controller")
    demo.wall_s, demo.clock = time.perf_counter() - began, "realtime"
    return demo
