"""What every fault effect shares: its window state and the first time it acted."""
from __future__ import annotations

from typing import Any, Protocol

from hydrahil.errors import ConfigError


class FaultedNode(Protocol):
    """What every effect, its injector and the reaction monitor read of the node they act
    on (a plant, a controller or a flooding node): its start on the driver's clock and its
    tick [s]."""

    t0: float
    period_s: float


class EffectSpec(Protocol):
    """What an effect reads of its :class:`~hydrahil.faults.spec.FaultSpec` (declared here:
    the spec module reaches every effect class through the kinds)."""

    @property
    def kind(self) -> str: ...

    @property
    def family(self) -> str: ...

    @property
    def start_s(self) -> float: ...

    @property
    def duration_s(self) -> float: ...

    @property
    def end_s(self) -> float: ...

    @property
    def text(self) -> str: ...

    @property
    def options(self) -> dict[str, Any]: ...

    def __getitem__(self, name: str) -> Any: ...


class Effect:
    """One fault acting on one node while its window is open.

    Subclasses implement the hooks of their stage: ``filter`` (sensor readings),
    ``apply`` (transmitted frames), ``activate``/``deactivate`` (plant changes) or
    ``frames`` (a flood).

    Attributes
    ----------
    spec : FaultSpec
    active : bool
        The window is open.
    activated_at : float or None
        Node time of the tick that opened the window [s].
    applied_at : float or None
        Node time at which the fault first changed something [s].
    """

    #: "sensor", "frame", "plant" or "flood": which hook of the node it uses.
    stage = ""

    def __init__(self, spec: EffectSpec) -> None:
        self.spec = spec
        self.active = False
        self.activated_at: float | None = None
        self.applied_at: float | None = None

    @classmethod
    def build(cls, spec: EffectSpec, bitrate: float | None = None, period_s: float = 1e-3) -> Effect:
        """The effect of ``spec``; ``bitrate`` [bit/s] and ``period_s`` [s] matter to a flood only."""
        return cls(spec)

    @staticmethod
    def check_options(values: dict, where: str) -> None:
        """Refuse option values that are in range one by one but not together (:class:`ConfigError`)."""

    def bind(self, node: FaultedNode) -> None:
        """Check the fault against ``node`` before the run; :class:`ConfigError` when it cannot act."""

    def activate(self, node: FaultedNode, t: float) -> None:
        """Open the window at node time ``t`` [s]."""
        self.active = True
        self.activated_at = t

    def deactivate(self, node: FaultedNode, t: float) -> None:
        """Close the window at node time ``t`` [s]."""
        self.active = False

    @property
    def busy(self) -> bool:
        """Still has work after its window closed (frames held back)."""
        return False

    @property
    def frames_withheld(self) -> int:
        """Frames of the node this fault kept off the bus (dropped, refused, still delayed)."""
        return 0

    @property
    def frames_added(self) -> int:
        """Frames this fault put on the bus beyond the node's own (copies, flood)."""
        return 0

    def mark(self, t: float) -> None:
        """Note that the fault changed something at node time ``t`` [s]."""
        if self.applied_at is None:
            self.applied_at = t

    def refuse(self, reason: str) -> ConfigError:
        """A :class:`ConfigError` naming this fault."""
        return ConfigError(f"fault {self.spec.text}: {reason}")
