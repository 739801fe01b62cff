"""The master's side of a CiA 408 proportional valve and the CiA 406 encoder on its cylinder.

:class:`Valve408Master` is the :class:`~hydrahil.devices.canopen_master.MasterProfile` of
the valve-cylinder drive: it maps the PDOs, sets the modes, walks the device state
machine to ACTIVE through the control word and turns PDO values into the drive's
signals and back.

PDO layout (configured by SDO, every other PDO of the two nodes disabled)
    valve RPDO1 (asynchronous, 255): control word 0x6040, spool setpoint 0x6300
    valve TPDO1 (every SYNC, 1): status word 0x6041, spool actual 0x6301,
    port A / B pressure 0x2101 / 0x2102 (a drive without port pressures, the EHA: load
    pressure 0x6381, 16384 = 100 % of the supply pressure)
    encoder TPDO1 (every SYNC, 1): position value 0x6004, speed 0x6030 sub 1

Device state machine (status word bits 0-3 R M H D; control word bits 0-3 R M H D)
    INIT 1000 -> control word 0001 -> DISABLED 1001 -> 0011 -> HOLD 1011 -> 0111 ->
    ACTIVE 1111. A fault state (R = 0) is left by a rising edge of the control word's
    reset bit R, which the enabling sequence raises every other cycle.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import partial
from typing import ClassVar

import canopen
from canopen.objectdictionary.datatypes import INTEGER8, INTEGER16, INTEGER32, UNSIGNED16, UNSIGNED32
from canopen.pdo import PdoBase, PdoMap, PdoVariable

from hydrahil.controllers.base import ControlLaw
from hydrahil.devices.eds import load_eds
from hydrahil.devices.eds_check import (
    Need,
    check_device,
    check_identity,
    fits,
    object_of,
    pdo_capacity,
    read_eds,
)
from hydrahil.drives import VALVE_CYLINDER, Drive
from hydrahil.errors import ConfigError, EdsError
from hydrahil.plants.eha import EHAParams
from hydrahil.plants.valve_cylinder import ValveCylinderParams

VALVE_NODE_ID = 16
CONTROL_WORD, STATUS_WORD = 0x6040, 0x6041
DEVICE_MODE, CONTROL_MODE = 0x6042, 0x6043
SPOOL_SETPOINT, SPOOL_ACTUAL, SPOOL_REFERENCE = 0x6300, 0x6301, 0x6311
PRESSURE_A, PRESSURE_B, LOAD_PRESSURE = 0x2101, 0x2102, 0x6381
POSITION_VALUE, MEASURING_STEP, SPEED_VALUE = 0x6004, 0x6005, 0x6030
#: 0x6042 device mode: setpoint via bus.
SETPOINT_VIA_BUS = 1
#: 0x6043 control modes.
SPOOL_OPEN_LOOP, SPOOL_CLOSED_LOOP = 1, 2
#: Spool setpoint / actual value at 100 % [increments] (0x6311 default).
FULL_SCALE = 16384
#: Status word bits 0-3 (R M H D) of each state, and the control word that leads on from it.
INIT, DISABLED, HOLD, ACTIVE = 0b1000, 0b1001, 0b1011, 0b1111
READY_BIT = 0b1000
NEXT_CONTROL_WORD = {INIT: 0b0001, DISABLED: 0b0011, HOLD: 0b0111, ACTIVE: 0b0111}
DISABLE_WORD = 0b0000
PRESSURE_BAR_PER_INCREMENT = 0.01
SPEED_M_S_PER_INCREMENT = 1e-4       # 0x6030: 0.1 mm/s
DEFAULT_STEP_NM = 1000
SYNCHRONOUS, ASYNCHRONOUS = 1, 255
_MODE_TYPES = (INTEGER8, INTEGER16)
#: What the master uses of every valve: (the RPDO), (the TPDO), and the objects it writes by SDO.
VALVE_COMMANDS = (Need(CONTROL_WORD, 0, "control word", (UNSIGNED16,), write=True, pdo=True),
                  Need(SPOOL_SETPOINT, 0, "spool position setpoint", (INTEGER16,), write=True, pdo=True))
VALVE_ACTUALS = (Need(STATUS_WORD, 0, "status word", (UNSIGNED16,), pdo=True),
                 Need(SPOOL_ACTUAL, 0, "spool position actual value", (INTEGER16,), pdo=True))
VALVE_SETTINGS = (Need(DEVICE_MODE, 0, "device mode", _MODE_TYPES, write=True),
                  Need(CONTROL_MODE, 0, "control mode", _MODE_TYPES, write=True),
                  Need(0x1017, 0, "producer heartbeat time", (UNSIGNED16,), write=True))
#: Optional objects and what they give.
SPOOL_REFERENCE_NEED = Need(SPOOL_REFERENCE, 0, "spool position reference", (INTEGER16, UNSIGNED16))
PORT_PRESSURES = (Need(PRESSURE_A, 0, "port A pressure", (INTEGER16,), pdo=True),
                  Need(PRESSURE_B, 0, "port B pressure", (INTEGER16,), pdo=True))
LOAD_PRESSURE_NEED = Need(LOAD_PRESSURE, 0, "pressure actual value", (INTEGER16,), pdo=True)
ENCODER_POSITION = (Need(POSITION_VALUE, 0, "position value", (UNSIGNED32, INTEGER32), pdo=True),
                    Need(0x1017, 0, "producer heartbeat time", (UNSIGNED16,), write=True))
ENCODER_SPEED = Need(SPEED_VALUE, 1, "speed value", (INTEGER16,), pdo=True)
MEASURING_STEP_NEED = Need(MEASURING_STEP, 1, "position step setting", (UNSIGNED32,))
#: Where each drive signal comes from, for the text of a refusal.
SIGNAL_SOURCES = {"PistonVelocity": "0x6030 sub 1 (speed value)",
                  "PressureA": "0x2101 / 0x2102 (port pressures)",
                  "PressureB": "0x2101 / 0x2102 (port pressures)",
                  "LoadPressure": "0x6381 (pressure actual value) or 0x2101 / 0x2102 (port pressures)"}


class Valve408Master:
    """:class:`~hydrahil.devices.canopen_master.MasterProfile` of a CiA 408 valve and its CiA 406 encoder.

    Parameters
    ----------
    node_id : int
        Valve node ID (1..127).
    encoder_node_id : int or None
        Encoder node ID (None: ``node_id + 1``).
    control_mode : int
        0x6043: 1 spool position open loop, 2 closed loop.
    drive : Drive
        The drive the valve moves (valve-cylinder or EHA): its one command signal, symmetric
        about zero, is the spool setpoint (its maximum = 100 %).
    params : optional
        The drive's plant parameters; their supply pressure ``Ps`` [Pa] scales 0x6381 for
        a drive without port pressures (default: the drive's nominal ones).
    eds, encoder_eds : str or None
        The valve's and the encoder's own EDS files (None: the shipped ``cia408_valve`` and
        ``cia406_encoder``); checked here, before any frame, for what the master uses.
    law : ControlLaw, optional
        The law the master runs: its ``signals_used`` (None: all of the drive's sensor
        signals) must come from objects the EDS files have.

    Pressures: the port pressures 0x2101 / 0x2102 (INTEGER16, 0.01 bar; manufacturer objects,
    so taken only when both are mappable INTEGER16 named as pressures), else the load
    pressure 0x6381 (16384 = 100 % of the supply pressure), else none; a drive whose
    signals are the load pressure (the EHA) takes 0x6381 first.

    Raises
    ------
    EdsError
        An EDS file does not import, describes another device profile (0x1000) or lacks an
        object the master uses in every run (0x6040, 0x6041, 0x6300, 0x6301, 0x6042, 0x6043,
        0x1017, the first RPDO and TPDO; the encoder's 0x6004).
    ConfigError
        The law reads a signal none of the EDS's objects gives (a pressure, the speed).
    """

    name = "cia408"
    #: The state the master enables the valve to (a phase of :class:`~hydrahil.devices.canopen_master.CanopenMaster`).
    enabled_state = "ACTIVE"
    #: canopen node class of each device: plain ``RemoteNode``s.
    node_classes: ClassVar[dict[str, type[canopen.RemoteNode]]] = {}
    _command: PdoMap
    _status: PdoMap
    _inputs: PdoMap
    _control_word: PdoVariable
    _setpoint: PdoVariable
    _status_word: PdoVariable
    _spool: PdoVariable
    _pressures: list[PdoVariable]
    _position: PdoVariable
    _speed: PdoVariable | None

    def __init__(self, node_id: int = VALVE_NODE_ID, encoder_node_id: int | None = None,
                 control_mode: int = SPOOL_CLOSED_LOOP, drive: Drive = VALVE_CYLINDER,
                 params: ValveCylinderParams | EHAParams | None = None, eds: str | None = None,
                 encoder_eds: str | None = None, law: ControlLaw | None = None) -> None:
        encoder_node_id = node_id + 1 if encoder_node_id is None else encoder_node_id
        commands = [c for c in drive.contract if c.sender == "controller"]
        if len(commands) != 1 or commands[0].maximum is None or commands[0].minimum != -commands[0].maximum:
            raise ConfigError(f"a CiA 408 valve takes one spool command; model {drive.name} has none")
        self.command, self.units_per_percent = commands[0].name, commands[0].maximum / 100.0
        valve_od = read_eds(eds, node_id) if eds else load_eds("cia408_valve", node_id)
        encoder_od = read_eds(encoder_eds, encoder_node_id) if encoder_eds else load_eds("cia406_encoder",
                                                                                           encoder_node_id)
        self.sources = {"valve": eds or "cia408_valve.eds (shipped)",
                        "encoder": encoder_eds or "cia406_encoder.eds (shipped)"}
        check_device(valve_od, self.sources["valve"], 408, "valve", (*VALVE_COMMANDS, *VALVE_ACTUALS,
                                                                     *VALVE_SETTINGS))
        check_device(encoder_od, self.sources["encoder"], 406, "encoder", ENCODER_POSITION)
        self.pressure = pressure_source(valve_od, any(c.name == "PressureA" for c in drive.contract))
        self.speed = fits(encoder_od, [ENCODER_SPEED])
        self.supply_bar = (params or drive.make_params()).Ps * 1e-5
        self._check_signals(drive, law)
        check_pdo_room(valve_od, self.sources["valve"], 0x1600, VALVE_COMMANDS)
        check_pdo_room(valve_od, self.sources["valve"], 0x1A00, self._status_objects())
        check_pdo_room(encoder_od, self.sources["encoder"], 0x1A00, self._encoder_objects())
        self.devices = {"valve": (node_id, valve_od), "encoder": (encoder_node_id, encoder_od)}
        self.control_mode = control_mode
        self.full_scale = FULL_SCALE
        self.metres_per_increment = DEFAULT_STEP_NM * 1e-9
        self.control_word = DISABLE_WORD
        self._fresh: set[str] = set()

    def provided_signals(self) -> set[str]:
        """The drive signals the master reads from the mapped objects."""
        signals = {"PistonPosition", "SpoolPosition"} | ({"PistonVelocity"} if self.speed else set())
        if self.pressure == "ports":
            signals |= {"PressureA", "PressureB", "LoadPressure"}
        elif self.pressure == "load":
            signals.add("LoadPressure")
        return signals

    def _check_signals(self, drive: Drive, law: ControlLaw | None) -> None:
        used = getattr(law, "signals_used", None)
        needed = used if used is not None else tuple(c.name for c in drive.contract if c.sender == "plant")
        missing = [name for name in needed if name not in self.provided_signals()]
        if missing:
            name = getattr(law, "name", "of the drive")
            device = "encoder" if missing[0] == "PistonVelocity" else "valve"
            raise ConfigError(f"law {name} reads {missing[0]}, and {self.sources[device]} has no object "
                              f"{SIGNAL_SOURCES[missing[0]]} the {device} needs to send it: choose a law that "
                              "does without (--law)")

    def _status_objects(self) -> list[Need]:
        pressures = {"ports": list(PORT_PRESSURES), "load": [LOAD_PRESSURE_NEED], None: []}[self.pressure]
        return [*VALVE_ACTUALS, *pressures]

    def _encoder_objects(self) -> list[Need]:
        return [ENCODER_POSITION[0], *([ENCODER_SPEED] if self.speed else [])]

    # -- configuration ------------------------------------------------------------------

    def configure(self, nodes: dict[str, canopen.RemoteNode]) -> None:
        valve, encoder = nodes["valve"], nodes["encoder"]
        for name, node in nodes.items():
            check_identity(node, self.sources[name], 408 if name == "valve" else 406)
        valve.sdo[DEVICE_MODE].raw = SETPOINT_VIA_BUS
        valve.sdo[CONTROL_MODE].raw = self.control_mode
        if fits(valve.object_dictionary, [SPOOL_REFERENCE_NEED]):
            self.full_scale = valve.sdo[SPOOL_REFERENCE].raw
        if fits(encoder.object_dictionary, [MEASURING_STEP_NEED]):
            self.metres_per_increment = encoder.sdo[MEASURING_STEP][1].raw * 1e-9
        self._command = map_only(valve.rpdo, [(n.index, n.subindex) for n in VALVE_COMMANDS], ASYNCHRONOUS)
        self._status = map_only(valve.tpdo, [(n.index, n.subindex) for n in self._status_objects()], SYNCHRONOUS)
        self._inputs = map_only(encoder.tpdo, [(n.index, n.subindex) for n in self._encoder_objects()], SYNCHRONOUS)
        for name, pdo in (("valve", self._status), ("encoder", self._inputs)):
            pdo.add_callback(partial(self._received, name))
        self._control_word, self._setpoint = self._command.map
        self._status_word, self._spool, *self._pressures = self._status.map
        self._position, *speed = self._inputs.map
        self._speed = speed[0] if speed else None

    def _received(self, name: str, pdo: PdoMap) -> None:
        self._fresh.add(name)

    # -- operation ----------------------------------------------------------------------

    def status(self) -> int | None:
        """Bits 0-3 (R M H D) of the last status word received (None: none yet)."""
        return None if not self._status.is_received else int(self._status_word.raw) & 0xF

    def enable_step(self, now: float) -> bool:
        state = self.status()
        if state is None:
            word = DISABLE_WORD
        elif state in NEXT_CONTROL_WORD:
            word = NEXT_CONTROL_WORD[state]
        else:  # a fault state (or not ready): the reset bit rises every other cycle
            word = (state & 0b0111) | (0 if self.control_word & READY_BIT else READY_BIT)
        self._send(word, 0)
        return state == ACTIVE

    def write_commands(self, commands: dict[str, float]) -> None:
        self._send(NEXT_CONTROL_WORD[ACTIVE],
                   commands[self.command] / self.units_per_percent / 100.0 * self.full_scale)

    def disable(self) -> None:
        self._send(DISABLE_WORD, 0)

    def _send(self, control_word: int, setpoint: float) -> None:
        self.control_word = control_word
        self._control_word.raw = control_word
        self._setpoint.raw = max(-32768, min(32767, round(setpoint)))
        self._command.transmit()

    def last_seen(self) -> str:
        """The last status word and which TPDOs arrived, for a phase that timed out."""
        state = self.status()
        status = "no status word" if state is None else f"status word bits R M H D 0b{state:04b}"
        arrived = sorted(self._fresh)
        waiting = sorted({"valve", "encoder"} - self._fresh)
        return (f"{status}; TPDOs since the last complete set: {', '.join(arrived) or 'none'}"
                f"; waiting for {', '.join(waiting) or 'none'}")

    def measurements(self) -> dict[str, float] | None:
        if len(self._fresh) < 2:
            return None
        self._fresh.clear()
        signals = {"PistonPosition": int(self._position.raw) * self.metres_per_increment,
                   "SpoolPosition": int(self._spool.raw) * 100.0 / self.full_scale}
        if self._speed is not None:
            signals["PistonVelocity"] = int(self._speed.raw) * SPEED_M_S_PER_INCREMENT
        if self.pressure == "ports":
            signals["PressureA"], signals["PressureB"] = (int(v.raw) * PRESSURE_BAR_PER_INCREMENT
                                                          for v in self._pressures)
            signals["LoadPressure"] = signals["PressureA"] - signals["PressureB"]
        elif self.pressure == "load":
            signals["LoadPressure"] = int(self._pressures[0].raw) / self.full_scale * self.supply_bar
        return signals


def pressure_source(od: canopen.ObjectDictionary, ports_first: bool) -> str | None:
    """``"ports"`` (0x2101 / 0x2102, named as pressures), ``"load"`` (0x6381) or None: what ``od``
    gives; both: ports if ``ports_first``, else load."""
    ports = fits(od, PORT_PRESSURES) and all("pressure" in od[n.index].name.lower() for n in PORT_PRESSURES)
    load = fits(od, [LOAD_PRESSURE_NEED])
    order = [("ports", ports), ("load", load)]
    for name, present in order if ports_first else order[::-1]:
        if present:
            return name
    return None


def check_pdo_room(od: canopen.ObjectDictionary, source: str, mapping_base: int, needs: Sequence[Need]) -> None:
    """Refuse (:class:`EdsError`) an EDS whose first PDO of ``mapping_base`` (0x1600 RPDOs, 0x1A00
    TPDOs) cannot hold ``needs`` (entries and 64 bits)."""
    kind = "RPDO" if mapping_base == 0x1600 else "TPDO"
    first = next((i for i in range(mapping_base, mapping_base + 0x200) if i in od), None)
    if first is None or first - 0x200 not in od:
        raise EdsError(f"{source} has no {kind} (communication 0x{mapping_base - 0x200:04X}, "
                       f"mapping 0x{mapping_base:04X})")
    variables = [object_of(od, n.index, n.subindex) for n in needs]
    bits = sum(len(var) for var in variables if var is not None)   # every one is there, checked before
    if pdo_capacity(od, first) < len(needs) or bits > 64:
        raise EdsError(f"{source}: {kind} mapping 0x{first:04X} cannot hold "
                       + ", ".join(n.where for n in needs) + f" ({len(needs)} objects, {bits} bits)")


def map_only(pdos: PdoBase, objects: list[tuple[int, int]], trans_type: int) -> PdoMap:
    """Map ``objects`` (index, subindex) into the first PDO of ``pdos`` with ``trans_type``,
    disable the others, and save them to the node by SDO; that PDO."""
    pdos.read()
    maps: Mapping[int, PdoMap] = pdos.map or {}   # a node's RPDOs and TPDOs always have their maps
    first = min(maps)
    for number, pdo in maps.items():
        if number == first:
            pdo.clear()
            for index, subindex in objects:
                pdo.add_variable(index, subindex)
            pdo.trans_type = trans_type
            if trans_type == SYNCHRONOUS and 5 in pdo.com_record.od:
                pdo.event_timer = 0  # sent on SYNC only
            pdo.enabled = True
        else:
            pdo.enabled = False
        pdo.save()
    return maps[first]
