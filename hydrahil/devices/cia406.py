"""A CiA 406 linear absolute encoder: the cylinder's position sensor as a CANopen node of its own.

Position value 0x6004 (UNSIGNED32) in increments of the measuring step 0x6005 sub 1
[nm]; speed value 0x6030 sub 1 (INTEGER16) in 0.1 mm/s; preset value 0x6003 shifts the
position so that it reads the preset at the moment it is written. TPDO1 carries both,
sent by its event timer (by default the encoder's cycle); a master may map it to SYNC.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import canopen
from canopen.objectdictionary.datatypes import INTEGER16, INTEGER32, UNSIGNED32

from hydrahil.devices.canopen_slave import CanopenSlave
from hydrahil.devices.eds import load_eds
from hydrahil.devices.eds_check import Need
from hydrahil.devices.maker_eds import ERROR_CONTROL, MakerOd, OneOf, maker_od
from hydrahil.devices.slave.pdo import TPDO_COMM

EDS_NAME = "cia406_encoder"
POSITION, PRESET, MEASURING_STEP, SPEED = 0x6004, 0x6003, 0x6005, 0x6030
#: 0x1000 of a CiA 406 linear encoder (the shipped file's), for a maker's file with 0 or none.
DEVICE_TYPE_406 = 0x00080196
#: What the emulated encoder needs of a maker's EDS.
EMULATION_NEEDS: tuple[Need | OneOf, ...] = (
    Need(POSITION, 0, "position value", (UNSIGNED32, INTEGER32), pdo=True),
    Need(MEASURING_STEP, 1, "position measuring step", (UNSIGNED32,)),
    Need(SPEED, 1, "speed value", (INTEGER16,), pdo=True),
    ERROR_CONTROL,
)
#: Speed value resolution [m/s per increment]: 0.1 mm/s.
SPEED_STEP_M_S = 1e-4
_U32, _I16 = (0, 2**32 - 1), (-2**15, 2**15 - 1)


def _clamp(value: float, limits: tuple[int, int]) -> int:
    return min(max(round(value), limits[0]), limits[1])


def encoder_od(path: str, node_id: int) -> MakerOd:
    """A maker's EDS/DCF file ``path`` as the emulated encoder's object dictionary (:func:`maker_od`).

    Raises
    ------
    EdsError
        The file lacks what the emulation needs (:data:`EMULATION_NEEDS`), every missing
        object named.
    """
    return maker_od(path, node_id, 406, DEVICE_TYPE_406, "CiA 406 encoder", EMULATION_NEEDS, pdo_kinds=("TPDO",))


class EncoderNode(CanopenSlave):
    """CiA 406 encoder on node ``node_id`` ticking every ``period_s`` [s].

    Parameters
    ----------
    sample : callable
        ``sample(now) -> dict | None``: the plant's signals at ``now`` [s] in DBC units
        (``PistonPosition`` [m], ``PistonVelocity`` [m/s]); None keeps the last values.
    node_id : int
        CANopen node ID, 1..127.
    period_s : float
        Sampling and tick period [s]; the default event timer of TPDO1 [ms].
    od : canopen.ObjectDictionary, optional
        Object dictionary (default: the shipped ``cia406_encoder`` EDS for ``node_id``,
        its TPDO1 event timer set to the cycle).
    """

    def __init__(self, sample: Callable[[float], dict | None], node_id: int, period_s: float,
                 od: canopen.ObjectDictionary | None = None, name: str = ""):
        if od is None:
            od = load_eds(EDS_NAME, node_id)
            event_timer = od.get_variable(TPDO_COMM, 5)
            if event_timer is not None:
                event_timer.default = max(1, round(period_s * 1e3))
        super().__init__(od, node_id, period_s, name or f"encoder-{node_id}")
        self.sample = sample
        self.invalid_samples = 0
        self._counts = 0          # position in increments, before the preset offset
        self._offset = 0          # preset value minus the position when it was written
        self.local.add_write_callback(self._on_preset)

    def device_tick(self, now: float) -> None:
        """Sample the plant and store position and speed."""
        signals = self.sample(now)
        if signals is None:
            return
        position, velocity = signals.get("PistonPosition"), signals.get("PistonVelocity", 0.0)
        if position is None or not (math.isfinite(position) and math.isfinite(velocity)):
            self.invalid_samples += 1
            return
        self._counts = round(position * 1e9 / self.value(MEASURING_STEP, 1))
        self.set_value(POSITION, 0, _clamp(self._counts + self._offset, _U32))
        self.set_value(SPEED, 1, _clamp(velocity / SPEED_STEP_M_S, _I16))

    def on_reset_node(self) -> None:
        """Application reset: no preset offset."""
        self._offset = 0

    def _on_preset(self, index: int, subindex: int, od: Any, data: bytes,
                   **_: object) -> None:
        if index == PRESET:
            self._offset = od.decode_raw(data) - self._counts
            self.set_value(POSITION, 0, _clamp(self._counts + self._offset, _U32))

    def summary(self) -> dict:
        """The slave's counts, the invalid samples and the last position [increments]."""
        return {**super().summary(), "invalid_samples": self.invalid_samples,
                "position": self.value(POSITION)}
