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
"""
from __future__ import annotations

from typing import Any, ClassVar, cast

import canopen
from canopen.profiles.p402 import BaseNode402, OperationMode, State402

from hydrahil.errors import ConfigError
from hydrahil.plants.pump_cylinder import PumpCylinderParams

DRIVE_NODE_ID = 32
CONTROLWORD, STATUSWORD, MODE, MODE_DISPLAY = 0x6040, 0x6041, 0x6060, 0x6061
TARGET_VELOCITY, VELOCITY_ACTUAL, SUPPORTED_MODES = 0x60FF, 0x606C, 0x6502
PRESSURE_A, PRESSURE_B, STROKE, CURRENT_ACTUAL, RATED_CURRENT = 0x2101, 0x2102, 0x2103, 0x6078, 0x6075
QUICK_STOP_OPTION = 0x605A
POSITION_VALUE, MEASURING_STEP, SPEED_VALUE = 0x6004, 0x6005, 0x6030
SYNCHRONOUS, ASYNCHRONOUS = 1, 255
#: Quick stop option code the master sets: quick stop ramp, then SWITCH ON DISABLED.
QUICK_STOP_RAMP_THEN_OFF = 2
TARGET_STATE = "OPERATION ENABLED"
CW_FAULT_RESET = 0x80
RPM_PER_INCREMENT = 0.1              # 0x60FF, 0x606C
BAR_PER_INCREMENT = 0.01             # 0x2101, 0x2102
SPEED_M_S_PER_INCREMENT = 1e-4       # 0x6030: 0.1 mm/s
_I32 = (-2**31, 2**31 - 1)
#: PDOs of each node: node -> kind -> PDO number -> (objects, transmission type).
LAYOUT = {
    "drive": {"rpdo": {1: ([(CONTROLWORD, 0), (TARGET_VELOCITY, 0), (MODE, 0)], ASYNCHRONOUS)},
              "tpdo": {1: ([(STATUSWORD, 0), (VELOCITY_ACTUAL, 0), (MODE_DISPLAY, 0)], SYNCHRONOUS),
                       2: ([(PRESSURE_A, 0), (PRESSURE_B, 0), (CURRENT_ACTUAL, 0)], SYNCHRONOUS)}},
    "encoder": {"tpdo": {1: ([(POSITION_VALUE, 0), (SPEED_VALUE, 1)], SYNCHRONOUS)}},
}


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


class Drive402Master:
    """:class:`~hydrahil.devices.canopen_master.MasterProfile` of a CiA 402 drive in profile
    velocity mode and the CiA 406 encoder on its cylinder.

    Parameters
    ----------
    node_id : int
        Drive node ID (1..127).
    encoder_node_id : int or None
        Encoder node ID (None: ``node_id + 1``).
    params : PumpCylinderParams, optional
        Its stroke ``L`` [m] places the encoder's zero (retracted end) at ``-L/2`` for a
        drive without the cylinder stroke object 0x2103 [um].
    """

    name = "cia402"
    #: canopen node class of each device (the master builds them).
    node_classes: ClassVar[dict[str, type[canopen.RemoteNode]]] = {"drive": BaseNode402}

    def __init__(self, node_id: int = DRIVE_NODE_ID, encoder_node_id: int | None = None,
                 params: PumpCylinderParams | None = None):
        encoder_node_id = node_id + 1 if encoder_node_id is None else encoder_node_id
        self.devices = {"drive": (node_id, "cia402_drive"), "encoder": (encoder_node_id, "cia406_encoder")}
        self.half_stroke = (params or PumpCylinderParams()).L / 2.0
        self.metres_per_increment = 1e-6
        self.amperes_per_increment = 1e-2
        self.control_word = State402.CW_DISABLE_VOLTAGE
        self.drive: BaseNode402  # by configure
        self._fresh: set[int] = set()
        self._expected: set[int] = set()

    # -- configuration ------------------------------------------------------------------
    def configure(self, nodes: dict[str, canopen.RemoteNode]) -> None:
        """Profile velocity mode, quick stop option code, PDO layout (:data:`LAYOUT`), then
        canopen's 402 setup on the mapped PDOs; the nodes are pre-operational."""
        drive, encoder = nodes["drive"], nodes["encoder"]
        if not isinstance(drive, BaseNode402):
            raise ConfigError(f"CANopen node {drive.id}: the CiA 402 master drives a canopen BaseNode402 "
                              f"(node_classes), not a {type(drive).__name__}")
        if not drive.is_op_mode_supported("PROFILED VELOCITY"):
            raise ConfigError(f"CANopen node {drive.id} does not support profile velocity mode (0x6502)")
        drive.sdo[MODE].raw = OperationMode.PROFILED_VELOCITY
        drive.sdo[QUICK_STOP_OPTION].raw = QUICK_STOP_RAMP_THEN_OFF
        self.amperes_per_increment = drive.sdo[RATED_CURRENT].raw * 1e-6  # per mille of the rated mA
        if STROKE in drive.object_dictionary:
            self.half_stroke = drive.sdo[STROKE].raw * 1e-6 / 2.0
        if MEASURING_STEP in encoder.object_dictionary:
            self.metres_per_increment = encoder.sdo[MEASURING_STEP][1].raw * 1e-9
        for name, node in nodes.items():
            for kind, layout in LAYOUT[name].items():
                map_pdos(getattr(node, kind), layout)
        drive.setup_402_state_machine(read_pdos=False)
        self.drive = drive
        self._pointers = cast(dict[int, Any], drive.rpdo_pointers)  # PDO variables by index
        self._command = self._pointers[CONTROLWORD].pdo_parent
        self._inputs = encoder.tpdo[1]
        self._position, self._speed = self._inputs.map
        received = [drive.tpdo[1], drive.tpdo[2], self._inputs]
        self._expected = {id(pdo) for pdo in received}
        for pdo in received:
            key = id(pdo)
            pdo.add_callback(lambda _pdo, key=key: self._fresh.add(key))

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
        pointers[TARGET_VELOCITY].raw = min(max(round(rpm / RPM_PER_INCREMENT), _I32[0]), _I32[1])
        pointers[MODE].raw = OperationMode.PROFILED_VELOCITY
        self._command.transmit()

    def measurements(self) -> dict[str, float] | None:
        """The drive's signals [DBC units] once both drive TPDOs and the encoder's came fresh."""
        if self._fresh != self._expected:
            return None
        self._fresh.clear()
        values = self.drive.tpdo_values
        return {"PistonPosition": self._position.raw * self.metres_per_increment - self.half_stroke,
                "PistonVelocity": self._speed.raw * SPEED_M_S_PER_INCREMENT,
                "PressureA": values[PRESSURE_A] * BAR_PER_INCREMENT,
                "PressureB": values[PRESSURE_B] * BAR_PER_INCREMENT,
                "MotorSpeed": values[VELOCITY_ACTUAL] * RPM_PER_INCREMENT,
                "MotorCurrent": values[CURRENT_ACTUAL] * self.amperes_per_increment}
