"""The controller node: decode and check sensor frames, run the law, send the command.

Two triggers: ``event`` runs the law as soon as a new valid frame of every sensor
message has arrived since the last run (the lowest latency a CAN ECU can reach);
``cycle`` runs it on the node's own clock with the newest values. When no complete
valid sensor set arrived for ``stale_cycles`` sensor cycles, the node sends a zero
command every cycle, raises ``StaleSensors`` and freezes the law; the next valid set
recovers by itself. The reference starts at the first valid sensor set.

Readings of different devices pair by age: every law step records the spread of the
receive times of the readings it used (:attr:`ControllerNode.pairing_spread`) and
counts steps with a reading older than one sensor cycle. With a pairing window, an
event-triggered step waits until every reading is younger than the window (a lost
frame of one device would otherwise pair the other's newest reading with a reading a
cycle old from then on); a set that stays inconsistent for a sensor cycle runs anyway
and is counted in :attr:`ControllerNode.pairings_forced`.
"""
from __future__ import annotations

import math
from array import array
from collections.abc import Callable
from enum import IntEnum

from hydrahil.controllers.base import ControlLaw
from hydrahil.controllers.references import check_reference_axes
from hydrahil.drives import Drive
from hydrahil.errors import ConfigError
from hydrahil.matrix.codec import MatrixCodec, NonFiniteSignal
from hydrahil.matrix.e2e import SHORT_COUNT_LIMIT
from hydrahil.metrics.streaming import DurationHistogram, TrackingAccumulator
from hydrahil.nodes.base import Node
from hydrahil.nodes.law_steps import LawStepRecorder
from hydrahil.trace import controller_trace, values_of

TRIGGERS = ("event", "cycle")
#: A reference r(t) [SI], t from the first valid sensor set [s]: one value per tracked signal.
ReferenceFunction = Callable[[float], "float | tuple[float, ...]"]


class ControllerState(IntEnum):
    """``ControllerState`` signal of the heartbeat frame."""

    INIT = 0
    RUNNING = 1
    STALE = 2


_RUNNING, _STALE = ControllerState.RUNNING, ControllerState.STALE  # no Enum lookup per frame


class ControllerNode(LawStepRecorder, Node):
    """A control law on a CAN bus.

    Parameters
    ----------
    drive : Drive
    codec : MatrixCodec
    law : ControlLaw
        Its ``cycle_s`` is the node's cycle.
    reference : callable
        r(t) [SI], t from the first valid sensor set [s]: a float for a drive with one
        tracked signal, a tuple of one value per tracked signal otherwise.
    trigger : {"event", "cycle"}
    stale_cycles : int
        Sensor cycles without a complete valid set before the zero command.
    record : bool
        Keep :attr:`trace`, one row every law step (:attr:`tracking` is kept either way).
    pairing_window_s : float or None
        Age window [s] of the ``pairing``; None: the newest reading of each message,
        whatever its age.
    pairing : {"window", "extrapolate"}
        With a window: ``window`` holds an event-triggered law step until every reading
        is younger than the window; ``extrapolate`` runs it and extrapolates each older
        reading linearly to the step's time from its last two readings. Either runs a
        step when the message that last completed a set arrives and the set is short
        only of frames lost this cycle.

    Attributes
    ----------
    trace : LabelledTrace
        Time [s] since the reference started, the reference and the received value of
        each tracked signal and the commands sent [DBC units] (layout in
        :mod:`hydrahil.trace`).

    Raises
    ------
    ConfigError
        The reference has not one value per tracked signal.
    """

    def __init__(self, drive: Drive, codec: MatrixCodec, law: ControlLaw, reference: ReferenceFunction, trigger: str = "event",
                 stale_cycles: int = 3, record: bool = True, pairing_window_s: float | None = None,
                 pairing: str = "window"):
        if trigger not in TRIGGERS:
            raise ConfigError(f"trigger must be one of {TRIGGERS}, got {trigger!r}")
        status = [drive.controller_status] if drive.controller_status else []
        super().__init__(codec, list(drive.command_messages) + status, list(drive.sensor_messages),
                         period_s=law.cycle_s)
        self.drive = drive
        self.law = law
        self.reference = reference
        self.trigger = trigger
        self._on_event = trigger == "event"
        self.command_codecs = [codec.by_name[n] for n in drive.command_messages]
        self.status_codec = codec.by_name[drive.controller_status] if drive.controller_status else None
        if self.status_codec is not None:
            self.every[self.status_codec.name] = max(1, round(self.status_codec.cycle_s / self.period_s))
        sensor_cycle = max(c.cycle_s for c in self.rx)
        self._next_frame_s = min(c.cycle_s for c in self.rx)
        #: When the next sensor frame is due on the node's clock [s] (None: unknown), for
        #: a real-time driver that polls for it (:mod:`hydrahil.runtime.realtime`).
        self.frame_due: float | None = None
        self.stale_after_s = stale_cycles * sensor_cycle
        self.sensor_cycle_s = sensor_cycle
        self.pairing_window_s = pairing_window_s
        self.pairing = pairing
        #: Per sensor message: receive time [s] and values of the reading before the newest.
        self.previous: dict[str, tuple[float, dict]] = {}
        self._newest: dict[str, dict] = {}
        self.pairings_extrapolated = 0
        #: The message whose reading last completed a set: its arrival is when a step is due.
        self.closing: str | None = None
        #: Law steps run when the closing message came but a frame of another had been lost.
        self.steps_with_missed_frames = 0
        #: Receive time of the newest valid reading of each sensor message [s].
        self.received_at = {c.name: -math.inf for c in self.rx}
        #: Receive-time spread of the readings each law step used [s].
        self.pairing_spread = array("d") if record else DurationHistogram()
        #: Law steps run with a reading older than one sensor cycle.
        self.stale_pairings = 0
        self.pairings_held = 0
        self.pairings_forced = 0
        self._held_since: float | None = None
        self.state = ControllerState.INIT
        self.signals: dict[str, float] = {}
        self.fresh: set[str] = set()
        self.sensor_names = {c.name for c in self.rx}
        self.last_valid_set = None
        self.t_ref0 = None
        self.steps = 0
        self.stale_entries = 0
        self.law_errors = 0
        self.zero_command = {name: 0.0 for c in self.command_codecs for name in c.signal_names}
        self.record = record
        tracked = self.trace_signals()
        check_reference_axes(reference, tracked)
        self.trace = controller_trace({n: codec.signal(n).unit or "" for n in tracked},
                                      {n: codec.signal(n).unit or "" for n in self.zero_command})
        self._tracked_values = values_of(tracked)  # built once, used every law step
        self.tracking = TrackingAccumulator(len(tracked), drive.position_bounds)
        self._command_values = values_of(self.zero_command)

    def on_frame(self, msg, now):
        accepted = self.inbox.accept(msg.arbitration_id, msg.is_extended_id, msg.data, now)
        if accepted is None:
            return
        codec, values = accepted
        name = codec.name
        self.frame_due = now + self._next_frame_s
        self.signals.update(values)
        if self.pairing_window_s is not None:
            if name in self._newest:
                self.previous[name] = (self.received_at[name], self._newest[name])
            self._newest[name] = values
        self.received_at[name] = now
        self.fresh.add(name)
        if self.fresh >= self.sensor_names:
            if self.pairing_window_s is not None and self.pairing == "window" and not self._consistent(now):
                return
            self.closing = name
            self.fresh.clear()
            self.last_valid_set = now
            if self.t_ref0 is None:
                self.t_ref0 = now
            self.state = _RUNNING
            if self._on_event:
                self._control(now)
        elif self.pairing_window_s is not None and name == self.closing and self._missed_only(now):
            self.fresh.clear()
            self.steps_with_missed_frames += 1
            if self._on_event and self.state is _RUNNING:
                self._control(now)

    def on_tick(self, now):
        self.run_stages(now)
        if self.state is _RUNNING and now - self.last_valid_set > self.stale_after_s:
            self.state = _STALE
            self.stale_entries += 1
            self.inbox.reset_counters()  # a restarted plant's counter jump is no loss
        if self.state is _RUNNING:
            if self.trigger == "cycle":
                self._control(now)
        else:
            self._send_commands(self.zero_command, now)
        if self.status_codec is not None and self.due(self.status_codec.name):
            self.emit(self.status_codec, self._status_values(), now)
        self.ticks += 1

    def _consistent(self, now: float) -> bool:
        """Whether every reading is within the pairing window of ``now`` [s] (or has waited a
        sensor cycle for it: then the step runs anyway, counted)."""
        window = self.pairing_window_s
        if window is None or now - min(self.received_at.values()) <= window:
            self._held_since = None
            return True
        if self._held_since is None:
            self._held_since = now
        if now - self._held_since < self.sensor_cycle_s:
            self.pairings_held += 1
            return False
        self._held_since = None
        self.pairings_forced += 1
        return True

    def _missed_only(self, now: float) -> bool:
        """Whether the set is short only of frames lost this cycle: every reading younger than
        a sensor cycle plus the window at ``now`` [s]."""
        window = self.pairing_window_s or 0.0
        return now - min(self.received_at.values()) <= self.sensor_cycle_s + window

    def _extrapolated(self, now: float) -> dict[str, float]:
        """The signals with each reading older than the pairing window extrapolated to ``now`` [s]."""
        signals = self.signals
        window = self.pairing_window_s
        for name, at in self.received_at.items():
            if window is None or now - at <= window or name not in self.previous:
                continue
            before, old = self.previous[name]
            if at <= before:
                continue
            if signals is self.signals:
                signals = dict(signals)
                self.pairings_extrapolated += 1
            rate = (now - at) / (at - before)
            for key, value in self._newest[name].items():
                signals[key] = value + (value - old[key]) * rate
        return signals

    def _control(self, now):
        t = now - self.t_ref0
        r = self.reference(t)
        signals = self._extrapolated(now) if self.pairing == "extrapolate" else self.signals
        commands = self.law.step(signals, r)
        self.steps += 1
        received = self.received_at.values()
        oldest = min(received)
        self.pairing_spread.append(max(received) - oldest)
        if now - oldest > self.sensor_cycle_s:
            self.stale_pairings += 1
        try:
            for codec in self.command_codecs:
                self.emit(codec, commands, now)
        except NonFiniteSignal:
            self.law_errors += 1
            self._send_commands(self.zero_command, now)
            return
        self.record_step(t, r, self.signals, commands)

    def trace_signals(self) -> tuple[str, ...]:
        """Decoded signals recorded with every law step, one per axis (measured positions)."""
        return self.drive.tracked_signals()

    def _send_commands(self, commands, now):
        for codec in self.command_codecs:
            self.emit(codec, commands, now)

    def _status_values(self):
        return {"ControllerState": int(self.state),
                "StaleSensors": int(self.state is ControllerState.STALE),
                **self.rejection_signals(), "Overruns": min(self.overruns, SHORT_COUNT_LIMIT)}
