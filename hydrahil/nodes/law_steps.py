"""What a node running a control law records of each law step."""
from __future__ import annotations

from collections.abc import Callable
from typing import Any


class LawStepRecorder:
    """Mixin of a node running a law (the native controller node, the CANopen master).

    The node sets ``tracking`` (a :class:`~hydrahil.metrics.streaming.TrackingAccumulator`),
    ``record`` and ``trace`` (:func:`hydrahil.trace.controller_trace`), and the getters
    ``_tracked_values`` and ``_command_values`` (:func:`hydrahil.trace.values_of`).
    """

    tracking: Any
    record: bool
    trace: Any
    _tracked_values: Callable[[dict[str, float]], tuple]
    _command_values: Callable[[dict[str, float]], tuple]

    def record_step(self, t: float, r: float | tuple[float, ...], signals: dict[str, float], commands: dict[str, float]) -> None:
        """Add one law step at ``t`` [s] since the reference started to :attr:`tracking` (and the trace)."""
        references = r if isinstance(r, tuple) else (r,)
        measured = self._tracked_values(signals)
        self.tracking.add(t, references, measured)
        if self.record:
            self.trace.append((t, *references, *measured, *self._command_values(commands)))
