"""The emulated CiA 408 proportional valve: a CANopen slave whose spool drives the plant.

The valve (default node ID 16, object dictionary from the shipped ``cia408_valve`` EDS)
runs the device state machine of :mod:`hydrahil.devices.cia408_profile` from the control
word 0x6040 and integrates the drive's plant on every tick, whatever its NMT state. At
each tick t_k: the plant is integrated over [t_{k-1}, t_k] with the spool command held
since t_{k-1}; faults are checked; the actual values are stored; then the spool command
for [t_k, t_{k+1}] is taken: the spool setpoint 0x6300 in ACTIVE, the hold setpoint 0x6314
in HOLD, closed (0) in every other state. INTEGER16 spool values: 16384 (0x6311) = 100 %
of the rated opening; a setpoint beyond +-100 % is clipped and raises status bit 10.

Control modes (0x6043): 1 spool position open loop, 2 spool position closed loop. The
valve's own spool position loop is the plant's spool model (ideal, or the first-order
lag ``tau_v`` / ``Tsv``), so both modes move the spool alike; in closed loop the valve
also watches the control deviation and sets status bit 11 while the spool actual value
is more than :data:`DEVIATION_LIMIT` off the setpoint in effect (HOLD, ACTIVE). Device
mode 0x6042: 1, setpoint via bus. Both modes may be changed only outside HOLD and ACTIVE:
elsewhere the write is refused with SDO abort 0x08000022 (present device state).

Faults (EMCY, then the fault state of :data:`~hydrahil.devices.cia408_profile.FAULT_REACTIONS`,
spool closed in every one):

- command timeout: in ACTIVE no write of 0x6040 or 0x6300 (RPDO or SDO) for 0x2103 ms
  (0 = off), counted from the tick that took the last one, on the tick times (ticks the
  real-time loop skipped count as time); EMCY 0x8250. A lost heartbeat of a monitored node (0x1016; the slave sends
  EMCY 0x8130) leads to the same fault state. Both are gone with the next command.
- non-finite plant state: EMCY 0x6100; the plant stays frozen, no reset clears it.
- end stop: the piston reached an end of its stroke (an event: a reset may follow at once;
  the next arrival at a stop raises it again); EMCY 0xFF01.

A reset that takes the valve out of its fault state clears the error register and sends
the EMCY "error reset" (0x0000). A control word the state machine refuses is stored and
answered like any other; the status word shows the state it kept (the profile: the
control word bits do not raise the state of a fault state).

:meth:`ValveDevice.summary` adds to the slave's counts: ``device_state``, ``status_word``,
``control_words_refused``, ``transitions`` (taken, by TR number), ``emcy_by_fault``,
``fault`` (the divergence message), ``state_ticks`` (ticks per state),
``commands_guarded``, and the running figures ``piston_min_m``, ``piston_max_m``,
``spool_peak_pct`` [% of the rated opening] and ``setpoint_clipped_ticks``.
"""
from __future__ import annotations

import math
from collections import Counter

import canopen
from canopen import objectdictionary
from canopen.sdo import SdoAbortedError

from hydrahil.devices.canopen_slave import CanopenSlave, decoded_integer
from hydrahil.devices.cia406 import EncoderNode
from hydrahil.devices.cia408_profile import FAULT_REACTIONS, FaultReaction, ValveProfile, ValveState
from hydrahil.devices.eds import load_eds
from hydrahil.devices.eds_check import Need
from hydrahil.devices.maker_eds import ERROR_CONTROL, MakerOd, OneOf, maker_od
from hydrahil.drives import VALVE_CYLINDER, Drive
from hydrahil.errors import ConfigError
from hydrahil.nodes.factory import load_matrix
from hydrahil.nodes.plant_engine import PlantEngine
from hydrahil.plants.eha import EHAPlant
from hydrahil.plants.valve_cylinder import ValveCylinderPlant
from hydrahil.trace import values_of

__all__ = ["ValveDevice", "ValveProfile", "ValveState", "build_valve_devices", "spool_input"]

EDS_NAME = "cia408_valve"
DEFAULT_NODE_ID = 16
CONTROL_WORD, STATUS_WORD, DEVICE_MODE, CONTROL_MODE = 0x6040, 0x6041, 0x6042, 0x6043
SPOOL_SETPOINT, SPOOL_ACTUAL, SPOOL_REFERENCE, SPOOL_HOLD = 0x6300, 0x6301, 0x6311, 0x6314
PRESSURE_ACTUAL = 0x6381
PORT_A_PRESSURE, PORT_B_PRESSURE, COMMAND_TIMEOUT = 0x2101, 0x2102, 0x2103
#: The profile's device type 0x1000 (CiA 408) and 100 % spool opening (0x6311's default).
DEVICE_TYPE_408, FULL_SCALE = 0x00000198, 16384
_U16, _I8, _I16 = (objectdictionary.UNSIGNED16,), (objectdictionary.INTEGER8,), (objectdictionary.INTEGER16,)
#: What the emulated valve needs of a maker's EDS.
EMULATION_NEEDS: tuple[Need | OneOf, ...] = (
    Need(CONTROL_WORD, 0, "control word", _U16, write=True, pdo=True),
    Need(STATUS_WORD, 0, "status word", _U16, pdo=True),
    Need(DEVICE_MODE, 0, "device mode", _I8 + _I16, write=True),
    Need(CONTROL_MODE, 0, "control mode", _I8 + _I16, write=True),
    Need(SPOOL_SETPOINT, 0, "spool position setpoint", _I16, write=True, pdo=True),
    Need(SPOOL_ACTUAL, 0, "spool position actual value", _I16, pdo=True),
    ERROR_CONTROL,
)
OPEN_LOOP, CLOSED_LOOP = 1, 2
#: Closed-loop control deviation limit [increments]: 1 % of the rated opening.
DEVIATION_LIMIT = 164
#: SDO abort: data cannot be transferred or stored because of the present device state.
ABORT_DEVICE_STATE = 0x08000022
#: A lost heartbeat: the slave already sent its EMCY 0x8130; the valve leaves ACTIVE as on a timeout.
REACTIONS = {**FAULT_REACTIONS, "heartbeat_lost": FaultReaction(0x8130, 0x11, 2)}
#: Faults the next command (a write of 0x6040 or 0x6300) clears.
COMMUNICATION_FAULTS = ("command_timeout", "heartbeat_lost")
_INT16 = (-2**15, 2**15 - 1)


def to_int16(value: float) -> int:
    """``value`` rounded and clipped to the INTEGER16 range."""
    return min(max(round(value), _INT16[0]), _INT16[1])


def spool_input(drive: Drive) -> tuple[str, float]:
    """The command signal of ``drive``'s plant that positions the spool, and its DBC units
    per % of the rated opening (the signal's range is +-100 %).

    Raises
    ------
    ConfigError
        The drive has no valve spool commanded by one symmetric signal.
    """
    commands = [c for c in drive.contract if c.sender == "controller"]
    spool = any(c.name == "SpoolPosition" for c in drive.contract)
    if len(commands) != 1 or not spool or commands[0].maximum is None or commands[0].minimum != -commands[0].maximum:
        raise ConfigError(f"a CiA 408 valve drives one spool; model {drive.name} has none "
                          "(use valve-cylinder or eha)")
    return commands[0].name, commands[0].maximum / 100.0


class ValveDevice(CanopenSlave):
    """A CiA 408 proportional valve on CANopen, integrating ``plant`` on its ticks.

    Parameters
    ----------
    plant : ValveCylinderPlant or EHAPlant
        The drive's plant, shared with the encoder.
    node_id : int
        CANopen node ID (default 16).
    period_s : float
        Tick period [s]: integration, timeouts, heartbeat and event timers.
    drive : Drive
        The plant's drive (its matrix gives the trace's units).
    record : bool
        Keep :attr:`trace`, one row per tick; else only the running figures of :meth:`summary`.
    od : canopen.ObjectDictionary, optional
        Default: the shipped ``cia408_valve`` EDS for ``node_id``.
    name : str
        Name in reports.
    reactions : dict, optional
        Fault name -> :class:`~hydrahil.devices.cia408_profile.FaultReaction` (default :data:`REACTIONS`).

    Attributes
    ----------
    profile : ValveProfile
    engine : PlantEngine
        Integrates the plant (with the held spool command), samples it and records its
        trace.
    trace : LabelledTrace
        The plant's trace (layout of :mod:`hydrahil.trace`, as a PlantNode's).
    """

    def __init__(self, plant: ValveCylinderPlant | EHAPlant, node_id: int = DEFAULT_NODE_ID, period_s: float = 1e-3,
                 drive: Drive = VALVE_CYLINDER, record: bool = True, od: canopen.ObjectDictionary | None = None,
                 name: str = "valve", reactions: dict[str, FaultReaction] | None = None, maker: bool = False) -> None:
        self.command_signal, self.units_per_percent = spool_input(drive)
        super().__init__(od if od is not None else load_eds(EDS_NAME, node_id), node_id, period_s, name)
        matrix = load_matrix(drive)
        self.engine = PlantEngine(plant, {n: matrix.signal(n).unit or "" for n in plant.sensors()})
        self.plant = plant
        self.drive = drive
        self.record = record
        self.maker = maker
        self.profile = ValveProfile(REACTIONS if reactions is None else reactions)
        self.local.add_write_callback(self._on_write)
        #: 100 % of the rated opening [increments] (0x6311, a constant; 16384 where the file has none).
        self.full_scale = self.integer(SPOOL_REFERENCE) if SPOOL_REFERENCE in self.store else FULL_SCALE
        self._spool_actual = 0
        self._command_taken = False      # a command arrived since the last tick
        self._last_command_s = 0.0       # time of the tick that took the last command [s]
        self._outputs = values_of(self.trace.names("output"))
        self.state_ticks: Counter = Counter()
        self.emcy_sent: Counter = Counter()
        self.figures = {"piston_min_m": math.inf, "piston_max_m": -math.inf, "spool_peak_pct": 0.0,
                        "setpoint_clipped_ticks": 0}
        self._publish_status()

    @property
    def trace(self):
        return self.engine.trace

    # --- Node protocol ---------------------------------------------------------------------
    def start(self, now, send, clock=None):
        self.engine.start(now)
        self._last_command_s = now
        super().start(now, send, clock)
        self.profile.initialised()
        self._publish_status()

    def device_tick(self, now: float) -> None:
        """Integrate to ``now`` [s], check faults, store actual values, take the spool command."""
        profile, engine = self.profile, self.engine
        if profile.state is ValveState.FAULT_REACTION:
            profile.reaction_done()   # the reaction (spool closed) took its tick
        with engine.plant_lock:
            engine.advance_to(now)
            diverged = engine.diverged
            signals = None if diverged else self.plant.sensors()
            end_stop_reached = engine.take_end_stops() > 0
        if diverged:
            self._raise("non_finite")
        if end_stop_reached:
            self._raise("end_stop")
            profile.clear("end_stop")   # an event: the fault state keeps it, a reset may follow
        if self._command_taken:
            self._last_command_s, self._command_taken = now, False
        timeout_ms = 0 if self.maker else self.integer(COMMAND_TIMEOUT)   # hydrahil's own object
        # a time, not a count of ticks: a busy host may skip some (half a tick of rounding)
        if profile.state is ValveState.ACTIVE and timeout_ms and \
                now - self._last_command_s >= timeout_ms * 1e-3 - self.period_s / 2:
            self._raise("command_timeout")
        if signals is not None:
            self._store_actuals(signals)
        self._take_spool_command()
        self._publish_status()
        self.state_ticks[profile.state.name] += 1
        if self.record:
            outputs = self._outputs(signals) if signals is not None else (math.nan,) * len(self.trace.names("output"))
            engine.record(now, outputs)

    def on_reset_node(self) -> None:
        """Application reset: the state machine restarts (TR0, TR1); the plant runs on."""
        self.profile.power_on()
        self.profile.initialised()
        self._publish_status()

    def on_heartbeat_lost(self, producer_id: int, now: float) -> None:
        """A monitored heartbeat stopped: the fault reaction of a command timeout (the EMCY is the slave's)."""
        self.profile.fault("heartbeat_lost")

    # --- the plant ---------------------------------------------------------------------------
    def sample(self, now: float) -> dict[str, float] | None:
        """The plant's signals at ``now`` [s, DBC units], integrated up to it; None once diverged."""
        return self.engine.sample(now)

    def share_plant(self) -> None:
        """Let other nodes sample the plant from their threads: lock it."""
        self.engine.share_plant()

    def _store_actuals(self, signals: dict[str, float]) -> None:
        reference = self.full_scale
        spool_pct = signals["SpoolPosition"]
        self._spool_actual = to_int16(spool_pct / 100.0 * reference)
        self.set_value(SPOOL_ACTUAL, 0, self._spool_actual)
        if "PressureA" in signals:
            load_bar = signals["PressureA"] - signals["PressureB"]
            if not self.maker:   # hydrahil's manufacturer objects: a maker's file's 0x2101 is its own
                self.set_value(PORT_A_PRESSURE, 0, to_int16(signals["PressureA"] * 100.0))
                self.set_value(PORT_B_PRESSURE, 0, to_int16(signals["PressureB"] * 100.0))
        else:
            load_bar = signals["LoadPressure"]
        if PRESSURE_ACTUAL in self.store:
            self.set_value(PRESSURE_ACTUAL, 0, to_int16(load_bar * 1e5 / self.plant.params.Ps * reference))
        figures, x = self.figures, signals["PistonPosition"]
        figures["piston_min_m"] = min(figures["piston_min_m"], x)
        figures["piston_max_m"] = max(figures["piston_max_m"], x)
        figures["spool_peak_pct"] = max(figures["spool_peak_pct"], abs(spool_pct))

    def _take_spool_command(self) -> None:
        profile, reference = self.profile, self.full_scale
        hold = self.integer(SPOOL_HOLD) if SPOOL_HOLD in self.store else 0
        demand = profile.spool_setpoint(self.integer(SPOOL_SETPOINT), hold)
        profile.limit_touched = abs(demand) > reference
        self.figures["setpoint_clipped_ticks"] += profile.limit_touched
        demand = min(max(demand, -reference), reference)
        with self.engine.plant_lock:
            self.plant.apply_command({self.command_signal: 100.0 * demand / reference * self.units_per_percent})
        profile.control_deviation = (self.integer(CONTROL_MODE) == CLOSED_LOOP
                                     and profile.state in (ValveState.HOLD, ValveState.ACTIVE)
                                     and abs(demand - self._spool_actual) > DEVIATION_LIMIT)

    # --- faults ------------------------------------------------------------------------------
    def _raise(self, fault: str) -> None:
        """Fault condition ``fault`` present: the first time, EMCY and the fault reaction."""
        if self.profile.fault(fault):
            reaction = self.profile.reactions[fault]
            self.emcy_sent[fault] += 1
            self.emcy(reaction.emcy_code, reaction.error_register)

    # --- the object dictionary -----------------------------------------------------------------
    def _on_write(self, index: int, subindex: int, od: objectdictionary.ODVariable, data: bytes,
                  **_: object) -> None:
        """Write callback (SDO and RPDO): control word, setpoints, modes."""
        if index in (DEVICE_MODE, CONTROL_MODE) and self.profile.state in (ValveState.HOLD, ValveState.ACTIVE):
            raise SdoAbortedError(ABORT_DEVICE_STATE)
        if index in (CONTROL_WORD, SPOOL_SETPOINT):
            self._command_taken = True
            for fault in COMMUNICATION_FAULTS:
                self.profile.clear(fault)
        if index == CONTROL_WORD:
            faulted = self.profile.state.is_fault
            self.profile.command(decoded_integer(od, data))
            if faulted and not self.profile.state.is_fault:
                self.clear_emcy()   # the reset took: error register 0, EMCY 0x0000
            self._publish_status()

    def _publish_status(self) -> None:
        word = self.profile.status_word
        if self.integer(STATUS_WORD) != word:
            self.set_value(STATUS_WORD, 0, word)
            self.mark_changed(STATUS_WORD)

    def summary(self) -> dict:
        """The slave's counts, the valve's state, refusals, EMCY per fault and running figures."""
        return {**super().summary(), "device_state": self.profile.state.name,
                "status_word": self.profile.status_word, "control_words_refused": self.profile.refused,
                "transitions": dict(self.profile.taken), "emcy_by_fault": dict(self.emcy_sent),
                "fault": self.engine.fault_message or None, "state_ticks": dict(self.state_ticks),
                "commands_guarded": getattr(getattr(self.plant, "guard", None), "total", 0), **self.figures}


def valve_od(path: str, node_id: int) -> MakerOd:
    """A maker's EDS/DCF file ``path`` as the emulated valve's object dictionary (:func:`maker_od`):
    control and status word, device and control mode, spool setpoint and actual value, NMT
    error control; hydrahil's manufacturer objects (port pressures, command timeout) are not
    assumed, 0x6311 / 0x6314 / 0x6381 serve where the file has them.

    Raises
    ------
    EdsError
        The file lacks what the emulation needs, every missing object named.
    """
    return maker_od(path, node_id, 408, DEVICE_TYPE_408, "CiA 408 valve", EMULATION_NEEDS)


def build_valve_devices(drive: Drive, plant: ValveCylinderPlant | EHAPlant, node_id: int = DEFAULT_NODE_ID,
                        encoder_node_id: int | None = None, period_s: float = 1e-3, encoder_period_s: float | None = None,
                        record: bool = True, od: canopen.ObjectDictionary | None = None,
                        encoder_od: canopen.ObjectDictionary | None = None) -> dict[str, CanopenSlave]:
    """The CiA 408 valve on ``node_id`` and its CiA 406 position encoder on ``encoder_node_id``
    (default ``node_id + 1``), sharing ``plant``; the valve first. ``od``, ``encoder_od``: a
    maker's object dictionary for the valve (:func:`valve_od`) and for the encoder
    (:func:`~hydrahil.devices.cia406.encoder_od`); None: the shipped one.

    ``period_s`` [s]: the valve's tick; ``encoder_period_s`` [s]: the encoder's cycle
    (default the valve's).
    """
    encoder_node_id = node_id + 1 if encoder_node_id is None else encoder_node_id
    if encoder_node_id == node_id:
        raise ConfigError(f"valve and encoder need their own node IDs (both {node_id})")
    valve = ValveDevice(plant, node_id, period_s, drive, record=record, od=od, maker=od is not None)
    valve.share_plant()
    encoder = EncoderNode(valve.sample, encoder_node_id, encoder_period_s or period_s, od=encoder_od, name="encoder")
    return {"valve": valve, "encoder": encoder}
