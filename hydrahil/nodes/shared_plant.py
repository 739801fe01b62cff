"""A node that integrates a plant on its own ticks and lets other nodes sample it."""
from __future__ import annotations

import threading
from contextlib import AbstractContextManager


class SharedPlant:
    """Mixin of a node that integrates a plant: :meth:`sample` for other nodes (an encoder, a
    sensor node), also from their own threads once :meth:`share_plant` was called.

    The node sets ``plant_lock`` (a null context until :meth:`share_plant`) and ``_started``
    and defines ``advance_to(now)`` (integrate up to ``now`` [s]) and ``sensed_signals(now)``
    (the signals [DBC units] at ``now``, None when it has none); both run under the lock.
    """

    plant_lock: AbstractContextManager
    _started: bool

    def share_plant(self) -> None:
        """Let other nodes sample the plant from their threads (:meth:`sample`): lock it."""
        self.plant_lock = threading.Lock()

    def sample(self, now: float) -> dict[str, float] | None:
        """The plant's sensor signals at ``now`` [s, DBC units], integrated up to it; None when
        the node has none (a fault, a diverged plant)."""
        with self.plant_lock:
            if self._started:
                self.advance_to(now)
            return self.sensed_signals(now)

    def advance_to(self, now: float) -> None:
        raise NotImplementedError

    def sensed_signals(self, now: float) -> dict[str, float] | None:
        raise NotImplementedError
