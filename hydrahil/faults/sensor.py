"""Sensor faults: the plant's readings are changed before they are quantised and sent."""
from __future__ import annotations

import random

from hydrahil.errors import ConfigError
from hydrahil.faults.base import Effect, EffectSpec, FaultedNode
from hydrahil.matrix.codec import MessageCodec
from hydrahil.nodes.plant_node import PlantNode


def sensor_signals(node: PlantNode) -> tuple[str, ...]:
    """Signals of the sensor messages a plant node publishes."""
    return tuple(name for codec in node.sensor_codecs for name in codec.signal_names)


def require_sensor_signal(effect: Effect, node: FaultedNode, signal: str) -> MessageCodec:
    """The sensor message codec of ``node`` that carries ``signal``, else the effect's refusal
    (a node other than a plant node has no sensors to fault)."""
    if not isinstance(node, PlantNode):
        raise effect.refuse(f"acts on a plant node's sensor messages, not on a {type(node).__name__}")
    for codec in node.sensor_codecs:
        if signal in codec.signal_names:
            return codec
    raise effect.refuse(f"{signal!r} is not a sensor signal of {node.drive.name}; "
                        f"choose from: {', '.join(sensor_signals(node))}")


class SensorFault(Effect):
    """Changes one reading [DBC unit] while active; ``reading(value, t)`` says how."""

    stage = "sensor"

    def __init__(self, spec: EffectSpec) -> None:
        super().__init__(spec)
        self.signal: str = spec["signal"]

    def bind(self, node: FaultedNode) -> None:
        require_sensor_signal(self, node, self.signal)

    def filter(self, signals: dict, t: float) -> dict:
        """``signals`` with the faulty reading, at node time ``t`` [s]."""
        signals[self.signal] = self.reading(signals[self.signal], t)
        self.mark(t)
        return signals

    def reading(self, value: float, t: float) -> float:
        raise NotImplementedError


class Stuck(SensorFault):
    """The reading stays at ``value`` (default: the reading when the fault starts)."""

    def activate(self, node, t):
        super().activate(node, t)
        self.held = self.spec["value"]

    def reading(self, value, t):
        if self.held is None:
            self.held = value
        return self.held


class Offset(SensorFault):
    """A constant ``value`` is added."""

    def reading(self, value, t):
        return value + self.spec["value"]


class Drift(SensorFault):
    """``rate * (t - start)`` is added."""

    def reading(self, value, t):
        return value + self.spec["rate"] * (t - self.activated_at)


class Noise(SensorFault):
    """Gaussian noise of standard deviation ``sigma``, seeded, is added."""

    def __init__(self, spec):
        super().__init__(spec)
        self.draws = random.Random(spec["seed"])

    def reading(self, value, t):
        return value + self.draws.gauss(0.0, self.spec["sigma"])


class Saturation(SensorFault):
    """The reading is clipped to ``[low, high]`` (either may be open)."""

    @staticmethod
    def check_options(values, where):
        low, high = values["low"], values["high"]
        if low is None and high is None:
            raise ConfigError(f"{where}: saturation needs low, high or both")
        if low is not None and high is not None and not low < high:
            raise ConfigError(f"{where}: low must be below high, got {low:g} and {high:g}")

    def reading(self, value, t):
        low, high = self.spec["low"], self.spec["high"]
        if high is not None and value > high:
            return high
        if low is not None and value < low:
            return low
        return value
