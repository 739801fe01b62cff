"""The master's side of the pump-controlled cylinder's CiA 402 servo drive and its CiA 406 encoder.

:class:`Drive402Master` is the :class:`~hydrahil.devices.canopen_master.MasterProfile` of
the pump-cylinder drive, built on ``canopen.profiles.p402``: the drive is a
``BaseNode402``, whose PDO setup gives the TPDO value cache and the RPDO pointers, whose
``state`` decodes the status word, and whose ``State402`` tables give the next control
word - one per cycle, never blocking, toward OPERATION ENABLED. The law's motor speed
goes out as the target velocity; its fail-safe is QUICK STOP (the drive ramps down with
its quick stop deceleration 0x6085, then switches off, quick stop option code 2).

PDO layout (configured by SDO, every other PDO of the two nodes disabled)
    drive RPDO1 (asynchronous, 255): control word 0x6040, target velocity 0x60FF,
    modes of operation 0x6060
    drive TPDO1 (every SYNC): status word 0x6041, velocity actual 0x606C, mode display 0x6061
    drive TPDO2 (every SYNC): port A / B pressure 0x2101 / 0x2102, current actual 0x6078
    encoder TPDO1 (every SYNC): position value 0x6004, speed 0x6030 sub 1

The encoder counts from the retracted end of the stroke (see
:func:`hydrahil.devices.cia402.build_drive_devices`), the drive tells the stroke (0x2103);
``PistonPosition`` is from mid-stroke.

A maker's drive (``eds``, its own EDS or DCF file) is driven by the CiA 402 objects
alone: no manufacturer object is assumed (the stroke comes from the plant parameters,
``--param L``); 0x6060 and 0x6061 go into the PDOs where the file lets them, the
current 0x6078 where the drive has it and its rated current 0x6075, the port pressures
not at all. The mode is profile velocity, else cyclic synchronous velocity, as 0x6502
lists; velocities are counted in the drive's units (:mod:`~hydrahil.devices.cia402_units`).
A law that reads a signal none of the nodes gives is refused before any frame.
"""
from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import Any, ClassVar, cast

import canopen
from canopen.objectdictionary import datatypes
from canopen.profiles.p402 import BaseNode402, State402

from hydrahil.controllers.base import ControlLaw
from hydrahil.devices.cia402_profile import (
    CYCLIC_SYNC_VELOCITY_MODE,
    PROFILE_VELOCITY_MODE,
    supported_velocity_modes,
)
from hydrahil.devices.cia402_units import OWN_UNITS, drive_units
from hydrahil.devices.eds import load_eds
from hydrahil.devices.eds_check import (
    Need,
    check_device,
    check_identity,
    fits,
    object_of,
    pdo_capacity,
    quiet_canopen,
    read_eds,
)
from hydrahil.devices.signal_sources import SignalSource
from hydrahil.errors import ConfigError, EdsError
from hydrahil.plants.pump_cylinder import PumpCylinderParams

DRIVE_NODE_ID = 32
CONTROLWORD, STATUSWORD, MODE, MODE_DISPLAY = 0x6040, 0x6041, 0x6060, 0x6061
TARGET_VELOCITY, VELOCITY_ACTUAL, SUPPORTED_MODES = 0x60FF, 0x606C, 0x6502
PRESSURE_A, PRESSURE_B, STROKE, CURRENT_ACTUAL, RATED_CURRENT = 0x2101, 0x2102, 0x2103, 0x6078, 0x6075
QUICK_STOP_OPTION, MAX_PROFILE_VELOCITY = 0x605A, 0x607F
ACCELERATION, DECELERATION, QUICK_STOP_DECELERATION = 0x6083, 0x6084, 0x6085
#: What the master sets on a maker's drive where it has the object: max profile velocity [rpm],
#: ramps [rpm/s] fast enough that the law's speed command is the motor's.
DRIVE_SETTINGS_RPM = {MAX_PROFILE_VELOCITY: 1500.0, ACCELERATION: 1e6, DECELERATION: 1e6,
                      QUICK_STOP_DECELERATION: 1e5}
MODE_NAMES = {PROFILE_VELOCITY_MODE: "PROFILED VELOCITY", CYCLIC_SYNC_VELOCITY_MODE: "CYCLIC SYNCHRONOUS VELOCITY"}
POSITION_VALUE, MEASURING_STEP, SPEED_VALUE = 0x6004, 0x6005, 0x6030
SYNCHRONOUS, ASYNCHRONOUS = 1, 255
#: Quick stop option code the master sets: quick stop ramp, then SWITCH ON DISABLED.
QUICK_STOP_RAMP_THEN_OFF = 2
TARGET_STATE = "OPERATION ENABLED"
CW_FAULT_RESET = 0x80
BAR_PER_INCREMENT = 0.01             # 0x2101, 0x2102
SPEED_M_S_PER_INCREMENT = 1e-4       # 0x6030: 0.1 mm/s
_I32 = (-2**31, 2**31 - 1)
_U16, _I8, _I16, _I32T = (datatypes.UNSIGNED16,), (datatypes.INTEGER8,), (datatypes.INTEGER16,), (datatypes.INTEGER32,)
#: What the master uses of every CiA 402 drive.
DRIVE_NEEDS = (Need(CONTROLWORD, 0, "control word", _U16, write=True, pdo=True),
               Need(STATUSWORD, 0, "status word", _U16, pdo=True),
               Need(MODE, 0, "modes of operation", _I8, write=True),
               Need(TARGET_VELOCITY, 0, "target velocity", _I32T, write=True, pdo=True),
               Need(VELOCITY_ACTUAL, 0, "velocity actual value", _I32T, pdo=True))
MODE_IN_PDO = Need(MODE, 0, "modes of operation", _I8, write=True, pdo=True)
MODE_DISPLAY_IN_PDO = Need(MODE_DISPLAY, 0, "modes of operation display", _I8, pdo=True)
CURRENT = (Need(CURRENT_ACTUAL, 0, "current actual value", _I16, pdo=True),
           Need(RATED_CURRENT, 0, "motor rated current", (datatypes.UNSIGNED32,)))
ENCODER_NEEDS = (Need(POSITION_VALUE, 0, "position value", (datatypes.UNSIGNED32, datatypes.INTEGER32), pdo=True),)
ENCODER_SPEED = Need(SPEED_VALUE, 1, "speed value", _I16, pdo=True)
def next_control_word(state: str, previous: int) -> int:
    """The control word that takes a 402 drive in ``state`` one step toward OPERATION ENABLED,
    by canopen's ``State402`` tables; ``previous`` is the last word sent.

    FAULT is left by a rising edge of the fault reset bit: it rises every other call.
    """
    if state == TARGET_STATE:
        return State402.CW_OPERATION_ENABLED
    if state == "FAULT":
        return 0x00 if previous & CW_FAULT_RESET else State402.CW_SWITCH_ON_DISABLED
    if (state, TARGET_STATE) in State402.TRANSITIONTABLE:
        return State402.TRANSITIONTABLE[state, TARGET_STATE]
    return State402.TRANSITIONTABLE.get((state, State402.next_state_indirect(state)), State402.CW_DISABLE_VOLTAGE)


def map_pdos(pdos: Any, layout: dict[int, tuple[list[tuple[int, int]], int]]) -> None:
    """Map each PDO of ``layout`` (number -> objects, transmission type), disable the others,
    and save them to the node by SDO."""
    pdos.read()
    for number, pdo in pdos.map.items():
        pdo.clear()
        pdo.enabled = number in layout
        if pdo.enabled:
            objects, pdo.trans_type = layout[number]
            for index, subindex in objects:
                pdo.add_variable(index, subindex)
            if pdo.trans_type <= 240 and 5 in pdo.com_record.od:
                pdo.event_timer = 0  # sent on SYNC only
        pdo.save()


def pack_pdos(od: canopen.ObjectDictionary, communication: int, objects: list[tuple[int, int]],
              trans_type: int, source: str) -> dict[int, tuple[list[tuple[int, int]], int]]:
    """``objects`` over the PDOs ``od`` has from ``communication`` (0x1400 RPDOs, 0x1800 TPDOs) on,
    in order: each PDO takes as many as its mapping entries and 64 bits hold.

    Returns the layout (PDO number -> objects, ``trans_type``).

    Raises
    ------
    EdsError
        The device's PDOs cannot hold them all.
    """
    numbers = [n for n in range(1, 513) if communication + n - 1 in od and communication + 0x200 + n - 1 in od]
    layout: dict[int, tuple[list[tuple[int, int]], int]] = {}
    waiting = list(objects)
    for number in numbers:
        if not waiting:
            break
        room, bits = pdo_capacity(od, communication + 0x200 + number - 1), 0
        taken: list[tuple[int, int]] = []
        while waiting and len(taken) < room:
            var = object_of(od, *waiting[0])
            size = len(var) if var is not None else 64
            if bits + size > 64:
                break
            taken.append(waiting.pop(0))
            bits += size
        if taken:
            layout[number] = (taken, trans_type)
    if waiting:
        kind = "RPDO" if communication == 0x1400 else "TPDO"
        raise EdsError(f"{source}: its {len(numbers)} {kind}s cannot hold "
                       + ", ".join(f"0x{i:04X}" + (f" sub {k}" if k else "") for i, k in objects))
    return layout


def drive_layout(od: canopen.ObjectDictionary, source: str, commands: list[tuple[int, int]],
                 actuals: list[tuple[int, int]]) -> dict:
    """The drive's PDO layout: ``commands`` in its RPDOs (asynchronous), ``actuals`` in its
    TPDOs (every SYNC), packed by :func:`pack_pdos`."""
    return {"rpdo": pack_pdos(od, 0x1400, commands, ASYNCHRONOUS, source),
            "tpdo": pack_pdos(od, 0x1800, actuals, SYNCHRONOUS, source)}


def encoder_layout(speed: bool) -> dict:
    """The encoder's PDO layout: position value, and the speed where it has one."""
    return {"tpdo": {1: ([(POSITION_VALUE, 0)] + [(SPEED_VALUE, 1)] * speed, SYNCHRONOUS)}}


#: The drive's objects in its PDOs, in order: commands, then actual values (the shipped drive's).
COMMANDS = [(CONTROLWORD, 0), (TARGET_VELOCITY, 0), (MODE, 0)]
ACTUALS = [(STATUSWORD, 0), (VELOCITY_ACTUAL, 0), (MODE_DISPLAY, 0), (PRESSURE_A, 0), (PRESSURE_B, 0),
           (CURRENT_ACTUAL, 0)]
#: PDOs of each node of the shipped devices: node -> kind -> PDO number -> (objects, transmission type).
LAYOUT = {"drive": drive_layout(load_eds("cia402_drive"), "cia402_drive.eds", COMMANDS, ACTUALS),
          "encoder": encoder_layout(True)}


class Drive402Master:
    """:class:`~hydrahil.devices.canopen_master.MasterProfile` of a CiA 402 drive in a velocity
    mode and the CiA 406 encoder on its cylinder.

    Parameters
    ----------
    node_id : int
        Drive node ID (1..127).
    encoder_node_id : int or None
        Encoder node ID (None: ``node_id + 1``).
    params : PumpCylinderParams, optional
        Its stroke ``L`` [m] places the encoder's zero (retracted end) at ``-L/2`` for a
        drive without the cylinder stroke object 0x2103 [um].
    eds, encoder_eds : str or None
        The drive's and the encoder's own EDS/DCF files (None: the shipped ``cia402_drive``
        with hydrahil's manufacturer objects, and ``cia406_encoder``).
    law : ControlLaw, optional
        The law the master runs: the signals it reads (``signals_used``, None: every sensor
        signal of the pump-cylinder) must come from the nodes.
    sources : sequence of SignalSource
        Other nodes giving signals by TPDO (pressure transducers,
        :mod:`~hydrahil.devices.signal_sources`); theirs take the place of the drive's.

    Raises
    ------
    EdsError
        An EDS file does not import, describes another profile, or lacks an object the
        master uses (every one named).
    ConfigError
        The law reads a signal no node gives.
    """

    name = "cia402"
    #: The state the master enables the drive to (a phase of :class:`~hydrahil.devices.canopen_master.CanopenMaster`).
    enabled_state = TARGET_STATE
    #: canopen node class of each device (the master builds them).
    node_classes: ClassVar[dict[str, type[canopen.RemoteNode]]] = {"drive": BaseNode402}

    def __init__(self, node_id: int = DRIVE_NODE_ID, encoder_node_id: int | None = None,
                 params: PumpCylinderParams | None = None, eds: str | None = None,
                 encoder_eds: str | None = None, law: ControlLaw | None = None,
                 sources: Sequence[SignalSource] = ()):
        encoder_node_id = node_id + 1 if encoder_node_id is None else encoder_node_id
        self.own_objects = eds is None
        drive_od = read_eds(eds, node_id) if eds else load_eds("cia402_drive", node_id)
        encoder_od = read_eds(encoder_eds, encoder_node_id) if encoder_eds else load_eds("cia406_encoder",
                                                                                           encoder_node_id)
        self.sources = {"drive": eds or "cia402_drive.eds (shipped)",
                        "encoder": encoder_eds or "cia406_encoder.eds (shipped)"}
        check_device(drive_od, self.sources["drive"], 402, "drive", DRIVE_NEEDS)
        check_device(encoder_od, self.sources["encoder"], 406, "encoder", ENCODER_NEEDS)
        self.speed = fits(encoder_od, [ENCODER_SPEED])
        self.current = fits(drive_od, CURRENT)
        given = {MODE: fits(drive_od, [MODE_IN_PDO]), MODE_DISPLAY: fits(drive_od, [MODE_DISPLAY_IN_PDO]),
                 PRESSURE_A: self.own_objects, PRESSURE_B: self.own_objects, CURRENT_ACTUAL: self.current}
        commands, actuals = ([(i, k) for i, k in objects if given.get(i, True)] for objects in (COMMANDS, ACTUALS))
        self.layout = {"drive": drive_layout(drive_od, self.sources["drive"], commands, actuals),
                       "encoder": encoder_layout(self.speed)}
        self.sources_by_name = {source.name: source for source in sources}
        self.devices = {"drive": (node_id, drive_od), "encoder": (encoder_node_id, encoder_od),
                        **{source.name: (source.node_id, source.od) for source in sources}}
        for source in sources:
            self.sources[source.name] = f"node {source.node_id} ({source.name})"
        self._check_signals(law)
        self.half_stroke = (params or PumpCylinderParams()).L / 2.0
        self.metres_per_increment = 1e-6
        self.amperes_per_increment = 1e-2
        self.units = OWN_UNITS
        self.mode = PROFILE_VELOCITY_MODE
        self.control_word = State402.CW_DISABLE_VOLTAGE
        self.drive: BaseNode402  # by configure
        self._fresh: set[int] = set()
        self._expected: set[int] = set()
        self._received: dict[int, str] = {}

    def provided_signals(self) -> set[str]:
        """The pump-cylinder signals the master reads from the mapped objects."""
        optional = {"PistonVelocity": self.speed, "MotorCurrent": self.current,
                    "PressureA": self.own_objects, "PressureB": self.own_objects}
        from_sources = {signal for source in self.sources_by_name.values() for signal in source.signals}
        return {"PistonPosition", "MotorSpeed"} | {name for name, given in optional.items() if given} | from_sources

    def _check_signals(self, law: ControlLaw | None) -> None:
        used = getattr(law, "signals_used", None)
        needed = used if used is not None else ("PistonPosition", "PistonVelocity", "PressureA", "PressureB",
                                                "MotorSpeed", "MotorCurrent")
        missing = [name for name in needed if name not in self.provided_signals()]
        if missing:
            name = getattr(law, "name", "of the pump-cylinder")
            raise ConfigError(f"law {name} reads {', '.join(missing)}, and no node gives "
                              f"{'it' if len(missing) == 1 else 'them'} ({self.sources['drive']}, "
                              f"{self.sources['encoder']}): choose a law that does without (--law)")

    # -- configuration ------------------------------------------------------------------
    def configure(self, nodes: dict[str, canopen.RemoteNode]) -> None:
        """Identity, velocity mode, quick stop option, ramps, PDO layout, then canopen's 402
        setup on the mapped PDOs; the nodes are pre-operational."""
        drive, encoder = nodes["drive"], nodes["encoder"]
        if not isinstance(drive, BaseNode402):
            raise ConfigError(f"CANopen node {drive.id}: the CiA 402 master drives a canopen BaseNode402 "
                              f"(node_classes), not a {type(drive).__name__}")
        check_identity(drive, self.sources["drive"], 402)
        check_identity(encoder, self.sources["encoder"], 406)
        od = drive.object_dictionary
        self.mode = self._velocity_mode(drive)
        drive.sdo[MODE].raw = self.mode
        if QUICK_STOP_OPTION in od:
            drive.sdo[QUICK_STOP_OPTION].raw = QUICK_STOP_RAMP_THEN_OFF
        if not self.own_objects:
            self.units = drive_units(partial(sdo_integer, drive))
            self._set_ramps(drive)
        if self.current:
            self.amperes_per_increment = drive.sdo[RATED_CURRENT].raw * 1e-6  # per mille of the rated mA
        if self.own_objects and STROKE in od:
            self.half_stroke = drive.sdo[STROKE].raw * 1e-6 / 2.0
        if MEASURING_STEP in encoder.object_dictionary:
            self.metres_per_increment = encoder.sdo[MEASURING_STEP][1].raw * 1e-9
        for name, source in self.sources_by_name.items():
            check_identity(nodes[name], self.sources[name], source.profile)
            source.configure(nodes[name])
            map_pdos(nodes[name].tpdo, source.tpdos)
        for name, node in nodes.items():
            for kind, layout in self.layout.get(name, {}).items():
                map_pdos(getattr(node, kind), layout)
        with quiet_canopen():   # canopen logs a mode object outside the PDOs; the SDO serves it
            drive.setup_402_state_machine(read_pdos=False)
        self.drive = drive
        self._pointers = cast(dict[int, Any], drive.rpdo_pointers)  # PDO variables by index
        self._commands = [drive.rpdo[number] for number in self.layout["drive"]["rpdo"]]
        self._inputs = encoder.tpdo[1]
        self._position, *speed = self._inputs.map
        self._speed = speed[0] if speed else None
        received = {f"drive TPDO{number}": drive.tpdo[number] for number in self.layout["drive"]["tpdo"]}
        received["encoder TPDO1"] = self._inputs
        for name, source in self.sources_by_name.items():
            received |= {f"{name} TPDO{number}": nodes[name].tpdo[number] for number in source.tpdos}
        self._nodes = nodes
        self._expected = {id(pdo) for pdo in received.values()}
        self._received = {id(pdo): name for name, pdo in received.items()}
        for pdo in received.values():
            key = id(pdo)
            pdo.add_callback(lambda _pdo, key=key: self._fresh.add(key))

    def _velocity_mode(self, drive: BaseNode402) -> int:
        """Profile velocity, else cyclic synchronous velocity, as the drive's 0x6502 lists."""
        supported = int(drive.sdo[SUPPORTED_MODES].raw) if SUPPORTED_MODES in drive.object_dictionary else None
        modes = supported_velocity_modes(supported)
        if not modes:
            raise ConfigError(f"CANopen node {drive.id} supports no velocity mode: 0x6502 = 0x{supported:08X} "
                              f"lists neither profile velocity (bit 2) nor cyclic synchronous velocity (bit 8)")
        return modes[0]

    def _set_ramps(self, drive: BaseNode402) -> None:
        """Max profile velocity and ramps (:data:`DRIVE_SETTINGS_RPM`) where the drive has them
        writable, within their limits."""
        od = drive.object_dictionary
        for index, rpm in DRIVE_SETTINGS_RPM.items():
            var = object_of(od, index)
            if var is None or var.access_type not in ("rw", "wo", "rww", "rwr"):
                continue
            step = self.units.rpm if index == MAX_PROFILE_VELOCITY else self.units.rpm_per_s
            value = round(rpm / step)
            if var.max is not None:
                value = min(value, var.max)
            drive.sdo[index].raw = max(value, 1)

    # -- operation ----------------------------------------------------------------------
    def state(self) -> str:
        """The drive's 402 state from the last status word received (NOT READY TO SWITCH ON before any)."""
        return self.drive.state

    def enable_step(self, now: float) -> bool:
        """One control word toward OPERATION ENABLED (zero target velocity); True once there."""
        state = self.state()
        self._send(next_control_word(state, self.control_word), 0.0)
        return state == TARGET_STATE

    def write_commands(self, commands: dict[str, float]) -> None:
        """``MotorSpeedCommand`` [rpm] as the target velocity, operation enabled."""
        self._send(State402.CW_OPERATION_ENABLED, commands["MotorSpeedCommand"])

    def disable(self) -> None:
        """Fail-safe: quick stop, zero target velocity."""
        self._send(State402.CW_QUICK_STOP, 0.0)

    def _send(self, control_word: int, rpm: float) -> None:
        self.control_word = control_word
        pointers = self._pointers
        pointers[CONTROLWORD].raw = control_word
        pointers[TARGET_VELOCITY].raw = min(max(round(rpm / self.units.rpm), _I32[0]), _I32[1])
        if MODE in pointers:
            pointers[MODE].raw = self.mode
        for pdo in self._commands:
            pdo.transmit()

    def last_seen(self) -> str:
        """What arrived of the TPDO set and the drive's state, for a phase that timed out."""
        arrived = [name for key, name in self._received.items() if key in self._fresh]
        waiting = [name for key, name in self._received.items() if key not in self._fresh]
        heard = self._received and cast(Any, self.drive.tpdo_pointers[STATUSWORD]).pdo_parent.is_received
        word = self.drive.tpdo_values[STATUSWORD] if heard else None
        status = f"status word 0x{word:04X} ({self.state()})" if word is not None else "no status word"
        return (f"{status}; TPDOs since the last complete set: {', '.join(arrived) or 'none'}"
                f"; waiting for {', '.join(waiting) or 'none'}")

    def measurements(self) -> dict[str, float] | None:
        """The drive's signals [DBC units] once every drive TPDO and the encoder's came fresh."""
        if self._fresh != self._expected:
            return None
        self._fresh.clear()
        values = self.drive.tpdo_values
        signals = {"PistonPosition": self._position.raw * self.metres_per_increment - self.half_stroke,
                   "MotorSpeed": values[VELOCITY_ACTUAL] * self.units.rpm}
        if self._speed is not None:
            signals["PistonVelocity"] = self._speed.raw * SPEED_M_S_PER_INCREMENT
        if self.own_objects:
            signals["PressureA"] = values[PRESSURE_A] * BAR_PER_INCREMENT
            signals["PressureB"] = values[PRESSURE_B] * BAR_PER_INCREMENT
        if self.current:
            signals["MotorCurrent"] = values[CURRENT_ACTUAL] * self.amperes_per_increment
        for name, source in self.sources_by_name.items():
            signals |= source.decode(self._nodes[name])
        return signals


def sdo_integer(node: canopen.RemoteNode, index: int, subindex: int) -> int | None:
    """``index``:``subindex`` of ``node`` read by SDO; None where its EDS has no such object."""
    if object_of(node.object_dictionary, index, subindex) is None:
        return None
    value = node.sdo[index][subindex].raw if subindex else node.sdo[index].raw
    return value if isinstance(value, int) else None
