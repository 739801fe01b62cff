"""What the drivers run: a CAN node clocked by ticks, declared once.

The lockstep driver (:func:`~hydrahil.runtime.lockstep.drive_nodes`), the wall-clock
driver (:func:`~hydrahil.runtime.realtime.run_realtime`) and the in-process pair
(:func:`~hydrahil.runtime.inprocess.run_nodes`) call only what :class:`TickedNode`
declares. Every node class of hydrahil subclasses it, so mypy checks its signatures,
and inherits the defaults of the optional capabilities (no phase, no frame due, every
lateness kept, send errors ignored). A node written without hydrahil (python-can and
cantools only) declares it the same way to run on hydrahil's drivers.
"""
from __future__ import annotations

from array import array
from collections.abc import Callable
from typing import NoReturn, Protocol

import can

#: How a node hands a frame to the bus: ``send(msg)``; may raise :class:`can.CanError`.
Send = Callable[[can.Message], None]
#: The driver's clock: ``clock()`` returns the present time [s].
Clock = Callable[[], float]


def not_started(*_args: object) -> NoReturn:
    """The ``send`` and ``clock`` of a node before the driver started it: an error to call."""
    raise RuntimeError("the node sent or read its clock before it was started")


class DurationStore(Protocol):
    """Where durations [s] go: an ``array`` keeps each, a histogram counts them."""

    def append(self, duration_s: float, /) -> None: ...

    def __len__(self) -> int: ...


class TickedNode(Protocol):
    """A CAN node the drivers run: ``start``, then ``on_frame`` and ``on_tick``, then ``stop``.

    Attributes
    ----------
    period_s : float
        Tick period [s].
    phase_s : float or None
        Time of the first tick after start [s]; None: one period.
    frame_due : float or None
        When the node's next frame is due on the driver's clock [s] (the wall-clock
        driver polls for it); None: not known.
    overruns : int
        Ticks late or skipped so far, kept up to date by the wall-clock driver.
    """

    period_s: float
    phase_s: float | None = None
    frame_due: float | None = None
    overruns: int = 0

    def start(self, now: float, send: Send, clock: Clock | None = None) -> None:
        """Begin at ``now`` [s], sending through ``send``; ``clock()`` is the driver's time [s]."""
        ...

    def on_frame(self, msg: can.Message, now: float) -> None:
        """A frame heard on the bus at ``now`` [s]."""
        ...

    def on_tick(self, now: float) -> None:
        """The tick due at ``now`` [s]."""
        ...

    def stop(self, now: float) -> None:
        """End of the run at ``now`` [s]."""
        ...

    def on_send_error(self, exc: Exception) -> None:
        """A frame could not be sent by the driver (bus-off, full buffers): ignored by default."""
        return None

    def duration_store(self) -> DurationStore:
        """A store of durations [s] (the ticks' lateness): by default every one kept."""
        return array("d")
