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
    QUICK_STOP_OPTIONS,
    DriveProfile,
    DriveState,
)
from hydrahil.devices.cia406 import EncoderNode
from hydrahil.devices.eds import load_eds
from hydrahil.devices.slave.nmt import INITIALISING
from hydrahil.drives import Drive
from hydrahil.nodes.plant_engine import PlantEngine
from hydrahil.plants.pump_cylinder import PumpCylinderPlant
from hydrahil.trace import LabelledTrace, values_of

__all__ = ["DriveDevice", "DriveProfile", "DriveState", "build_drive_devices", "encoder_position"]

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
RPDO1_COMM = 0x1400
#: Velocity objects count 0.1 rpm; pressures 0.01 bar = 1000 Pa.
VELOCITY_STEP_RPM, PRESSURE_STEP_PA = 0.1, 1e3
_I16, _I32 = (-2**15, 2**15 - 1), (-2**31, 2**31 - 1)


def _clamp(value: float, limits: tuple[int, int]) -> int:
    return min(max(round(value), limits[0]), limits[1])


#: Parameters a master may set: object -> (profile attribute, value step, allowed codes;
#: None: any value, "positive": above zero).
Allowed = tuple[int, ...] | Literal["positive"] | None
PROFILE_PARAMETERS: dict[int, tuple[str, float | None, Allowed]] = {
    QUICK_STOP_OPTION: ("quick_stop_option", None, tuple(QUICK_STOP_OPTIONS)),
    FAULT_REACTION_OPTION: ("fault_reaction_option", None, tuple(FAULT_REACTION_OPTIONS)),
    MODE: ("mode", None, MODES),
    TARGET_VELOCITY: ("target", VELOCITY_STEP_RPM, None),
    MAX_PROFILE_VELOCITY: ("max_velocity", VELOCITY_STEP_RPM, None),
    VELOCITY_WINDOW: ("velocity_window", VELOCITY_STEP_RPM, None),
    VELOCITY_THRESHOLD: ("velocity_threshold", VELOCITY_STEP_RPM, None),
    ACCELERATION: ("acceleration", 1.0, "positive"),
    DECELERATION: ("deceleration", 1.0, "positive"),
    QUICK_STOP_DECELERATION: ("quick_stop_deceleration", 1.0, "positive"),
}


def checked(value: int, allowed: Allowed) -> int:
    """``value`` if the parameter allows it, else the SDO abort code of CiA 301."""
    if allowed == "positive" and value <= 0:
        raise SdoAbortedError(sdo.ABORT_VALUE_TOO_LOW)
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
                 od: canopen.ObjectDictionary | None = None, record: bool = True, name: str = "") -> None:
        super().__init__(od if od is not None else load_eds(EDS_NAME, node_id), node_id, period_s,
                         name or f"drive-{node_id}")
        self.drive, self.plant, self.record = drive, plant, record
        self.profile = DriveProfile()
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
        self._live = {
            STATUSWORD: lambda: self.profile.statusword(self._signals()["MotorSpeed"]),
            ERROR_CODE: lambda: self.profile.error_code,
            MODE_DISPLAY: lambda: self.profile.mode,
            VELOCITY_ACTUAL: lambda: _clamp(self._signals()["MotorSpeed"] / VELOCITY_STEP_RPM, _I32),
            VELOCITY_DEMAND: lambda: _clamp(self.profile.demand / VELOCITY_STEP_RPM, _I32),
            PRESSURE_A: lambda: _clamp(self._signals()["PressureA"] * 1e5 / PRESSURE_STEP_PA, _I16),
            PRESSURE_B: lambda: _clamp(self._signals()["PressureB"] * 1e5 / PRESSURE_STEP_PA, _I16),
            CURRENT_ACTUAL: lambda: _clamp(self._signals()["MotorCurrent"] * 1e6 / self.rated_current_ma, _I16),
            STROKE: lambda: round(plant.params.L * 1e6),
        }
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
        attribute, step, allowed = PROFILE_PARAMETERS[index]
        value = checked(value, allowed)
        setattr(self.profile, attribute, value if step is None else value * step)

    def _load_parameters(self) -> None:
        """Take every parameter from the store (after a reset: the EDS defaults)."""
        for index in PROFILE_PARAMETERS:
            self._set_parameter(index, self.integer(index))
        self.rated_current_ma = float(self.integer(RATED_CURRENT))
        self.rpdo_deadline_s = self.integer(RPDO1_COMM, 5) * 1e-3
        self._last_rpdo = None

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


def build_drive_devices(drive: Drive, plant: PumpCylinderPlant, node_id: int = DEFAULT_NODE_ID,
                        encoder_node_id: int | None = None, period_s: float = 1e-3,
                        encoder_period_s: float | None = None, record: bool = True) -> dict[str, CanopenSlave]:
    """The CiA 402 drive and its CiA 406 encoder by name, the drive first.

    The encoder (node ``encoder_node_id``, default ``node_id + 1``, cycle
    ``encoder_period_s``, default ``period_s``) counts the piston position from the
    retracted end of the stroke (:func:`encoder_position`), as a linear encoder on the
    cylinder does; the drive shares its plant with it.
    """
    device = DriveDevice(drive, plant, node_id, period_s, record=record)
    device.share_plant()
    half_stroke = plant.params.L / 2.0

    def from_retracted_end(now: float) -> dict | None:
        signals = device.sample(now)
        if signals is None:
            return None
        return {**signals, "PistonPosition": encoder_position(signals["PistonPosition"], half_stroke)}

    encoder = EncoderNode(from_retracted_end, node_id + 1 if encoder_node_id is None else encoder_node_id,
                          encoder_period_s or period_s)
    return {"drive": device, "encoder": encoder}


def encoder_position(x: float, half_stroke: float) -> float:
    """Position from the retracted end [m] of a piston at ``x`` [m] from mid-stroke."""
    return x + half_stroke
