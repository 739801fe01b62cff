"""Integrating a plant on a node's ticks: one engine for the plant node and the devices.

The plant node (:class:`~hydrahil.nodes.plant_node.PlantNode`, and the valve device of a
topology), the CiA 408 valve and the CiA 402 drive each hold one :class:`PlantEngine`.
It integrates the plant with the command it holds from the last time it was advanced
up to now (never backwards), freezes it in the fail-safe once it diverged, notes the
end stops it reached and keeps the plant's trace. Other nodes (a sensor device, a CiA
406 encoder) :meth:`~PlantEngine.sample` it at their own ticks, also from their own
threads once :meth:`~PlantEngine.share_plant` put a lock around it.
"""
from __future__ import annotations

import contextlib
import math
import threading
from collections.abc import Callable

from hydrahil.plants.base import Plant, PlantDiverged
from hydrahil.trace import LabelledTrace, plant_trace

#: ``filter(signals, now)``: sampled sensor signals [DBC units] at ``now`` [s], as a node's
#: fault stages change them.
SensorFilter = Callable[[dict[str, float], float], dict[str, float]]


class PlantEngine:
    """Integrates ``plant`` up to each time it is asked for, with the command it holds.

    Parameters
    ----------
    plant : Plant
    output_units : dict of str to str
        Unit of each sensor signal (DBC units), the trace's output labels.
    skip_empty : bool
        Integrate only intervals of positive length. By default an interval of zero
        length is integrated too: an ideal spool then takes a command applied at that
        instant (the plant node and the CiA 408 valve rely on it; the CiA 402 drive skips).
    watch_sensors : bool
        Read the sensor signals after each interval, a non-finite one counting as a
        divergence, and keep them (:attr:`signals`); by default they are read when sampled.
    on_fault : callable, optional
        ``on_fault(message)``, called once when the plant diverged or :meth:`fault` was called.

    Attributes
    ----------
    trace : LabelledTrace
        Time [s] since start, the plant's states [SI], the commands it holds [SI] and its
        sensor signals [DBC units] (layout of :mod:`hydrahil.trace`); rows from :meth:`record`.
    diverged : bool
        The plant is frozen in its fail-safe: it diverged (or a node faulted it).
    fault_message : str
        Why, once diverged.
    end_stops_reached : int
        Arrivals at an end stop since :meth:`take_end_stops` was last called.
    signals : dict or None
        With ``watch_sensors``: the sensor signals after the last interval [DBC units].
    plant_lock : context manager
        Held while the plant is integrated or sampled: a lock once :meth:`share_plant`
        was called, else no lock at all.
    sensor_filter : callable or None
        ``filter(signals, now)`` applied to the signals :meth:`sensed_signals` returns.
    """

    def __init__(self, plant: Plant, output_units: dict[str, str], skip_empty: bool = False, watch_sensors: bool = False,
                 on_fault: Callable[[str], None] | None = None):
        self.plant = plant
        self.skip_empty = skip_empty
        self.watch_sensors = watch_sensors
        self.on_fault = on_fault
        self.sensor_filter: SensorFilter | None = None
        self.trace = self._empty_trace(output_units)
        self.t0 = 0.0
        self.last_advance = 0.0
        self.diverged = False
        self.fault_message = ""
        self.end_stops_reached = 0
        self._at_end_stop = False
        self.signals: dict[str, float] | None = plant.sensors() if watch_sensors else None
        self.plant_lock: contextlib.AbstractContextManager = contextlib.nullcontext()
        self.started = False

    def _empty_trace(self, output_units: dict[str, str]) -> LabelledTrace:
        plant = self.plant
        if len(plant.held_command_names) != len(self.held_commands()):
            raise ValueError(f"{plant.name}: held_command_names do not label its {len(self.held_commands())} "
                             "held commands")
        return plant_trace(dict(zip(plant.state_names, plant.state_units, strict=True)),
                           dict(zip(plant.held_command_names, plant.held_command_units, strict=True)),
                           {name: output_units.get(name, "") for name in plant.sensors()})

    def start(self, now: float) -> None:
        """Begin at ``now`` [s] with the plant in its fail-safe."""
        with self.plant_lock:
            self.t0 = self.last_advance = now
            self.plant.fail_safe()
            self.started = True

    def advance_to(self, now: float) -> None:
        """Integrate the plant from the last time it was advanced to ``now`` [s] with the
        held command (never backwards); the caller holds :attr:`plant_lock`."""
        last = self.last_advance
        if now < last or (self.skip_empty and now == last):
            return
        if not self.diverged:
            plant = self.plant
            try:
                plant.advance(now - last)
                if self.watch_sensors:
                    signals = plant.sensors()
                    if not all(math.isfinite(v) for v in signals.values()):
                        raise PlantDiverged(f"{plant.name} sensors not finite at t={plant.t:.6f} s")
                    self.signals = signals
            except PlantDiverged as exc:
                self.fault(str(exc))
            at_end = self.end_stop
            if at_end and not self._at_end_stop:
                self.end_stops_reached += 1
            self._at_end_stop = at_end
        self.last_advance = now

    def fault(self, message: str) -> None:
        """Freeze the plant in its fail-safe for the rest of the run: ``message`` says why."""
        self.diverged = True
        self.fault_message = message
        self.plant.fail_safe()
        if self.on_fault is not None:
            self.on_fault(message)

    @property
    def end_stop(self) -> bool:
        """The plant is at an end stop of its stroke (after its last interval)."""
        return bool(getattr(self.plant, "end_stop", False))

    def take_end_stops(self) -> int:
        """Arrivals at an end stop since the last call."""
        reached, self.end_stops_reached = self.end_stops_reached, 0
        return reached

    def plant_command(self) -> float:
        """The spool (or motor) command the plant holds now [SI]."""
        return getattr(self.plant, "xv_cmd", float("nan"))

    def held_commands(self) -> tuple[float, ...]:
        """Every command the plant holds now [SI]: its ``held_commands``, else :meth:`plant_command`."""
        held = getattr(self.plant, "held_commands", None)
        return (self.plant_command(),) if held is None else tuple(held)

    def record(self, now: float, outputs: tuple[float, ...]) -> None:
        """One trace row at ``now`` [s]: the plant's states and held commands, ``outputs`` [DBC units]."""
        self.trace.append((now - self.t0, *self.plant.state, *self.held_commands(), *outputs))

    def share_plant(self) -> None:
        """Let other nodes sample the plant from their threads (:meth:`sample`): lock it."""
        self.plant_lock = threading.Lock()

    def sample(self, now: float) -> dict[str, float] | None:
        """The plant's sensor signals at ``now`` [s, DBC units], integrated up to it; None once
        diverged."""
        with self.plant_lock:
            if self.started:
                self.advance_to(now)
            return self.sensed_signals(now)

    def sensed_signals(self, now: float) -> dict[str, float] | None:
        """The sensor signals [DBC units] at ``now`` [s] through :attr:`sensor_filter`; None once
        diverged. The caller holds :attr:`plant_lock`."""
        if self.diverged:
            return None
        signals = self.signals if self.watch_sensors else self.plant.sensors()
        assert signals is not None  # kept after every interval when watched
        return signals if self.sensor_filter is None else self.sensor_filter(signals, now)
