"""The plant emulator node: hold the newest valid command, integrate, sample, publish.

One tick at time t_k: integrate the plant over [t_{k-1}, t_k] with the command held
since t_{k-1}; sample its sensors, quantise and protect them through the codec and send
the sensor messages that are due; then take the newest valid command received before
t_k and hold it until t_{k+1} (zero-order hold, one cycle of transport delay for a
controller that answers within the cycle). With no valid command for
``timeout_cycles`` command cycles the spool goes to its fail-safe (closed) position and
the status frame raises ``FaultCommandTimeout``; the next valid command recovers.
"""
from __future__ import annotations

import math
from array import array
from enum import IntEnum

import can

from hydrahil.drives import Drive
from hydrahil.errors import ConfigError
from hydrahil.matrix.codec import MatrixCodec, NonFiniteSignal
from hydrahil.matrix.e2e import SHORT_COUNT_LIMIT
from hydrahil.metrics.streaming import DurationHistogram
from hydrahil.nodes.base import Node
from hydrahil.nodes.plant_engine import PlantEngine
from hydrahil.plants.base import Plant
from hydrahil.trace import LabelledTrace, values_of


class PlantState(IntEnum):
    """``PlantState`` signal of the status frame."""

    INIT = 0
    RUNNING = 1
    FAIL_SAFE = 2
    FAULT = 3


# module globals: an Enum member looked up on its class costs 0.35 us, three times a tick
_RUNNING, _FAULT = PlantState.RUNNING, PlantState.FAULT


class PlantNode(Node):
    """Emulated drive on a CAN bus.

    Parameters
    ----------
    drive : Drive
    codec : MatrixCodec
    plant : Plant
    timeout_cycles : int
        Command cycles without a valid command before the fail-safe reaction.
    record : bool
        Keep :attr:`trace`, one row every tick, for reports, and every round trip in
        :attr:`latencies` (else counted in a :class:`DurationHistogram`: constant memory).

    Attributes
    ----------
    engine : PlantEngine
        Integrates the plant on the ticks (and when a sensor device samples it).
    trace : LabelledTrace
        Time [s] since start, the plant's states [SI], the inputs it holds [SI] and its
        true sensor signals [DBC units] (layout in :mod:`hydrahil.trace`).
    """

    def __init__(self, drive: Drive, codec: MatrixCodec, plant: Plant, timeout_cycles: int = 3,
                 record: bool = True, period_s: float | None = None):
        status = [drive.plant_status] if drive.plant_status else []
        super().__init__(codec, list(drive.sensor_messages) + status, list(drive.command_messages), period_s)
        if timeout_cycles < 1:
            raise ConfigError(f"timeout_cycles must be >= 1, got {timeout_cycles}")
        self.drive = drive
        self.plant = plant
        self.sensor_codecs = [codec.by_name[n] for n in drive.sensor_messages]
        self.status_codec = codec.by_name[drive.plant_status] if drive.plant_status else None
        command_cycle = max(c.cycle_s for c in self.rx)
        self.timeout_ticks = max(1, round(timeout_cycles * command_cycle / self.period_s))
        self.state = PlantState.INIT
        self.faults = {"FaultCommandTimeout": 0, "FaultNonFinite": 0, "FaultOverrun": 0, "FaultEndStop": 0}
        self.pending: dict[str, float] | None = None
        self.ticks_since_command = 0
        self.fail_safe_entries = 0
        #: When each fail-safe was entered [s, node clock].
        self.fail_safe_at: list[float] = []
        self.last_sensor_tx: float | None = None
        self.record = record
        #: Sensor-to-command round trips [s]: every one when recording, else counted in bins.
        self.latencies: array | DurationHistogram = self.duration_store()
        self._overruns_reported = 0
        self._fail_safe_entries_reported = 0
        self.engine = PlantEngine(plant, {n: codec.signal(n).unit or "" for n in plant.sensors()},
                                  on_fault=self._enter_fault)
        self.engine.sensor_filter = self._filter_sensors
        self.trace: LabelledTrace = self.engine.trace
        #: Time of the first tick after start [s] (None: one period; a device of a topology sets it).
        self.phase_s: float | None = None
        self._output_values = values_of(self.trace.names("output"))
        self._outputs = self._no_outputs = (math.nan,) * len(self.trace.names("output"))

    def start(self, now, send, clock=None):
        super().start(now, send, clock)
        self.engine.start(now)

    def on_frame(self, msg, now):
        accepted = self.inbox.accept(msg.arbitration_id, msg.is_extended_id, msg.data, now)
        if accepted is None:
            return
        _, values = accepted
        self.pending = values
        if self.last_sensor_tx is not None:
            self.latencies.append(now - self.last_sensor_tx)
            self.last_sensor_tx = None

    def on_tick(self, now):
        self.run_stages(now)
        engine = self.engine
        with engine.plant_lock:
            engine.advance_to(now)
        self.faults["FaultEndStop"] = int(engine.end_stop)
        sensors, complete = self._sensor_frames(now) if self.state is not _FAULT else ((), False)
        self._take_command(now)
        status = None
        if self.status_codec is not None and self.due(self.status_codec.name):
            status = self.frame(self.status_codec, self._status_values(), now)
        if self.record:
            engine.record(now, self._outputs)
            self._outputs = self._no_outputs
        self.ticks += 1
        # the tick's work is done before its frames go: a receiver in the same process
        # (sharing the interpreter lock) answers them while this node waits for the next
        for msg in sensors:
            self.transmit(msg)
        if complete:
            self.last_sensor_tx = self.clock()
        if status is not None:
            self.transmit(status)

    @property
    def fault_message(self) -> str:
        """Why the plant is in FAULT (a divergence, a non-finite signal); empty before."""
        return self.engine.fault_message

    def share_plant(self) -> None:
        """Let sensor devices sample the plant from their threads (:meth:`sample`): lock it."""
        self.engine.share_plant()

    def sample(self, now: float) -> dict[str, float] | None:
        """The plant's sensor signals at ``now`` [s, DBC units] through the fault stages,
        integrated up to it; None in FAULT."""
        return self.engine.sample(now)

    def _filter_sensors(self, signals: dict[str, float], now: float) -> dict[str, float]:
        for stage in self.stages:
            signals = stage.filter_sensors(signals, now)
        return signals

    def plant_command(self) -> float:
        """The spool (or motor) command the plant holds now [SI]."""
        return self.engine.plant_command()

    def held_commands(self) -> tuple[float, ...]:
        """Every command the plant holds now [SI]."""
        return self.engine.held_commands()

    def _sensor_frames(self, now: float) -> tuple[list[can.Message], bool]:
        """The due sensor messages of the tick at ``now`` [s], encoded; and whether all of
        them encoded (a non-finite signal faults the plant: the frames before it still go)."""
        signals = self.plant.sensors()
        if self.record:
            self._outputs = self._output_values(signals)
        signals = self._filter_sensors(signals, now)
        frames: list = []
        try:
            for codec in self.sensor_codecs:
                if self.due(codec.name):
                    frames.append(self.frame(codec, signals, now))
        except NonFiniteSignal as exc:
            self.engine.fault(str(exc))
            return frames, False
        return frames, True

    def _take_command(self, now):
        if self.pending is not None:
            if self.state is not _FAULT:
                self.plant.apply_command(self.pending)
                self.state = _RUNNING
                self.faults["FaultCommandTimeout"] = 0
            self.pending = None
            self.ticks_since_command = 0
            return
        self.ticks_since_command += 1
        if self.ticks_since_command >= self.timeout_ticks and self.state is _RUNNING:
            self.plant.fail_safe()
            self.state = PlantState.FAIL_SAFE
            self.faults["FaultCommandTimeout"] = 1
            self.fail_safe_entries += 1
            self.fail_safe_at.append(now)
            self.inbox.reset_counters()  # a restarted controller's counter jump is no loss

    def _enter_fault(self, message: str) -> None:
        """The engine froze the plant (diverged, or a signal not finite): FAULT for the rest of the run."""
        self.state = PlantState.FAULT
        self.faults["FaultNonFinite"] = 1

    def _status_values(self):
        self.faults["FaultOverrun"] = int(self.overruns > self._overruns_reported)
        self._overruns_reported = self.overruns
        # a fail-safe entered since the last status frame is reported even when already over
        timeout = self.faults["FaultCommandTimeout"] or self.fail_safe_entries > self._fail_safe_entries_reported
        self._fail_safe_entries_reported = self.fail_safe_entries
        return {"PlantState": int(self.state), **self.faults, "FaultCommandTimeout": int(timeout),
                **self.rejection_signals(), "Overruns": min(self.overruns, SHORT_COUNT_LIMIT)}
