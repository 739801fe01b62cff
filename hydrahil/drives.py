"""The emulated drives: a plant model, its CAN matrix and the contract it must meet."""
from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar

from hydrahil.controllers.base import ControlLaw
from hydrahil.errors import ConfigError
from hydrahil.matrix.contract import SignalContract
from hydrahil.plants.base import Plant
from hydrahil.plants.parameters import Overridable

_T = TypeVar("_T")


def _matrix_directory() -> Path:
    """Directory of the drives' CAN matrices.

    An installed package carries them as ``hydrahil/dbc`` (copied from the repository's
    ``dbc/`` at build time); a source checkout or an editable install reads ``dbc/`` at
    the top of the repository.
    """
    packaged = resources.files("hydrahil").joinpath("dbc")
    if packaged.is_dir():
        return Path(str(packaged))
    return Path(__file__).resolve().parent.parent / "dbc"


DBC_DIR = _matrix_directory()


@dataclass(frozen=True)
class Drive:
    """What the nodes need to know about one drive.

    Attributes
    ----------
    name : str
        ``--model`` name.
    dbc : Path
        Default CAN matrix.
    sensor_messages, command_messages : tuple of str
        Messages the plant sends every cycle / the controller sends every cycle.
    plant_status, controller_status : str or None
        Status (heartbeat) messages of each node (None: the node sends none).
    contract : tuple of SignalContract
    exclusive : tuple of str
        Signals that travel alone in their message.
    default_law : str
    plant : str
        ``module:Class`` of the plant; it takes ``(params, **options)``.
    params : str
        ``module:Class`` of the parameter set (``with_overrides`` refuses unknown names).
    laws : dict
        Law name -> ``module:Class``; each takes ``(params=..., cycle_s=..., **options)``.
    tracked : tuple of str
        Sensor signals compared with the reference, one per axis (default: the first
        plant signal of the contract).
    position_bounds : tuple of (low, high)
        Bounds of the tracked signals whose violations are counted; empty for none.
    default_reference : str
        Reference used when none is given, one axis per tracked signal.
    """

    name: str
    dbc: Path
    sensor_messages: tuple[str, ...]
    command_messages: tuple[str, ...]
    plant_status: str | None
    controller_status: str | None
    contract: tuple[SignalContract, ...]
    exclusive: tuple[str, ...]
    default_law: str
    plant: str
    params: str
    laws: dict = field(default_factory=dict)
    tracked: tuple[str, ...] = ()
    position_bounds: tuple[tuple[float, float], ...] = ()
    default_reference: str = "step:0.1"

    def tracked_signals(self) -> tuple[str, ...]:
        """Signals compared with the reference, one per axis."""
        return self.tracked or tuple(c.name for c in self.contract if c.sender == "plant")[:1]

    def signals_needed(self, law: str) -> tuple[str, ...]:
        """The model signals a run of law ``law`` cannot do without, in contract order.

        Every command signal, the tracked signals and the sensor signals the law reads
        (its :attr:`~hydrahil.controllers.base.ControlLaw.signals_used`; None: every one);
        a ``LoadPressure`` the contract lacks is read as ``PressureA - PressureB``.
        """
        used = self.law_class(law).signals_used
        names = {c.name for c in self.contract}
        reads = set(names if used is None else used)
        if "LoadPressure" in reads and "LoadPressure" not in names:
            reads |= {"PressureA", "PressureB"}
        needed = reads | set(self.tracked_signals()) | {c.name for c in self.contract if c.sender == "controller"}
        return tuple(c.name for c in self.contract if c.name in needed)

    def laws_served(self, signals: set[str] | dict) -> tuple[str, ...]:
        """The laws of this drive whose :meth:`signals_needed` are all among ``signals``."""
        return tuple(law for law in self.laws if set(self.signals_needed(law)) <= set(signals))

    def make_params(self, overrides: dict | None = None) -> Any:
        """Nominal parameters with ``overrides`` applied (SI units): an instance of the drive's
        :attr:`params` class, named by a string, so its fields are not known to a type checker."""
        return _load(self.params, Overridable)().with_overrides(**(overrides or {}))

    def make_plant(self, params: dict | None = None, **options: object) -> Plant:
        """A fresh plant of this drive; ``params`` overrides, ``options`` go to its constructor."""
        plant_class: Callable[..., Plant] = _load(self.plant, Plant)   # each model's own constructor
        return plant_class(self.make_params(params), **options)

    def law_class(self, name: str) -> type[ControlLaw]:
        """The class of law ``name`` of this drive; unknown names refused."""
        if name not in self.laws:
            raise ConfigError(f"unknown law {name!r} for model {self.name}; choose from: {', '.join(self.laws)}")
        return _load(self.laws[name], ControlLaw)

    def make_law(self, name: str, cycle_s: float, params: dict | None = None, **options: object) -> ControlLaw:
        """The law ``name`` for this drive, run every ``cycle_s`` [s]; unknown names refused."""
        law_class: Callable[..., ControlLaw] = self.law_class(name)   # each law's own constructor
        try:
            return law_class(params=self.make_params(params), cycle_s=cycle_s, **options)
        except TypeError as exc:
            raise ConfigError(f"law {name}: {exc}") from None


def _load(path: str, kind: type[_T]) -> type[_T]:
    """The class at ``path`` (``"module:Name"``), a subclass of ``kind``."""
    module, _, name = path.partition(":")
    loaded = getattr(importlib.import_module(module), name)
    if not (isinstance(loaded, type) and issubclass(loaded, kind)):
        raise ConfigError(f"{path} is no {kind.__name__} class")
    return loaded


VALVE_CYLINDER = Drive(
    name="valve-cylinder",
    dbc=DBC_DIR / "valve_cylinder.dbc",
    sensor_messages=("PlantMotion", "PlantPressure", "PlantSpool"),
    command_messages=("ValveCommandFrame",),
    plant_status="PlantStatus",
    controller_status="ControllerStatus",
    contract=(
        SignalContract("PistonPosition", "plant", "m", 1e-6, 0.0, 0.5),
        SignalContract("PistonVelocity", "plant", "m/s", 1e-4),
        SignalContract("PressureA", "plant", "bar", 0.01),
        SignalContract("PressureB", "plant", "bar", 0.01),
        SignalContract("SpoolPosition", "plant", "%", 0.01, -100.0, 100.0),
        SignalContract("ValveCommand", "controller", "%", 0.01, -100.0, 100.0),
    ),
    exclusive=("ValveCommand",),
    default_law="robust-pi",
    plant="hydrahil.plants.valve_cylinder:ValveCylinderPlant",
    params="hydrahil.plants.valve_cylinder:ValveCylinderParams",
    laws={"robust-pi": "hydrahil.controllers.robust_pi:RobustPI",
          "robust-pi-printed": "hydrahil.controllers.robust_pi:RobustPIPrinted"},
)

#: The same drive on J1939 at 250 kbit/s: 29-bit IDs (priority, proprietary PGN, source
#: address), 4 ms cycles; same signals, so the same plant, laws and contract.
VALVE_CYLINDER_J1939 = replace(VALVE_CYLINDER, name="valve-cylinder-j1939", dbc=DBC_DIR / "valve_cylinder_j1939.dbc")

EHA = Drive(
    name="eha",
    dbc=DBC_DIR / "eha.dbc",
    sensor_messages=("PlantMotion", "PlantHydraulics"),
    command_messages=("ValveVoltageFrame",),
    plant_status="PlantStatus",
    controller_status="ControllerStatus",
    contract=(
        SignalContract("PistonPosition", "plant", "m", 1e-6, 0.0, 0.5),
        SignalContract("PistonVelocity", "plant", "m/s", 1e-5, -5.0, 5.0),
        SignalContract("LoadPressure", "plant", "bar", 0.01, -200.0, 200.0),
        SignalContract("SpoolPosition", "plant", "%", 0.01, -100.0, 100.0),
        SignalContract("ValveVoltage", "controller", "V", 1e-3, -10.0, 10.0),
    ),
    exclusive=("ValveVoltage",),
    default_law="flatness",
    plant="hydrahil.plants.eha:EHAPlant",
    params="hydrahil.plants.eha:EHAParams",
    laws={"flatness": "hydrahil.controllers.flatness:FlatnessLaw"},
)

IDENTIFIED = Drive(
    name="identified",
    dbc=DBC_DIR / "identified.dbc",
    sensor_messages=("PlantMotion", "PlantAcceleration"),
    command_messages=("ValveVoltageFrame",),
    plant_status="PlantStatus",
    controller_status="ControllerStatus",
    contract=(
        SignalContract("PistonPosition", "plant", "m", 1e-6, -0.5, 0.5),
        SignalContract("PistonVelocity", "plant", "m/s", 1e-6, -0.2, 0.2),
        SignalContract("PistonAcceleration", "plant", "m/s^2", 1e-4, -10.0, 10.0),
        SignalContract("ValveVoltage", "controller", "V", 1e-3, -10.0, 10.0),
    ),
    exclusive=("ValveVoltage",),
    default_law="fsmc",
    plant="hydrahil.plants.identified:IdentifiedPlant",
    params="hydrahil.plants.identified:IdentifiedParams",
    laws={"pid": "hydrahil.controllers.pid:PID", "fsmc": "hydrahil.controllers.fsmc:FSMC"},
)

PUMP_CYLINDER = Drive(
    name="pump-cylinder",
    dbc=DBC_DIR / "pump_cylinder.dbc",
    sensor_messages=("PlantMotion", "PlantPressure", "PlantDrive"),
    command_messages=("PumpCommandFrame",),
    plant_status="PlantStatus",
    controller_status="ControllerStatus",
    contract=(
        SignalContract("PistonPosition", "plant", "m", 1e-6, -0.15, 0.15),
        SignalContract("PistonVelocity", "plant", "m/s", 1e-4),
        SignalContract("PressureA", "plant", "bar", 0.01, 0.0, 150.0),
        SignalContract("PressureB", "plant", "bar", 0.01, 0.0, 150.0),
        SignalContract("MotorSpeed", "plant", "rpm", 0.1, -1500.0, 1500.0),
        SignalContract("MotorCurrent", "plant", "A", 0.01),
        SignalContract("MotorSpeedCommand", "controller", "rpm", 0.1, -1500.0, 1500.0),
    ),
    exclusive=("MotorSpeedCommand",),
    default_law="ndc",
    plant="hydrahil.plants.pump_cylinder:PumpCylinderPlant",
    params="hydrahil.plants.pump_cylinder:PumpCylinderParams",
    laws={"ndc": "hydrahil.controllers.ndc:NeuralDisturbanceObserverControl",
          "pid": "hydrahil.controllers.pump_pid:PumpPID"},
    position_bounds=((-0.105, 0.105),),  # pump_cylinder.OUTPUT_BOUNDS
)

ARM2 = Drive(
    name="arm2",
    dbc=DBC_DIR / "arm2.dbc",
    sensor_messages=("Joint1Motion", "Joint2Motion", "Joint1Hydraulics", "Joint2Hydraulics"),
    command_messages=("ValveCommandFrame",),
    plant_status="PlantStatus",
    controller_status="ControllerStatus",
    contract=tuple(
        SignalContract(f"Joint{j}{name}", sender, unit, resolution, low, high)
        for j in (1, 2)
        for name, sender, unit, resolution, low, high in (
            ("Angle", "plant", "rad", 1e-5, -3.1416, 3.1416),
            ("Velocity", "plant", "rad/s", 1e-4, -5.0, 5.0),
            ("LoadPressure", "plant", "bar", 0.01, -200.0, 200.0),
            ("SpoolPosition", "plant", "%", 0.01, -100.0, 100.0))
    ) + tuple(SignalContract(f"ValveCommand{j}", "controller", "%", 0.01, -100.0, 100.0) for j in (1, 2)),
    exclusive=(),
    default_law="flatness",
    plant="hydrahil.plants.arm2:Arm2Plant",
    params="hydrahil.plants.arm2:Arm2Params",
    laws={"flatness": "hydrahil.controllers.arm2_flatness:Arm2Flatness"},
    tracked=("Joint1Angle", "Joint2Angle"),
    default_reference="smoothstep:0,0.5,-0.3@2:1.5|smoothstep:0,-0.6,0.4@2:1.5",  # [rad], joint 1 | joint 2
)

DRIVES = {d.name: d for d in (VALVE_CYLINDER, VALVE_CYLINDER_J1939, EHA, IDENTIFIED, PUMP_CYLINDER, ARM2)}


def get_drive(name: str) -> Drive:
    """The drive called ``name``; unknown names give a :class:`ConfigError`."""
    try:
        return DRIVES[name]
    except KeyError:
        raise ConfigError(f"unknown model {name!r}; choose from: {', '.join(DRIVES)}") from None
