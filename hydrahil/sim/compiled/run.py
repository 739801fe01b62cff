"""One lockstep run by the compiled loop, and its result: the fields of
:class:`~hydrahil.lockstep_run.LockstepRun` that tables and judgements read."""
from __future__ import annotations

import copy
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hydrahil.sim.compiled import loop
from hydrahil.sim.compiled.codec import PLANT_SIGNALS
from hydrahil.sim.compiled.fmu_plant import FmuCalls, fmu_calls, no_fmu
from hydrahil.sim.compiled.laws import NO_MODEL, NO_PUMP_MODEL, gains_row, law_scratch
from hydrahil.sim.compiled.link import LinkSettings, link_scratch
from hydrahil.sim.compiled.loop import (
    DONE,
    N_OUT,
    OUT_CONTROLLER_STATE,
    OUT_CONTROLLER_TICKS,
    OUT_CORRUPTED,
    OUT_DROPPED,
    OUT_FAIL_SAFE,
    OUT_FMU_OVERRUNS,
    OUT_FMU_STEPS,
    OUT_OUTCOME,
    OUT_OVERFLOW,
    OUT_PLANT_STATE,
    OUT_PLANT_TICKS,
    OUT_STALE,
    OUT_STEPS,
    OUT_TX,
    PLANT_FMU,
    PLANT_PUMP_CYLINDER,
    Outputs,
    PlantStart,
    node_scratch,
)
from hydrahil.sim.compiled.plan import RunSpec, compiled_plan

#: Simulated time of the run :func:`prepare` makes to have the loop compiled [s].
PREPARE_S = 0.01


@dataclass(frozen=True)
class CompiledPlant:
    """The plant node after a compiled run: what sweeps and studies read of it."""

    state: object  # PlantState
    fail_safe_entries: int
    ticks: int
    codec: object
    drive: object
    plant: object = None  # the FmuPlant of an FMU run (its step times, overruns, failure), else None


@dataclass(frozen=True)
class CompiledController:
    """The controller node after a compiled run: its law-step trace and counters."""

    trace: object  # LabelledTrace, the controller's layout
    drive: object
    state: object  # ControllerState
    steps: int
    stale_entries: int
    ticks: int


@dataclass(frozen=True)
class CompiledLink:
    """The link after a compiled run: its counters and the wire time of every frame."""

    bitrate: float
    dropped: int
    corrupted: int
    tx_overflow: int
    intervals: np.ndarray  # (n, 2) start and end of every frame put on the wire [s]

    def busy_intervals(self) -> np.ndarray:
        """(start, end) of every frame put on the wire, shape (n, 2) [s]."""
        return self.intervals

    @property
    def busy_time_s(self) -> float:
        """Total time the bus was occupied, interframe spaces included [s] (as :attr:`CanLink.busy_time_s`)."""
        if not len(self.intervals):
            return 0.0
        return float(np.sum(self.intervals[:, 1] - self.intervals[:, 0]))


@dataclass(frozen=True)
class CompiledRun:
    """One lockstep run done by the compiled loop: the fields of
    :class:`~hydrahil.lockstep_run.LockstepRun` that tables and judgements read."""

    spec: object
    plant: CompiledPlant
    controller: CompiledController
    link: CompiledLink
    wall_s: float
    faults: None = None


def prepare(specs: Sequence[RunSpec]) -> int:
    """Build the plans of ``specs`` and load the compiled loop and the plant kernels in this
    process before any run, so worker processes forked afterwards start with them; how many
    of ``specs`` the compiled loop takes (one that outgrows its queues still goes back)."""
    from hydrahil import jit

    plans = [compiled_plan(spec) for spec in specs]
    jit.resolve_kernels()
    first = next((spec for spec, plan in zip(specs, plans, strict=False) if not isinstance(plan, str)), None)
    if first is None:
        return 0
    # numba compiles (or loads) the loop at its first call, for the types of its arguments
    run_compiled(replace(first, duration_s=PREPARE_S))
    return sum(not isinstance(plan, str) for plan in plans)


def plant_start(plant_kind: int, plant: Any) -> PlantStart:
    """The :class:`~hydrahil.sim.compiled.loop.PlantStart` of the made ``plant`` of ``plant_kind``."""
    values = tuple(plant.params.kernel_values)
    state = np.array(plant.state, dtype=float)
    if plant_kind == PLANT_PUMP_CYLINDER:
        return PlantStart(NO_MODEL, values, state)
    return PlantStart(values, NO_PUMP_MODEL, state)


def run_compiled(spec: RunSpec, law_gains: np.ndarray | Sequence[float] | None = None) -> CompiledRun | None:
    """``spec``'s lockstep run through the compiled loop, or None when the node engine must run it
    (see :func:`~hydrahil.sim.compiled.plan.compiled_plan`; also a run that leaves what the
    loop models, e.g. a diverging plant).

    ``law_gains``: the law's gain row for this run instead of the spec's (a gain search's
    candidate; :func:`~hydrahil.sim.compiled.laws.printed_gains_row` for robust-pi-printed); by
    default the plan's law with the spec's :meth:`~hydrahil.run_spec.RunSpec.law_gains` set on it."""
    plan = compiled_plan(spec)
    if isinstance(plan, str):
        return None
    if law_gains is None and spec.law_gains():  # the plan is shared by every candidate's gains
        law = copy.copy(plan.controller_node.law)
        spec.set_law_gains(law)
        law_gains = gains_row(law)
    from hydrahil.nodes.controller_node import ControllerState
    from hydrahil.nodes.plant_node import PlantState
    from hydrahil.trace import controller_trace

    engine = loop.engine()
    if engine is None:
        return None
    wall = time.perf_counter()
    link = spec.link
    nodes = plan.nodes
    duration, bitrate = spec.duration_s, link.bitrate
    assert duration is not None and bitrate is not None  # compiled_plan refuses a spec without either
    plant_ticks = int(duration / nodes.plant_period) + 2
    controller_ticks = int(duration / nodes.controller_period) + 2
    frames = (nodes.n_sensors + 1) * plant_ticks + (2 * nodes.n_commands + 1) * (controller_ticks + plant_ticks) + 16
    draws_needed = bool(link.drop or link.corrupt or link.jitter_s)
    draws = np.random.default_rng(link.seed).random((frames, 4)) if draws_needed else np.empty((0, 4))
    settings = LinkSettings(float(bitrate), float(link.latency_s), float(link.jitter_s), float(link.drop),
                            float(link.corrupt), -1 if link.tx_queue_depth is None else int(link.tx_queue_depth),
                            draws, draws_needed)
    outputs = Outputs(np.empty((plant_ticks + controller_ticks, 4)), np.empty((frames, 2)),
                      np.zeros(N_OUT, dtype=np.int64))
    law = plan.law if law_gains is None else plan.law._replace(gains=np.asarray(law_gains, dtype=float))
    if nodes.plant_kind == PLANT_FMU:
        fmu_plant = spec.make_plant()
        fmu_plant.fail_safe()  # PlantEngine.start
        fmu = fmu_calls(fmu_plant, PLANT_SIGNALS, plant_ticks)
        start = PlantStart(NO_MODEL, NO_PUMP_MODEL, np.zeros(5))
    else:
        fmu_plant, fmu = None, no_fmu()
        start = plant_start(nodes.plant_kind, spec.drive.make_plant(params=dict(spec.params), x0=spec.x0))
    try:
        engine(float(duration), plan.codec, plan.e2e, plan.wire, nodes, law, start, settings, outputs,
               link_scratch(), node_scratch(len(plan.codec.msg_length), law_scratch(law)), fmu)
    except (ArithmeticError, ValueError):  # the plant's integration failed: the node engine says how
        return None
    except Exception as exc:  # numba compiles at the first call: a typing or lowering error shows here
        loop.give_up(exc)
        return None
    out = outputs.out
    if out[OUT_OUTCOME] != DONE:
        return None
    if fmu_plant is not None:
        _finish_fmu(fmu_plant, fmu, out)
    node = plan.controller_node
    layout = controller_trace({n: node.trace.unit(n) for n in node.trace.tracked()},
                              {n: node.trace.unit(n) for n in node.trace.names("command")})
    layout.extend(outputs.trace[:out[OUT_STEPS]])
    wall = time.perf_counter() - wall
    return CompiledRun(
        spec,
        CompiledPlant(PlantState(int(out[OUT_PLANT_STATE])), int(out[OUT_FAIL_SAFE]), int(out[OUT_PLANT_TICKS]),
                      plan.plant_node.codec, spec.drive, fmu_plant),
        CompiledController(layout, spec.drive, ControllerState(int(out[OUT_CONTROLLER_STATE])), int(out[OUT_STEPS]),
                           int(out[OUT_STALE]), int(out[OUT_CONTROLLER_TICKS])),
        CompiledLink(float(bitrate), int(out[OUT_DROPPED]), int(out[OUT_CORRUPTED]), int(out[OUT_OVERFLOW]),
                     outputs.tx_times[:out[OUT_TX]]),  # a view: the buffer is this run's own
        wall)


def _finish_fmu(plant: Any, fmu: FmuCalls, out: np.ndarray) -> None:
    """The FMU plant as :class:`~hydrahil.plants.fmu.FmuPlant` is after the node engine's run:
    its outputs, time, held command, step wall times, overruns and whether it failed."""
    failed = out[OUT_PLANT_STATE] == loop.PLANT_STATE_FAULT
    plant.state, plant.t, plant.failed = fmu.output_values.tolist(), float(fmu.time[0]), bool(failed)
    plant.held_commands = [0.0] if failed else fmu.command_values.tolist()
    for spent in fmu.durations[:out[OUT_FMU_STEPS]]:
        plant.step_durations.append(float(spent))
    plant.overruns = int(out[OUT_FMU_OVERRUNS])
