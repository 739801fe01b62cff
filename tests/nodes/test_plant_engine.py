"""The one plant engine of the plant node and the CANopen devices: advance to now with the
held command, freeze on divergence, end-stop arrivals, trace, sampling."""
from __future__ import annotations

import math
import threading

from hydrahil.nodes.plant_engine import PlantEngine
from hydrahil.plants.base import Plant


class Ramp(Plant):
    """x' = u, an end stop at x >= 1, diverging once x passes ``blow_up``."""

    name = "ramp"
    state_names, state_units = ("x",), ("m",)
    held_command_names, held_command_units = ("u",), ("m/s",)

    def __init__(self, blow_up: float = math.inf):
        super().__init__()
        self.state = [0.0]
        self.u = 0.0
        self.blow_up = blow_up
        self.intervals: list[float] = []

    @property
    def held_commands(self) -> tuple[float, ...]:
        return (self.u,)

    @property
    def end_stop(self) -> bool:
        return self.state[0] >= 1.0

    def apply_command(self, signals):
        self.u = signals["u"]

    def fail_safe(self):
        self.u = 0.0

    def sensors(self):
        return {"Position": self.state[0]}

    def _advance(self, dt):
        self.intervals.append(dt)
        x = self.state[0] + self.u * dt
        self.state[0] = math.nan if x > self.blow_up else min(x, 1.0)


def test_integrates_with_the_held_command_up_to_now_and_never_back():
    plant = Ramp()
    engine = PlantEngine(plant, {"Position": "m"})
    engine.start(1.0)
    plant.apply_command({"u": 2.0})
    engine.advance_to(1.25)
    engine.advance_to(1.0)           # backwards: nothing
    engine.advance_to(1.25)          # an empty interval, integrated by default
    assert plant.intervals == [0.25, 0.0]
    assert plant.state == [0.5]
    skipping = PlantEngine(Ramp(), {}, skip_empty=True)
    skipping.start(0.0)
    skipping.advance_to(0.0)
    assert skipping.plant.intervals == []


def test_a_divergence_freezes_the_plant_in_its_fail_safe_and_says_why_once():
    plant = Ramp(blow_up=0.3)
    faults: list[str] = []
    engine = PlantEngine(plant, {}, on_fault=faults.append)
    engine.start(0.0)
    plant.apply_command({"u": 1.0})
    engine.advance_to(0.2)
    assert not engine.diverged and engine.sample(0.2) == {"Position": 0.2}
    engine.advance_to(0.5)
    assert engine.diverged and plant.u == 0.0 and len(faults) == 1 and "not finite" in faults[0]
    assert engine.sample(0.6) is None
    assert plant.intervals == [0.2, 0.0, 0.3]   # the sample's empty interval; frozen after the divergence
    assert len(faults) == 1


def test_watched_sensors_count_a_non_finite_signal_as_a_divergence():
    plant = Ramp()
    engine = PlantEngine(plant, {}, watch_sensors=True)
    engine.start(0.0)
    plant.sensors = lambda: {"Position": math.inf}
    engine.advance_to(0.1)
    assert engine.diverged and "sensors not finite" in engine.fault_message


def test_end_stop_arrivals_are_counted_once_each_and_taken():
    plant = Ramp()
    engine = PlantEngine(plant, {})
    engine.start(0.0)
    plant.apply_command({"u": 10.0})
    engine.advance_to(0.2)           # arrives
    engine.advance_to(0.3)           # stays: no new arrival
    assert engine.end_stop and engine.take_end_stops() == 1 and engine.take_end_stops() == 0
    plant.apply_command({"u": -1.0})
    engine.advance_to(0.4)           # leaves
    plant.apply_command({"u": 10.0})
    engine.advance_to(0.5)           # arrives again
    assert engine.take_end_stops() == 1


def test_records_the_trace_rows_from_start_and_samples_under_a_lock_once_shared():
    plant = Ramp()
    engine = PlantEngine(plant, {"Position": "m"})
    engine.start(2.0)
    plant.apply_command({"u": 1.0})
    engine.advance_to(2.5)
    engine.record(2.5, (0.5,))
    assert engine.trace.names() == ("t", "x", "u", "Position")
    assert engine.trace.to_numpy().tolist() == [[0.5, 0.5, 1.0, 0.5]]
    engine.share_plant()
    assert isinstance(engine.plant_lock, type(threading.Lock()))
    assert engine.sample(2.75) == {"Position": 0.75}
