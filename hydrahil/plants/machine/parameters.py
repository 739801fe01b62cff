"""Parameter sets of a machine: its pump, its functions (actuator, load and valve section)
and, for an excavator, the planar linkage. SI units throughout."""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from functools import cached_property

import numpy as np

from hydrahil.errors import ConfigError
from hydrahil.plants.machine import layout as L
from hydrahil.plants.parameters import Overridable

KINDS = {"cylinder": L.CYLINDER, "motor": L.MOTOR}
COMPENSATIONS = {"pre": 0.0, "post": 1.0}
PUMPS = {"load-sensing": L.LOAD_SENSING, "fixed": L.FIXED}
JOINT_ROLES = {"": L.NO_JOINT, "boom": L.BOOM, "arm": L.ARM, "bucket": L.BUCKET, "swing": L.SWING}


def check_numbers(params: object, positive: tuple[str, ...] = (), nonnegative: tuple[str, ...] = ()) -> None:
    """Refuse non-finite numbers, and non-positive / negative ones among the names given.

    Like :func:`hydrahil.plants.parameters.check_parameters`, for dataclasses that also hold text.

    Raises
    ------
    ConfigError
        Naming the parameter (and the function it belongs to, when it has a name).
    """
    owner = getattr(params, "name", "") or type(params).__name__
    for f in fields(params):  # type: ignore[arg-type]
        value = getattr(params, f.name)
        if isinstance(value, float | int) and not math.isfinite(value):
            raise ConfigError(f"{owner}: parameter {f.name} must be finite, got {value}")
    for name in positive:
        if getattr(params, name) <= 0:
            raise ConfigError(f"{owner}: parameter {name} must be > 0, got {getattr(params, name)}")
    for name in nonnegative:
        if getattr(params, name) < 0:
            raise ConfigError(f"{owner}: parameter {name} must be >= 0, got {getattr(params, name)}")


def _choice(owner: str, what: str, value: str, choices: dict[str, float]) -> float:
    if value not in choices:
        raise ConfigError(f"{owner}: {what} {value!r} is not one of {', '.join(repr(c) for c in choices)}")
    return choices[value]


@dataclass(frozen=True)
class FunctionParams(Overridable):
    """One hydraulic function: a cylinder or a motor, its own load, its valve section.

    For a motor, "position" is the shaft angle [rad], the areas are the displacement
    [m^3/rad], the mass an inertia [kg m^2], damping, force and stroke per radian.
    A positive command feeds port A (extends the cylinder); the section meters the
    return flow out of the other port to tank.
    """

    name: str
    kind: str = "cylinder"          # "cylinder" or "motor"
    area_a: float = 1e-2            # piston-side area [m^2] (motor: displacement [m^3/rad])
    area_b: float = 5e-3            # rod-side area [m^2] (motor: displacement [m^3/rad])
    stroke: float = 1.0             # travel [m] (motor: unused, no end stops)
    volume_a: float = 2e-3          # dead volume of port A with its hose [m^3]
    volume_b: float = 2e-3          # dead volume of port B with its hose [m^3]
    mass: float = 100.0             # moving mass [kg] (motor: inertia [kg m^2]), beside the linkage's
    damping: float = 1e4            # viscous friction [N s/m] (motor: [N m s/rad])
    force: float = 0.0              # constant load opposing extension [N] (motor: torque [N m])
    leakage: float = 1e-13          # leakage from A to B [m^3/(s Pa)]
    flow_a: float = 1e-3            # flow into A at 100 % command and the rated drop [m^3/s]
    flow_b: float = 1e-3            # flow into B at -100 % command and the rated drop [m^3/s]
    dp_rated: float = 20e5          # drop across the metering edge at rated flow [Pa] (the compensator's)
    dp_out_a: float = 10e5          # drop A -> tank at the rated return flow of a retraction [Pa]
    dp_out_b: float = 10e5          # drop B -> tank at the rated return flow of an extension [Pa]
    compensation: str = "post"      # "pre" (compensator before the spool) or "post" (flow sharing)
    spool_lag: float = 0.0          # first-order spool lag [s] (0: the spool follows the command)
    port_relief: float = 380e5      # cracking pressure of the port reliefs [Pa]
    port_relief_gain: float = 1e-9  # their flow per pressure above cracking [m^3/(s Pa)]
    makeup_gain: float = 1e-9       # anti-cavitation check valves, tank into a port below 0 Pa [m^3/(s Pa)]
    joint: str = ""                 # role in the excavator linkage: "", "boom", "arm", "bucket", "swing"

    def __post_init__(self):
        check_numbers(self, positive=("area_a", "area_b", "stroke", "volume_a", "volume_b", "mass", "flow_a",
                                      "flow_b", "dp_rated", "dp_out_a", "dp_out_b", "port_relief"),
                      nonnegative=("damping", "leakage", "spool_lag", "port_relief_gain", "makeup_gain"))
        _choice(self.name, "kind", self.kind, KINDS)
        _choice(self.name, "compensation", self.compensation, COMPENSATIONS)
        _choice(self.name, "joint", self.joint, JOINT_ROLES)
        if self.kind == "motor" and self.area_a != self.area_b:
            raise ConfigError(f"{self.name}: a motor has one displacement, area_a == area_b")

    @property
    def is_motor(self) -> bool:
        """Whether the function is a motor (no end stops, fixed chamber volumes)."""
        return self.kind == "motor"

    def block(self) -> list[float]:
        """The function's block of the kernel's parameter array (:mod:`.layout`)."""
        # meter-out edges sized by the drop at the return flow of the rated inflow of the other port
        out_a = self.flow_b * self.area_a / self.area_b / math.sqrt(self.dp_out_a)
        out_b = self.flow_a * self.area_b / self.area_a / math.sqrt(self.dp_out_b)
        return [KINDS[self.kind], self.area_a, self.area_b, self.stroke, self.volume_a, self.volume_b, self.mass,
                self.damping, self.force, self.leakage, self.flow_a, self.flow_b, self.dp_rated, out_a, out_b,
                COMPENSATIONS[self.compensation], self.spool_lag, self.port_relief, self.port_relief_gain,
                self.makeup_gain, JOINT_ROLES[self.joint]]


@dataclass(frozen=True)
class PumpParams(Overridable):
    """The supply: a load-sensing variable pump, or a fixed pump with an unloading valve.

    Load-sensing: the displacement fraction ``eps`` follows, with the swash lag, a PI
    controller that holds the pump pressure at the highest load plus ``margin``, or at
    ``cutoff``, whichever is lower. Fixed: full displacement; the unloading valve returns
    to tank what raises the pump pressure above the highest load plus ``margin``.
    """

    kind: str = "load-sensing"      # "load-sensing" or "fixed"
    displacement: float = 1.6e-5    # at full stroke [m^3/rad] (100 cm^3/rev)
    speed: float = 188.5            # shaft speed [rad/s] (1800 rpm)
    margin: float = 25e5            # LS margin, or the unloading valve's spring [Pa]
    cutoff: float = 350e5           # maximum pressure of the pressure compensator [Pa] (load-sensing)
    swash_lag: float = 0.01         # swash-plate time constant [s] (load-sensing)
    gain: float = 0.05              # displacement fraction per margin of pressure error [-]
    integral_time: float = 0.1      # integral time of the LS controller [s]
    leakage: float = 1e-12          # pump leakage [m^3/(s Pa)]
    volume: float = 3e-3            # oil volume of pump, supply line and valve inlet [m^3]
    relief: float = 380e5           # main relief cracking pressure [Pa]
    relief_gain: float = 2e-9       # main relief flow per pressure above cracking [m^3/(s Pa)]
    unload_gain: float = 1e-8       # unloading valve flow per pressure above its setting [m^3/(s Pa)] (fixed)

    def __post_init__(self):
        check_numbers(self, positive=("displacement", "speed", "margin", "cutoff", "swash_lag", "gain",
                                      "integral_time", "volume", "relief"),
                      nonnegative=("leakage", "relief_gain", "unload_gain"))
        _choice("pump", "kind", self.kind, PUMPS)

    @property
    def max_flow(self) -> float:
        """Geometric flow at full displacement [m^3/s]."""
        return self.displacement * self.speed

    def block(self) -> list[float]:
        """The pump's block of the kernel's parameter array (:mod:`.layout`)."""
        return [PUMPS[self.kind], self.displacement, self.speed, self.margin, self.cutoff, self.swash_lag, self.gain,
                self.integral_time, self.leakage, self.volume, self.relief, self.relief_gain, self.unload_gain]


@dataclass(frozen=True)
class JointParams(Overridable):
    """One joint of a planar linkage and the cylinder that turns it.

    The cylinder runs between a pin ``pin_a`` from the joint on the link it moves and a
    pin ``pin_b`` from the joint on the link before; its length is ``length_min`` plus
    the piston position. The joint's angle [rad] (relative to the link before; the boom's
    to the horizontal) is ``angle_offset + angle_sign * phi``, ``phi`` the angle between
    the two pins seen from the joint.
    """

    pin_a: float                    # joint to the cylinder's pin on the moved link [m]
    pin_b: float                    # joint to the cylinder's pin on the link before [m]
    angle_offset: float             # [rad]
    angle_sign: float               # +1: extending the cylinder opens phi and raises the angle; -1: lowers it
    length_min: float               # pin-to-pin length of the retracted cylinder [m]
    link_length: float              # joint to the next joint (the bucket: to its tip) [m]
    link_mass: float                # [kg]
    link_com: float                 # centre of mass along the link, fraction of its length [-]

    def block(self) -> list[float]:
        """The joint's part of the linkage block (:mod:`.layout`)."""
        return [self.pin_a, self.pin_b, self.angle_offset, self.angle_sign, self.length_min, self.link_length,
                self.link_mass, self.link_com]


@dataclass(frozen=True)
class LinkageParams:
    """An excavator's boom, arm and bucket in the vertical plane, on a swinging superstructure."""

    boom: JointParams
    arm: JointParams
    bucket: JointParams
    foot_radius: float = 0.5        # horizontal distance of the boom foot from the swing axis [m]
    swing_inertia: float = 5e4      # superstructure about the swing axis, without the attachment [kg m^2]
    payload: float = 0.0            # load in the bucket, a point mass at its tip [kg]

    def block(self) -> list[float]:
        """The linkage block of the kernel's parameter array (:mod:`.layout`)."""
        return [*self.boom.block(), *self.arm.block(), *self.bucket.block(), self.foot_radius, self.swing_inertia,
                self.payload]


@dataclass(frozen=True)
class MachineParams(Overridable):
    """A machine: functions on one pump, the oil, and the linkage if it has one."""

    functions: tuple[FunctionParams, ...]
    pump: PumpParams = PumpParams()
    linkage: LinkageParams | None = None
    beta: float = 1.2e9             # effective bulk modulus of oil and hoses [Pa]
    dp_lam: float = 1e5             # laminar transition of the orifices [Pa]
    g: float = 9.81                 # gravity [m/s^2]
    ls_threshold: float = 0.05      # spool opening over which a section's LS port opens to its load [-]

    def __post_init__(self):
        check_numbers(self, positive=("beta", "dp_lam", "ls_threshold"), nonnegative=("g",))
        if not self.functions:
            raise ConfigError("a machine needs at least one function")
        names = [f.name for f in self.functions]
        if len(set(names)) != len(names):
            raise ConfigError(f"function names must differ: {', '.join(names)}")
        roles = [f.joint for f in self.functions if f.joint]
        if roles and self.linkage is None:
            raise ConfigError(f"functions with joint roles ({', '.join(roles)}) need a linkage")
        if len(set(roles)) != len(roles):
            raise ConfigError(f"each joint role belongs to one function: {', '.join(roles)}")

    @property
    def names(self) -> tuple[str, ...]:
        """The functions' names, in order."""
        return tuple(f.name for f in self.functions)

    def function(self, name: str) -> FunctionParams:
        """The function called ``name``."""
        for f in self.functions:
            if f.name == name:
                return f
        raise ConfigError(f"no function {name!r}; the machine has {', '.join(self.names)}")

    @cached_property
    def values(self) -> np.ndarray:
        """Every parameter as one float array, the argument of the compiled kernels (:mod:`.layout`)."""
        header = [float(len(self.functions)), self.beta, self.dp_lam, self.g, self.ls_threshold]
        linkage = self.linkage.block() if self.linkage else [0.0] * L.LINKAGE_SIZE
        blocks = [value for f in self.functions for value in f.block()]
        values = np.array(header + self.pump.block() + linkage + blocks, dtype=float)
        return values
