"""What the machine controller computes, apart from the bus: joystick patterns and deadband,
the per-function P/PI law and the common scale that keeps the machine on its path
(:class:`~.controller_loop.MachineLaw` runs them over the whole machine).

The saturation rule (:func:`common_scale`): the raw commands of all functions are scaled by
one factor ``s = min(1, 100 / max |u_i|, Q_pump / sum |u_i| Q_rated_i / 100)``, so that no
command passes 100 % and the flow they ask for fits what the pump delivers at full
displacement. One factor for all keeps the ratios of the functions' speeds, so the tool
point stays on its path, only slower. While ``s < 1``, or a section reports itself limited,
or the pump reports its flow limit, every integrator holds (conditional integration: no
wind-up).
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from hydrahil.errors import ConfigError
from hydrahil.plants.machine.parameters import MachineParams

#: Joystick positions: the operator's left and right hand.
LEFT, RIGHT = "left", "right"
#: ISO 10968 excavator pattern: function -> (joystick, axis).
ISO_EXCAVATOR = {"swing": (LEFT, "x"), "arm": (LEFT, "y"), "boom": (RIGHT, "y"), "bucket": (RIGHT, "x")}
#: The tractor's remote valves on two joysticks: loader lift and tilt left, top link and fan right.
TRACTOR_PATTERN = {"lift": (LEFT, "y"), "tilt": (LEFT, "x"), "top_link": (RIGHT, "y"), "fan": (RIGHT, "x")}
DEADBAND_PERCENT = 5.0
#: Crossover the default gains give a cylinder and a positioned motor [rad/s]: well under the
#: loads' hydraulic resonances (the swing's is near 15 rad/s), on top of the feed-forward.
CYLINDER_BANDWIDTH_RAD_S, MOTOR_BANDWIDTH_RAD_S = 1.0, 0.5
#: Integral corner as a share of the crossover [-].
INTEGRAL_SHARE = 0.2


def joystick_pattern(names: Sequence[str]) -> dict[str, tuple[str, str]]:
    """The pattern for a machine of functions ``names``: ISO excavator, the tractor's, or in order
    (left y, left x, right y, right x)."""
    for pattern in (ISO_EXCAVATOR, TRACTOR_PATTERN):
        if set(names) == set(pattern):
            return dict(pattern)
    slots = ((LEFT, "y"), (LEFT, "x"), (RIGHT, "y"), (RIGHT, "x"))
    if len(names) > len(slots):
        raise ConfigError(f"two joysticks have {len(slots)} axes, the machine {len(names)} functions")
    return dict(zip(names, slots, strict=False))


def deadband(percent: float, band_percent: float = DEADBAND_PERCENT) -> float:
    """A lever deflection [%] with the band around neutral removed: 0 inside, then rising from 0
    at the band's edge to 100 % at full deflection."""
    magnitude = abs(percent)
    if magnitude <= band_percent:
        return 0.0
    return math.copysign(min(100.0, (magnitude - band_percent) * 100.0 / (100.0 - band_percent)), percent)


@dataclass
class FunctionLaw:
    """A PI law with feed-forward for one function.

    ``u = ff_gain * feedforward + kp * e + ki * integral(e)`` [% of rated flow], ``e`` in m or rad.

    Attributes
    ----------
    kp : float
        Proportional gain [% per m or per rad].
    ki : float
        Integral gain [% per m s or per rad s]; 0: a P law.
    ff_gain : float
        Share of the reference's feed-forward command [-].
    integral : float
        The integrator's state [m s or rad s].
    """

    kp: float
    ki: float
    ff_gain: float = 1.0
    integral: float = 0.0

    def raw(self, error: float, feedforward: float) -> float:
        """The command before scaling [%]: ``error`` [m or rad], ``feedforward`` [%]."""
        return self.ff_gain * feedforward + self.kp * error + self.ki * self.integral

    def integrate(self, error: float, dt: float) -> None:
        """Add ``error * dt`` to the integrator (called only while nothing saturates)."""
        self.integral += error * dt

    def reset(self) -> None:
        """Empty the integrator (the function was blocked)."""
        self.integral = 0.0


def rate_per_percent(params: MachineParams, name: str) -> float:
    """Speed of function ``name`` per percent of command, extending [m/s or rad/s per %]."""
    f = params.function(name)
    return f.flow_a / f.area_a / 100.0


def default_laws(params: MachineParams, integral: bool = True) -> dict[str, FunctionLaw]:
    """One law per function: ``kp`` puts the loop's crossover at the bandwidth of its kind, ``ki``
    its corner at :data:`INTEGRAL_SHARE` of it (``integral`` False: P laws). A motor without a joint
    (a fan, an auger) is a speed function with no position to hold: feed-forward alone."""
    laws = {}
    for f in params.functions:
        if f.is_motor and not f.joint:
            laws[f.name] = FunctionLaw(kp=0.0, ki=0.0)
            continue
        bandwidth = MOTOR_BANDWIDTH_RAD_S if f.is_motor else CYLINDER_BANDWIDTH_RAD_S
        kp = bandwidth / rate_per_percent(params, f.name)
        laws[f.name] = FunctionLaw(kp=kp, ki=kp * bandwidth * INTEGRAL_SHARE if integral else 0.0)
    return laws


def rated_flows(params: MachineParams) -> dict[str, tuple[float, float]]:
    """Per function the flow at +100 % and at -100 % command [l/min]."""
    return {f.name: (f.flow_a * 6e4, f.flow_b * 6e4) for f in params.functions}


def pump_flow_l_min(params: MachineParams) -> float:
    """The pump's flow at full displacement [l/min]."""
    return params.pump.displacement * params.pump.speed * 6e4


def common_scale(raw: Mapping[str, float], flows: Mapping[str, tuple[float, float]], pump_l_min: float) -> float:
    """The one factor all raw commands ``raw`` [%] are scaled by (module docstring), in (0, 1];
    ``flows`` per function at +-100 % [l/min], ``pump_l_min`` the pump's full flow."""
    largest = max((abs(u) for u in raw.values()), default=0.0)
    demand = sum(abs(u) / 100.0 * flows[name][0 if u >= 0 else 1] for name, u in raw.items())
    scale = 1.0
    if largest > 100.0:
        scale = 100.0 / largest
    if demand > pump_l_min:
        scale = min(scale, pump_l_min / demand)
    return scale


def wrapped(angle: float) -> float:
    """``angle`` [rad] in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
