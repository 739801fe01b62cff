"""The emulated CiA 402 servo drive of the pump-controlled cylinder: a CANopen slave whose
motor speed drives the plant.

The drive (default node ID 32, object dictionary from the shipped ``cia402_drive`` EDS)
runs the device state machine of :mod:`hydrahil.devices.cia402_profile` from the control
word 0x6040 in profile velocity mode and integrates the plant on every tick with the
motor speed (the profile's demand velocity) held since the last one
(:class:`DriveDevice`). Its CiA 406 encoder shares the plant
(:func:`build_drive_devices`). Velocities [rpm], pressures [bar], times [s].
"""
from __future__ import annotations

from typing import Literal

import canopen
from canopen import objectdictionary
from canopen.sdo import SdoAbortedError
from canopen.sdo import constants as sdo

from hydrahil.bus.node import Clock, Send
from hydrahil.devices.canopen_slave import CanopenSlave, decoded_integer
from hydrahil.devices.cia402_profile import (
    FAULT_REACTION_OPTIONS,
    MODES,
    NO_MODE,
    QUICK_STOP_OPTIONS,
    SUPPORTED_MODE_BITS,
    DriveProfile,
    DriveState,
    supported_velocity_modes,
)
from hydrahil.devices.cia402_units import OWN_UNITS, DriveUnits, drive_units
from hydrahil.devices.cia406 import EncoderNode
from hydrahil.devices.eds import load_eds
from hydrahil.devices.eds_check import Need, object_of
from hydrahil.devices.maker_eds import ERROR_CONTROL, MakerOd, OneOf, maker_od
from hydrahil.devices.slave.nmt import INITIALISING
from hydrahil.drives import Drive
from hydrahil.errors import EdsError
from hydrahil.nodes.plant_engine import PlantEngine
from hydrahil.plants.pump_cylinder import PumpCylinderPlant
from hydrahil.trace import LabelledTrace, values_of

__all__ = ["DriveDevice", "DriveProfile", "DriveState", "build_drive_devices", "drive_od", "encoder_position"]

S = DriveState

EDS_NAME = "cia402_drive"
DEFAULT_NODE_ID = 32
#: EMCY / 0x603F error codes: RPDO deadline missed (CiA 301), heartbeat of the master lost,
#: plant state not finite (internal software), piston at an end of its stroke (manufacturer).
EMCY_RPDO_TIMEOUT, EMCY_HEARTBEAT_LOST, EMCY_NON_FINITE, EMCY_END_STOP = 0x8250, 0x8130, 0x6100, 0xFF01
#: Error register bits (0x1001) that go with each code, besides the generic bit.
ERROR_REGISTER = {EMCY_RPDO_TIMEOUT: 0x10, EMCY_HEARTBEAT_LOST: 0x10, EMCY_NON_FINITE: 0x00, EMCY_END_STOP: 0x80}
CONTROLWORD, STATUSWORD, ERROR_CODE = 0x6040, 0x6041, 0x603F
QUICK_STOP_OPTION, FAULT_REACTION_OPTION, MODE, MODE_DISPLAY = 0x605A, 0x605E, 0x6060, 0x6061
VELOCITY_DEMAND, VELOCITY_ACTUAL, VELOCITY_WINDOW, VELOCITY_THRESHOLD = 0x606B, 0x606C, 0x606D, 0x606F
RATED_CURRENT, CURRENT_ACTUAL, MAX_PROFILE_VELOCITY = 0x6075, 0x6078, 0x607F
ACCELERATION, DECELERATION, QUICK_STOP_DECELERATION, TARGET_VELOCITY = 0x6083, 0x6084, 0x6085, 0x60FF
PRESSURE_A, PRESSURE_B, STROKE = 0x2101, 0x2102, 0x2103
SUPPORTED_MODES = 0x6502
RPDO1_COMM = 0x1400
#: The profile's device type 0x1000: CiA 402, servo drive (type 2).
DEVICE_TYPE_402 = 0x00020192
_U16, _I8, _I32T = (objectdictionary.UNSIGNED16,), (objectdictionary.INTEGER8,), (objectdictionary.INTEGER32,)
#: What the emulated drive needs of a maker's EDS: state machine, a velocity mode, NMT error control.
EMULATION_NEEDS: tuple[Need | OneOf, ...] = (
    Need(CONTROLWORD, 0, "control word", _U16, write=True, pdo=True),
    Need(STATUSWORD, 0, "status word", _U16, pdo=True),
    Need(MODE, 0, "modes of operation", _I8, write=True),
    Need(MODE_DISPLAY, 0, "modes of operation display", _I8),
    Need(TARGET_VELOCITY, 0, "target velocity", _I32T, write=True, pdo=True),
    Need(VELOCITY_ACTUAL, 0, "velocity actual value", _I32T, pdo=True),
    ERROR_CONTROL,
)
#: Pressures count 0.01 bar = 1000 Pa (velocities: :mod:`~hydrahil.devices.cia402_units`).
PRESSURE_STEP_PA = 1e3
_I16, _I32 = (-2**15, 2**15 - 1), (-2**31, 2**31 - 1)


def _clamp(value: float, limits: tuple[int, int]) -> int:
    return min(max(round(value), limits[0]), limits[1])


#: Parameters a master may set: object -> (profile attribute, unit of a value - a code,
#: a velocity or an acceleration (:class:`~hydrahil.devices.cia402_units.DriveUnits`) -,
#: allowed codes; None: any value, "positive": above zero, "modes": the drive's modes).
Allowed = tuple[int, ...] | Literal["positive", "modes"] | None
Unit = Literal["code", "velocity", "acceleration"]
PROFILE_PARAMETERS: dict[int, tuple[str, Unit, Allowed]] = {
    QUICK_STOP_OPTION: ("quick_stop_option", "code", tuple(QUICK_STOP_OPTIONS)),
    FAULT_REACTION_OPTION: ("fault_reaction_option", "code", tuple(FAULT_REACTION_OPTIONS)),
    MODE: ("mode", "code", "modes"),
    TARGET_VELOCITY: ("target", "velocity", None),
    MAX_PROFILE_VELOCITY: ("max_velocity", "velocity", None),
    VELOCITY_WINDOW: ("velocity_window", "velocity", None),
    VELOCITY_THRESHOLD: ("velocity_threshold", "velocity", None),
    ACCELERATION: ("acceleration", "acceleration", "positive"),
    DECELERATION: ("deceleration", "acceleration", "positive"),
    QUICK_STOP_DECELERATION: ("quick_stop_deceleration", "acceleration", "positive"),
}


def checked(value: int, allowed: Allowed, modes: tuple[int, ...] = MODES) -> int:
    """``value`` if the parameter allows it (``modes``: the drive's modes of operation), else
    the SDO abort code of CiA 301."""
    if allowed == "positive" and value <= 0:
        raise SdoAbortedError(sdo.ABORT_VALUE_TOO_LOW)
    if allowed == "modes":
        allowed = modes
    if isinstance(allowed, tuple) and value not in allowed:
        raise SdoAbortedError(sdo.ABORT_INVALID_VALUE)
    return value


class DriveDevice(CanopenSlave):
    """The pump-controlled cylinder's servo drive: a CiA 402 slave in profile velocity mode.

    Every tick integrates the plant with the motor speed held since the last tick, then
    steps :class:`DriveProfile`: its demand velocity [rpm] is the plant's motor speed
    command from then on (zero unless OPERATION ENABLED, ramping down in QUICK STOP
    ACTIVE and FAULT REACTION ACTIVE). A SYNC integrates the plant up to its instant
    first, so the synchronous TPDOs carry the values at the SYNC.

    Faults, each an EMCY and the fault reaction: no RPDO1 within its event timer
    (0x1400 sub 5 [ms], armed by the first RPDO1) while OPERATION ENABLED (0x8250; in
    other states only the EMCY); the master's heartbeat lost while OPERATION ENABLED
    (0x8130, the EMCY is the communication layer's); a non-finite plant state (0x6100:
    the plant stays stopped, the fault cannot be reset); the piston reaching an end of
    its stroke (0xFF01). A fault reset sends the error reset EMCY (0x0000).

    Parameters
    ----------
    drive : Drive
        The pump-cylinder drive (its contract gives the trace's units).
    plant : PumpCylinderPlant
    node_id : int
    period_s : float
        Tick period [s].
    od : canopen.ObjectDictionary, optional
        Default: the shipped ``cia402_drive`` EDS for ``node_id``.
    maker : bool
        ``od`` is a maker's (:func:`drive_od`): its manufacturer objects are stored values
        (hydrahil's port pressures and stroke 0x2101-0x2103 are not assumed), its profile
        objects serve where the file has them, its modes are the velocity modes 0x6502
        lists, its units those of its factor group (:mod:`~hydrahil.devices.cia402_units`).
    record : bool
        Keep :attr:`trace`, one row every tick (layout of :mod:`hydrahil.trace`).

    Attributes
    ----------
    profile : DriveProfile
    faults : dict
        Counts of each fault kind.
    trace : LabelledTrace
    """

    def __init__(self, drive: Drive, plant: PumpCylinderPlant, node_id: int = DEFAULT_NODE_ID, period_s: float = 1e-3,
                 od: canopen.ObjectDictionary | None = None, record: bool = True, name: str = "",
                 maker: bool = False) -> None:
        super().__init__(od if od is not None else load_eds(EDS_NAME, node_id), node_id, period_s,
                         name or f"drive-{node_id}")
        self.drive, self.plant, self.record, self.maker = drive, plant, record, maker
        self.profile = DriveProfile()
        if maker:
            self.profile.mode = NO_MODE   # until a master sets one
        self.units: DriveUnits = OWN_UNITS
        self.modes: tuple[int, ...] = MODES
        self.faults = dict.fromkeys(("command_timeout", "heartbeat_lost", "non_finite", "end_stop"), 0)
        #: Integrates the plant, skipping empty intervals (a SYNC at a tick's instant), and
        #: keeps its signals, a non-finite one counting as a divergence.
        self.engine = PlantEngine(plant, {c.name: c.unit for c in drive.contract}, skip_empty=True,
                                  watch_sensors=True)
        self.trace: LabelledTrace = self.engine.trace
        self._outputs = values_of(self.trace.names("output"))
        self.t0 = self._last_step = 0.0
        self.rated_current_ma = 1.0
        self.rpdo_deadline_s = 0.0
        self._last_rpdo: float | None = None  # deadline monitoring armed since this RPDO1 [s]
        live = {
            STATUSWORD: lambda: self.profile.statusword(self._signals()["MotorSpeed"]),
            ERROR_CODE: lambda: self.profile.error_code,
            MODE_DISPLAY: lambda: self.profile.mode,
            VELOCITY_ACTUAL: lambda: _clamp(self._signals()["MotorSpeed"] / self.units.rpm, _I32),
            VELOCITY_DEMAND: lambda: _clamp(self.profile.demand / self.units.rpm, _I32),
            CURRENT_ACTUAL: lambda: _clamp(self._signals()["MotorCurrent"] * 1e6 / self.rated_current_ma, _I16),
        }
        if not maker:
            live |= {
                PRESSURE_A: lambda: _clamp(self._signals()["PressureA"] * 1e5 / PRESSURE_STEP_PA, _I16),
                PRESSURE_B: lambda: _clamp(self._signals()["PressureB"] * 1e5 / PRESSURE_STEP_PA, _I16),
                STROKE: lambda: round(plant.params.L * 1e6),
            }
        self._live = {index: getter for index, getter in live.items() if index in self.store}
        self.local.add_read_callback(self._read_live)
        self.local.add_write_callback(self._on_write)
        self._load_parameters()

    # --- object dictionary ----------------------------------------------------------------
    def _read_live(self, index: int, subindex: int, od: objectdictionary.ODVariable, **_: object) -> int | None:
        getter = self._live.get(index)
        return getter() if getter is not None else None

    def _on_write(self, index: int, subindex: int, od: objectdictionary.ODVariable, data: bytes,
                  **_: object) -> None:
        """Write callback: control word, parameters and the RPDO1 deadline; refusals abort."""
        if index == CONTROLWORD:
            before = self.profile.state
            self._state_changed(before, self.profile.command(decoded_integer(od, data)))
        elif index in PROFILE_PARAMETERS:
            self._set_parameter(index, decoded_integer(od, data))
        elif index == RATED_CURRENT:
            self.rated_current_ma = float(checked(decoded_integer(od, data), "positive"))
        elif index == RPDO1_COMM and subindex == 5:
            self.rpdo_deadline_s = decoded_integer(od, data) * 1e-3
            self._last_rpdo = None

    def _set_parameter(self, index: int, value: int) -> None:
        attribute, unit, allowed = PROFILE_PARAMETERS[index]
        value = checked(value, allowed, self.modes)
        step = {"code": 1, "velocity": self.units.rpm, "acceleration": self.units.rpm_per_s}[unit]
        setattr(self.profile, attribute, value * step)

    def _load_parameters(self) -> None:
        """Take every parameter the store has from it (after a reset: the EDS defaults); a
        maker's default the drive cannot take (an acceleration of 0) leaves the profile's."""
        if self.maker:
            self.units = drive_units(self._integer_or_none)
            supported = self._integer_or_none(SUPPORTED_MODES, 0)
            self.modes = (NO_MODE, *supported_velocity_modes(supported))
        for index in PROFILE_PARAMETERS:
            if index not in self.store:
                continue
            try:
                self._set_parameter(index, self.integer(index))
            except SdoAbortedError:
                if not self.maker:
                    raise
        if RATED_CURRENT in self.store and self.integer(RATED_CURRENT) > 0:
            self.rated_current_ma = float(self.integer(RATED_CURRENT))
        self.rpdo_deadline_s = self.integer(RPDO1_COMM, 5) * 1e-3 if object_of(self.store.od, RPDO1_COMM, 5) else 0.0
        self._last_rpdo = None

    def _integer_or_none(self, index: int, subindex: int) -> int | None:
        """The integer object ``index``:``subindex``; None where the dictionary has none or it holds nothing."""
        if object_of(self.store.od, index, subindex) is None:
            return None
        try:
            return self.integer(index, subindex)
        except (SdoAbortedError, EdsError):
            return None

    # --- Node protocol and slave hooks ------------------------------------------------------
    def start(self, now: float, send: Send, clock: Clock | None = None) -> None:
        """Boot at ``now`` [s] with the motor stopped."""
        self.engine.start(now)
        self.t0 = self._last_step = now
        super().start(now, send, clock)

    def device_tick(self, now: float) -> None:
        """Integrate to ``now``, raise the faults seen, step the profile, hold its demand."""
        engine = self.engine
        with engine.plant_lock:
            engine.advance_to(now)
            end_stops = engine.take_end_stops()
        for _ in range(end_stops):
            self.faults["end_stop"] += 1
            self._fault(EMCY_END_STOP)
        if self.diverged and self.profile.state not in (S.FAULT_REACTION_ACTIVE, S.FAULT):
            self.faults["non_finite"] += 1
            self._fault(EMCY_NON_FINITE)
        self._check_deadline(now)
        before = self.profile.state
        demand = self.profile.step(now - self._last_step)
        self._last_step = now
        self._state_changed(before, self.profile.state)
        with engine.plant_lock:
            if self.diverged:
                self.plant.fail_safe()
            else:
                self.plant.apply_command({self.plant.command_signal: demand})
        if self.record:
            engine.record(now, self._outputs(self._signals()))

    def on_sync(self, now: float) -> None:
        """Integrate the plant up to the SYNC: the synchronous TPDOs carry its values."""
        with self.engine.plant_lock:
            self.engine.advance_to(now)

    def on_rpdo(self, number: int, now: float) -> None:
        """RPDO1 (control word, target velocity) arms or restarts its deadline."""
        if number == 1:
            self._last_rpdo = now

    def on_heartbeat_lost(self, producer_id: int, now: float) -> None:
        """The master's heartbeat stopped: the fault reaction while OPERATION ENABLED."""
        self.faults["heartbeat_lost"] += 1
        if self.profile.state is S.OPERATION_ENABLED:
            self.profile.fault(EMCY_HEARTBEAT_LOST)

    def on_guarding_lost(self, now: float) -> None:
        """The master's guard requests stopped: the same fault reaction as a lost heartbeat."""
        self.on_heartbeat_lost(0, now)

    def on_nmt_state(self, old: str, new: str) -> None:
        """A reset (node or communication) takes the parameters from the reset store."""
        if new == INITIALISING:
            self._load_parameters()

    def on_reset_node(self) -> None:
        """Application reset: the state machine back to NOT READY TO SWITCH ON, motor stopped."""
        self.profile.reset()
        self._load_parameters()
        with self.engine.plant_lock:
            self.plant.fail_safe()

    # --- plant --------------------------------------------------------------------------
    def _signals(self) -> dict[str, float]:
        """The plant's signals [DBC units] after its last interval (the last finite ones once diverged)."""
        signals = self.engine.signals
        assert signals is not None  # watched: kept after every interval
        return signals

    @property
    def diverged(self) -> bool:
        """The plant diverged: it stays stopped for the rest of the run."""
        return self.engine.diverged

    @property
    def fault_message(self) -> str:
        """Why the plant diverged; empty before."""
        return self.engine.fault_message

    def share_plant(self) -> None:
        """Let the encoder sample the plant from its own thread (:meth:`sample`): lock it."""
        self.engine.share_plant()

    def sample(self, now: float) -> dict[str, float] | None:
        """The plant's signals at ``now`` [s, DBC units], integrated up to it; None once diverged."""
        return self.engine.sample(now)

    # --- faults -------------------------------------------------------------------------
    def _check_deadline(self, now: float) -> None:
        if self._last_rpdo is None or self.rpdo_deadline_s <= 0 or now - self._last_rpdo <= self.rpdo_deadline_s:
            return
        self._last_rpdo = None
        self.faults["command_timeout"] += 1
        if self.profile.state is S.OPERATION_ENABLED:
            self._fault(EMCY_RPDO_TIMEOUT)
        else:
            self.emcy(EMCY_RPDO_TIMEOUT, ERROR_REGISTER[EMCY_RPDO_TIMEOUT])

    def _fault(self, code: int) -> None:
        """Fault ``code``: the fault reaction (at once for a non-finite state) and its EMCY."""
        persistent = code == EMCY_NON_FINITE
        self.profile.fault(code, persistent=persistent, at_once=persistent)
        self.emcy(code, ERROR_REGISTER[code])

    def _state_changed(self, before: DriveState, after: DriveState) -> None:
        if before is S.FAULT and after is not S.FAULT:
            self.clear_emcy()

    def summary(self) -> dict:
        """The slave's counts, the 402 state, refused commands and fault counts."""
        return {**super().summary(), "drive_state": self.profile.state.value, "error_code": self.profile.error_code,
                "refused_commands": self.profile.refused, **{f"fault_{k}": v for k, v in self.faults.items()},
                "fault_message": self.fault_message}


def drive_od(path: str, node_id: int) -> MakerOd:
    """A maker's EDS/DCF file ``path`` as the emulated drive's object dictionary (:func:`maker_od`).

    Raises
    ------
    EdsError
        The file lacks what the emulation needs (:data:`EMULATION_NEEDS`, a velocity mode
        in 0x6502 where it has one), every missing object named.
    """
    every_velocity_mode = sum(SUPPORTED_MODE_BITS.values())
    made = maker_od(path, node_id, 402, DEVICE_TYPE_402, "CiA 402 drive", EMULATION_NEEDS,
                    {SUPPORTED_MODES: every_velocity_mode})
    modes = made.od.get(SUPPORTED_MODES)
    if modes is None:
        made.warnings.append(f"{path}: no 0x6502 (supported drive modes); the emulated drive takes "
                             f"profile velocity (3) and cyclic synchronous velocity (9)")
        return made
    listed = modes.value if isinstance(modes.value, int) else modes.default
    if isinstance(listed, int) and not supported_velocity_modes(listed):
        names = " or ".join(f"{mode} (bit {bit.bit_length() - 1})" for mode, bit in SUPPORTED_MODE_BITS.items())
        raise EdsError(f"{path} cannot be emulated as a CiA 402 drive: its 0x6502 (supported drive modes) "
                       f"0x{listed:08X} lists no velocity mode {names}")
    return made


def build_drive_devices(drive: Drive, plant: PumpCylinderPlant, node_id: int = DEFAULT_NODE_ID,
                        encoder_node_id: int | None = None, period_s: float = 1e-3,
                        encoder_period_s: float | None = None, record: bool = True,
                        od: canopen.ObjectDictionary | None = None,
                        encoder_od: canopen.ObjectDictionary | None = None) -> dict[str, CanopenSlave]:
    """The CiA 402 drive and its CiA 406 encoder by name, the drive first.

    ``od``, ``encoder_od``: a maker's object dictionary for the drive (:func:`drive_od`) and
    for the encoder (:func:`~hydrahil.devices.cia406.encoder_od`); None: the shipped one.

    The encoder (node ``encoder_node_id``, default ``node_id + 1``, cycle
    ``encoder_period_s``, default ``period_s``) counts the piston position from the
    retracted end of the stroke (:func:`encoder_position`), as a linear encoder on the
    cylinder does; the drive shares its plant with it.
    """
    device = DriveDevice(drive, plant, node_id, period_s, od=od, record=record, maker=od is not None)
    device.share_plant()
    half_stroke = plant.params.L / 2.0

    def from_retracted_end(now: float) -> dict | None:
        signals = device.sample(now)
        if signals is None:
            return None
        return {**signals, "PistonPosition": encoder_position(signals["PistonPosition"], half_stroke)}

    encoder = EncoderNode(from_retracted_end, node_id + 1 if encoder_node_id is None else encoder_node_id,
                          encoder_period_s or period_s, od=encoder_od)
    return {"drive": device, "encoder": encoder}


def encoder_position(x: float, half_stroke: float) -> float:
    """Position from the retracted end [m] of a piston at ``x`` [m] from mid-stroke."""
    return x + half_stroke
