"""The emulated machine's hydraulics as a node, and what the bus devices read from it.

:class:`HydraulicsNode` advances a :class:`~hydrahil.plants.machine.plant.MachinePlant`
at its own tick (1 ms) and sends nothing. The devices around it see the machine through
small views: :class:`SectionFlow` (a valve section's :data:`~hydrahil.devices.aux_valve.FlowModel`:
the command in, the section's flows and pressures out), :class:`PumpView` (the pump
controller's :class:`~hydrahil.devices.pump_controller.PumpModel`) and the position and
pressure readers. They read the plant's state and its flow array (:mod:`~hydrahil.plants.machine.layout`),
which is evaluated once per tick, when first asked for.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable

import can
import numpy as np

from hydrahil.bus.node import Clock, Send, TickedNode
from hydrahil.devices.aux_valve import SectionReading
from hydrahil.devices.pump_controller import PumpReading
from hydrahil.machine.emulator_ahead import TicksAhead
from hydrahil.plants.machine import layout as L
from hydrahil.plants.machine.plant import MachinePlant, SectionStatus, command_signal

PERIOD_S = 1e-3
#: Longest interval integrated in one step [s]: a wall-clock driver that fell behind catches up in such steps.
MAX_STEP_S = 0.02
#: Longest interval one tick catches up [s]; beyond it the plant's time falls behind the clock (counted).
MAX_CATCH_UP_S = 1.0


class HydraulicsNode(TickedNode):
    """Advances the machine plant on its own clock; sends no frames.

    Parameters
    ----------
    plant : MachinePlant
    period_s : float
        Tick of its clock [s].
    drift_ppm : float
        Clock error [ppm].

    Attributes
    ----------
    defer : bool
        On a virtual clock, integrate the held ticks when the plant is next looked at (True)
        rather than at each tick: the same states either way.
    """

    def __init__(self, plant: MachinePlant, period_s: float = PERIOD_S, drift_ppm: float = 0.0):
        self._plant = plant
        self.period_s = period_s * (1.0 + drift_ppm * 1e-6)
        self.phase_s: float | None = None
        self.frame_due: float | None = None
        self.overruns = 0
        self.ticks = 0
        self.catch_ups = 0
        self.time_lost_s = 0.0
        self._last: float | None = None
        self._flows: np.ndarray | None = None
        self.defer = True
        self._deferred = False
        self._held: list[float] = []   # intervals ticked but not yet integrated [s]
        self._schedule: tuple[float, float, Callable[[], int] | None] | None = None
        self.ahead: TicksAhead | None = None
        self._ticks_at_start = 0
        self._ticks_run: Callable[[], int] | None = None   # the driver leaves the ticks to the node
        self._made = 0   # ticks made since start of those the driver left

    @property
    def plant(self) -> MachinePlant:
        """The plant, integrated through the last tick."""
        ticks_run = self._ticks_run
        if self._held or (ticks_run is not None and ticks_run() > self._made):
            self.integrate_held()
        return self._plant

    def start(self, now: float, send: Send, clock: Clock | None = None) -> None:
        """Integrate from ``now`` [s].

        On a virtual clock (lockstep: ``clock.virtual``) the ticks' intervals are integrated when
        the plant is next looked at, all in one compiled call (:meth:`MachinePlant.advance_each`):
        the same states as integrating at every tick. On the wall clock each tick integrates.
        """
        self._last = now
        self._deferred = self.defer and bool(getattr(clock, "virtual", False))
        self._ticks_at_start = self.ticks
        schedule, self._schedule = self._schedule, None
        self.ahead, self._ticks_run, self._made = None, None, 0
        if self._deferred and schedule is not None:
            phase, period, self._ticks_run = schedule
            self.ahead = TicksAhead(phase, period)

    def tick_schedule(self, phase_s: float, period_s: float, ticks_run: Callable[[], int] | None = None) -> bool:
        """The driver ticks this node at ``phase_s + n * period_s`` [s] from the next start on: on a
        virtual clock the coming ticks are integrated ahead (:class:`~.emulator_ahead.TicksAhead`).

        With ``ticks_run`` (how many ticks the driver has made by now) and intervals short enough
        to be held, the node makes its ticks itself when it is next looked at (returns True):
        they only hold their intervals. :attr:`ticks` then counts them as of the last look.
        """
        lazy = (ticks_run is not None and self.defer and 0.0 < phase_s <= MAX_STEP_S / 2
                and 0.0 < period_s <= MAX_STEP_S / 2)
        self._schedule = (phase_s, period_s, ticks_run if lazy else None)
        return lazy

    def on_frame(self, msg: can.Message, now: float) -> None:
        """The hydraulics hear no frames: their devices do."""

    def accepts_frame(self, can_id: int, extended: bool, remote: bool) -> bool:
        """None: the link hands the hydraulics no frame."""
        return False

    def watch_filter(self, changed: Callable[[], None]) -> None:
        """:meth:`accepts_frame`'s answer never changes: ``changed`` is never called."""

    def on_tick(self, now: float) -> None:
        """Integrate the plant to ``now`` [s] with the commands its sections hold."""
        self._tick(now)

    def _tick(self, now: float) -> None:
        last = now - self.period_s if self._last is None else self._last
        dt = now - last
        if self._deferred and 0.0 < dt <= MAX_STEP_S:
            self._held.append(dt)
            self._last = now
            self.ticks += 1
            return
        plant = self.plant
        if dt > MAX_STEP_S:
            self.catch_ups += 1
            if dt > MAX_CATCH_UP_S:
                self.time_lost_s += dt - MAX_CATCH_UP_S
                dt = MAX_CATCH_UP_S
            while dt > MAX_STEP_S:
                plant.advance(MAX_STEP_S)
                dt -= MAX_STEP_S
        if dt > 0.0:
            plant.advance(dt)
            self._flows = None
        self._last = now
        self.ticks += 1

    def integrate_held(self) -> None:
        """Make the ticks the driver left to the node, then integrate the ticks held (lockstep), from
        the ticks integrated ahead when the driver gave the schedule."""
        if self._ticks_run is not None:
            self._make_ticks()
        if not self._held:
            return
        held, self._held = self._held, []
        self._flows = None
        if self.ahead is None:
            self._plant.advance_each(held)
        else:
            assert self._last is not None, "a tick was held, so the node started"
            self.ahead.advance(self._plant, held, self.ticks - self._ticks_at_start, self._last)

    def _make_ticks(self) -> None:
        """The ticks the driver has made by now (:meth:`tick_schedule`), at its times."""
        assert self._ticks_run is not None and self.ahead is not None, "the driver left the ticks to the node"
        run, phase, period = self._ticks_run(), self.ahead.phase_s, self.ahead.period_s
        while self._made < run:
            self._tick(phase + self._made * period)   # the driver's time of that tick
            self._made += 1

    def stop(self, now: float) -> None:
        """Integrate what the last ticks held."""
        if self._held or self._ticks_run is not None:
            self.integrate_held()

    def on_send_error(self, exc: Exception) -> None:
        """It sends nothing."""

    def flows(self) -> np.ndarray:
        """The plant's flow array at the last tick (:meth:`MachinePlant.flows`, evaluated once per tick)."""
        plant = self.plant   # integrates the held ticks first
        if self._flows is None:
            self._flows = plant.flows()
        return self._flows

    def invalidate(self) -> None:
        """Drop the flow array: the plant's parameters changed."""
        self._flows = None

    def function_state(self, index: int, entry: int) -> float:
        """State ``entry`` (:mod:`~hydrahil.plants.machine.layout`: POSITION, RATE, ...) of function ``index``."""
        return self.plant.state[L.PUMP_STATES + index * L.FUNCTION_STATES + entry]

    def summary(self) -> dict:
        """Ticks, catch-ups, time lost [s], and the plant's positions and pump figures now."""
        sensors = self.plant.sensors()
        keep = ("Position", "PumpPressure", "PumpFlow", "LSPressure", "PumpDisplacement")
        return {"ticks": self.ticks, "catch_ups": self.catch_ups, "time_lost_s": self.time_lost_s, "t": self.plant.t,
                **{k: v for k, v in sensors.items() if k.endswith(keep)}}


class SectionFlow:
    """A valve section's hydraulics in the plant: the :data:`~hydrahil.devices.aux_valve.FlowModel` of one function.

    Float (both ports to tank) is held as a closed section: the model has no float position.
    """

    def __init__(self, hydraulics: HydraulicsNode, name: str):
        self.hydraulics = hydraulics
        self.name = name
        params = hydraulics.plant.params
        self.index = params.names.index(name)
        self.signal = command_signal(name)
        function = params.functions[self.index]
        self.rated = function.flow_a, function.flow_b   # the section's own, whatever a fault does to it later
        self.held: float | None = None

    def __call__(self, command_percent: float, floating: bool, now: float) -> SectionReading:
        command = 0.0 if floating else command_percent
        if command != self.held:
            self.held = command
            self.hydraulics.plant.apply_command({self.signal: command})
        flows = self.hydraulics.flows()
        status = self.status(flows)
        percent = self.flow_percent(status)
        limited = flows[L.SATURATED] > 0.5 and abs(command) > 0.0
        return SectionReading(percent, -percent, status.pressure_a, status.pressure_b, 0.0, limited=bool(limited))

    def status(self, flows: np.ndarray | None = None) -> SectionStatus:
        """The section's status in the plant now."""
        return self.hydraulics.plant.section_status(self.name, flows)

    def flow_percent(self, status: SectionStatus) -> float:
        """Flow into the extend port (A) in % of the section's rated flow that way; negative into B."""
        return 100.0 * status.flow / (self.rated[0] if status.flow >= 0.0 else self.rated[1])


class PumpView:
    """The pump of the plant as the pump controller sees it (:class:`~hydrahil.devices.pump_controller.PumpModel`).

    Its limits replace the plant's pump parameters: the cut-off, and the displacement scaled
    by the flow fraction (the maximum flow at the same speed).
    """

    def __init__(self, hydraulics: HydraulicsNode):
        self.hydraulics = hydraulics
        self.own = hydraulics.plant.params
        self.flow_fraction = 1.0

    def set_own(self) -> None:
        """The plant's present parameters become the pump's own (after a fault changed them)."""
        self.own = self.hydraulics.plant.params

    def set_limits(self, cutoff_pa: float | None, flow_fraction: float) -> None:
        """Hold the pump at ``cutoff_pa`` [Pa] (None: its own) and ``flow_fraction`` of its own maximum flow."""
        pump = self.own.pump
        cutoff = pump.cutoff if cutoff_pa is None else min(pump.cutoff, max(cutoff_pa, pump.margin))
        self.flow_fraction = min(1.0, max(flow_fraction, 1e-3))
        limited = dataclasses.replace(pump, cutoff=cutoff, displacement=pump.displacement * self.flow_fraction)
        self.hydraulics.plant.params = dataclasses.replace(self.own, pump=limited)
        self.hydraulics.invalidate()

    def pump_reading(self) -> PumpReading:
        """The pump now."""
        plant = self.hydraulics.plant
        flows, pump, state = self.hydraulics.flows(), plant.params.pump, plant.state
        ls = float(flows[L.LS_PRESSURE])
        pressure_limited = flows[L.RELIEF_FLOW] > 0.0 or (pump.kind == "load-sensing" and ls + pump.margin >= pump.cutoff)
        return PumpReading(pressure_pa=state[L.PUMP_PRESSURE], ls_pressure_pa=ls, flow_m3_s=float(flows[L.PUMP_FLOW]),
                           displacement=state[L.PUMP_EPS] * self.flow_fraction,
                           flow_limited=bool(flows[L.SATURATED] > 0.5), pressure_limited=bool(pressure_limited))

    def pressures(self) -> tuple[float, float]:
        """Pump outlet and LS line pressures [Pa] (what the pressure transducers see)."""
        return self.hydraulics.plant.state[L.PUMP_PRESSURE], float(self.hydraulics.flows()[L.LS_PRESSURE])


class PositionView:
    """A function's position and velocity in the plant [m, m/s or rad, rad/s]."""

    def __init__(self, hydraulics: HydraulicsNode, name: str):
        self.hydraulics = hydraulics
        self.index = hydraulics.plant.params.names.index(name)
        self._at = L.PUMP_STATES + self.index * L.FUNCTION_STATES

    def __call__(self) -> tuple[float, float]:
        state = self.hydraulics.plant.state
        return state[self._at + L.POSITION], state[self._at + L.RATE]
