"""Transports of the CANopen master's configuration phase (see :class:`~hydrahil.devices.canopen_master.ConfigTransport`).

canopen's SDO client blocks until the answer has arrived, so while the master
configures its devices the answer must reach it during the call:

:class:`DirectExchange` (lockstep)
    The devices sit behind taps (:meth:`DirectExchange.attach`). Until the master's
    configuration ends, each frame the master sends goes straight to every device's
    ``on_frame`` and each frame a device sends goes straight to the master's
    ``network.notify`` (and to the other devices), at the instant of the run's start:
    no link, no thread, no wall clock, so a run stays a pure function of its inputs.
    Afterwards the taps pass every frame to the runtime's ``send``.
:class:`NotifierExchange` (real time)
    A ``can.Notifier`` on the bus feeds ``network.notify`` from its thread while the
    SDO client waits; it stops before the real-time loop takes the bus.
"""
from __future__ import annotations

import time
from collections.abc import Callable

import can
import canopen
from canopen.network import MessageListener

from hydrahil.bus.node import Clock, DurationStore, Send, TickedNode, not_started
from hydrahil.errors import BusError

#: Poll interval while waiting for frames on the wall clock [s].
POLL_S = 0.005


class DeviceTap(TickedNode):
    """A device node behind a :class:`DirectExchange`: a :class:`~hydrahil.bus.node.TickedNode`
    whose attributes are the device's."""

    def __init__(self, device: TickedNode, exchange: DirectExchange):
        self.device = device
        self.exchange = exchange
        self._send: Send = not_started
        self.clock: Callable[[], float] = lambda: 0.0

    def __getattr__(self, name):
        return getattr(self.device, name)

    @property
    def period_s(self) -> float:
        return self.device.period_s

    @period_s.setter
    def period_s(self, value: float) -> None:
        self.device.period_s = value

    @property
    def phase_s(self) -> float | None:
        return self.device.phase_s

    @phase_s.setter
    def phase_s(self, value: float | None) -> None:
        self.device.phase_s = value

    @property
    def frame_due(self) -> float | None:
        return self.device.frame_due

    @frame_due.setter
    def frame_due(self, value: float | None) -> None:
        self.device.frame_due = value

    @property
    def overruns(self) -> int:
        return self.device.overruns

    @overruns.setter
    def overruns(self, value: int) -> None:
        self.device.overruns = value

    def duration_store(self) -> DurationStore:
        return self.device.duration_store()

    def start(self, now: float, send: Send, clock: Clock | None = None) -> None:
        self._send = send
        self.clock = clock or (lambda: now)
        self.device.start(now, self._route, clock)

    def _route(self, msg: can.Message) -> None:
        if self.exchange.direct:
            self.exchange.from_device(self, msg)
        else:
            self._send(msg)

    def on_frame(self, msg: can.Message, now: float) -> None:
        self.device.on_frame(msg, now)

    def on_tick(self, now: float) -> None:
        self.device.on_tick(now)

    def stop(self, now: float) -> None:
        self.device.stop(now)

    def on_send_error(self, exc: Exception) -> None:
        self.device.on_send_error(exc)


class DirectExchange:
    """Lockstep configuration: frames pass between master and devices within one instant.

    Direct from creation (the devices' boot-ups at start reach the master too) until
    :meth:`close`. :attr:`frames` counts the frames exchanged.
    """

    def __init__(self):
        self.direct = True
        self.frames = 0
        self._taps: list[DeviceTap] = []
        self._network: canopen.Network | None = None
        self._pending: list[can.Message] = []  # device frames before the master opened

    def attach(self, devices: dict) -> dict:
        """The ``devices`` (name -> node) behind taps of this exchange, same names and order."""
        taps = {name: DeviceTap(device, self) for name, device in devices.items()}
        self._taps.extend(taps.values())
        return taps

    def open(self, network: canopen.Network) -> Callable[[can.Message], None]:
        self._network = network
        for msg in self._pending:
            network.notify(msg.arbitration_id, msg.data, msg.timestamp)
        self._pending.clear()
        return self.from_master

    def wait(self, done: Callable[[], bool], timeout_s: float) -> bool:
        return done()  # every answer has arrived within the request's call

    def close(self) -> None:
        self.direct = False

    def from_master(self, msg: can.Message) -> None:
        """A frame of the master: to every device now."""
        self.frames += 1
        for tap in self._taps:
            tap.device.on_frame(msg, tap.clock())

    def from_device(self, sender: DeviceTap, msg: can.Message) -> None:
        """A frame of a device: to the master and the other devices now."""
        self.frames += 1
        if self._network is None:
            self._pending.append(msg)
        else:
            self._network.notify(msg.arbitration_id, msg.data, msg.timestamp)
        for tap in self._taps:
            if tap is not sender:
                tap.device.on_frame(msg, tap.clock())


class NotifierExchange:
    """Real-time configuration on ``bus``: a ``can.Notifier`` feeds the master while it waits."""

    def __init__(self, bus: can.BusABC):
        self.bus = bus
        self.notifier: can.Notifier | None = None

    def open(self, network: canopen.Network) -> Callable[[can.Message], None]:
        self.notifier = can.Notifier(self.bus, [MessageListener(network)], timeout=POLL_S)
        return self._send

    def _send(self, msg: can.Message) -> None:
        msg.timestamp = time.time()
        try:
            self.bus.send(msg)
        except can.CanError as exc:
            raise BusError(f"CANopen configuration: send failed: {exc}") from None

    def wait(self, done: Callable[[], bool], timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while not done():
            if time.monotonic() > end:
                return False
            time.sleep(POLL_S)
        return True

    def close(self) -> None:
        if self.notifier is not None:
            self.notifier.stop()
            self.notifier = None
