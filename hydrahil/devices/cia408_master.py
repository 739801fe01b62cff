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

from functools import partial

import canopen
from canopen.pdo import PdoMap, PdoVariable

from hydrahil.drives import VALVE_CYLINDER, Drive
from hydrahil.errors import ConfigError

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
    """

    name = "cia408"
    _command: PdoMap
    _status: PdoMap
    _inputs: PdoMap
    _control_word: PdoVariable
    _setpoint: PdoVariable
    _status_word: PdoVariable
    _spool: PdoVariable
    _pressures: list[PdoVariable]
    _position: PdoVariable
    _speed: PdoVariable

    def __init__(self, node_id: int = VALVE_NODE_ID, encoder_node_id: int | None = None,
                 control_mode: int = SPOOL_CLOSED_LOOP, drive: Drive = VALVE_CYLINDER, params=None):
        encoder_node_id = node_id + 1 if encoder_node_id is None else encoder_node_id
        commands = [c for c in drive.contract if c.sender == "controller"]
        if len(commands) != 1 or commands[0].maximum is None or commands[0].minimum != -commands[0].maximum:
            raise ConfigError(f"a CiA 408 valve takes one spool command; model {drive.name} has none")
        self.command, self.units_per_percent = commands[0].name, commands[0].maximum / 100.0
        self.port_pressures = any(c.name == "PressureA" for c in drive.contract)
        self.supply_bar = None if self.port_pressures else (params or drive.make_params()).Ps * 1e-5
        self.devices = {"valve": (node_id, "cia408_valve"), "encoder": (encoder_node_id, "cia406_encoder")}
        self.control_mode = control_mode
        self.full_scale = FULL_SCALE
        self.metres_per_increment = DEFAULT_STEP_NM * 1e-9
        self.control_word = DISABLE_WORD
        self._fresh: set[str] = set()

    # -- configuration ------------------------------------------------------------------

    def configure(self, nodes: dict[str, canopen.RemoteNode]) -> None:
        valve, encoder = nodes["valve"], nodes["encoder"]
        valve.sdo[DEVICE_MODE].raw = SETPOINT_VIA_BUS
        valve.sdo[CONTROL_MODE].raw = self.control_mode
        if SPOOL_REFERENCE in valve.object_dictionary:
            self.full_scale = valve.sdo[SPOOL_REFERENCE].raw
        if MEASURING_STEP in encoder.object_dictionary:
            self.metres_per_increment = encoder.sdo[MEASURING_STEP][1].raw * 1e-9
        self._command = map_only(valve.rpdo, [(CONTROL_WORD, 0), (SPOOL_SETPOINT, 0)], ASYNCHRONOUS)
        pressures = [(PRESSURE_A, 0), (PRESSURE_B, 0)] if self.port_pressures else [(LOAD_PRESSURE, 0)]
        self._status = map_only(valve.tpdo, [(STATUS_WORD, 0), (SPOOL_ACTUAL, 0), *pressures], SYNCHRONOUS)
        self._inputs = map_only(encoder.tpdo, [(POSITION_VALUE, 0), (SPEED_VALUE, 1)], SYNCHRONOUS)
        for name, pdo in (("valve", self._status), ("encoder", self._inputs)):
            pdo.add_callback(partial(self._received, name))
        self._control_word, self._setpoint = self._command.map
        self._status_word, self._spool, *self._pressures = self._status.map
        self._position, self._speed = self._inputs.map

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

    def measurements(self) -> dict[str, float] | None:
        if len(self._fresh) < 2:
            return None
        self._fresh.clear()
        signals = {"PistonPosition": int(self._position.raw) * self.metres_per_increment,
                   "PistonVelocity": int(self._speed.raw) * SPEED_M_S_PER_INCREMENT,
                   "SpoolPosition": int(self._spool.raw) * 100.0 / self.full_scale}
        if self.supply_bar is None:
            signals["PressureA"], signals["PressureB"] = (int(v.raw) * PRESSURE_BAR_PER_INCREMENT
                                                          for v in self._pressures)
        else:
            signals["LoadPressure"] = int(self._pressures[0].raw) / self.full_scale * self.supply_bar
        return signals


def map_only(pdos, objects: list[tuple[int, int]], trans_type: int) -> PdoMap:
    """Map ``objects`` (index, subindex) into PDO 1 of ``pdos`` with ``trans_type``, disable the
    others, and save them to the node by SDO; PDO 1."""
    pdos.read()
    for number, pdo in pdos.map.items():
        if number == 1:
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
    return pdos.map[1]
