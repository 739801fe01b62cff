"""A CiA 404 pressure transducer: one port's pressure as a CANopen measuring device of its own.

Channel 1 of the analogue input function block (CiA 404), INTEGER32 objects of the
0x91xx group with the unit objects of the 0x61xx group:

- 0x9100 sub 1 AI field value: the sensing element's reading, the port pressure in
  increments of 10^-digits bar (the transducer's resolution);
- 0x9120-0x9123 sub 1 AI input scaling 1 FV, 1 PV, 2 FV, 2 PV: two points of the line
  that turns the field value into the process value (default: the identity);
- 0x9130 sub 1 AI input PV: the process value, in 10^-``0x6132`` of the unit ``0x6131``,
  clipped to the span 0x9148 / 0x9149 sub 1 (status 0x6150 bit 1 / 2: positive / negative
  overload; bit 0: no valid sample);
- 0x6131 sub 1 AI physical unit PV, CiA 303-2 coded (bar: 0x004E0000); 0x6132 sub 1 AI
  decimal digits PV (2: 0.01 bar per increment).

TPDO1 carries 0x9130 sub 1 and 0x6150 sub 1, sent by its event timer (by default the
transducer's own cycle [ms]) on the transducer's own clock (``drift_ppm``). Two
transducers of one type differ only by their serial number (0x1018 sub 4); built with
node ID 0xFF they wait for theirs by LSS (:mod:`hydrahil.devices.slave.lss`).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import canopen

from hydrahil.devices.canopen_slave import IDENTITY, CanopenSlave
from hydrahil.devices.eds import load_eds
from hydrahil.devices.slave.lss import UNCONFIGURED
from hydrahil.devices.slave.pdo import TPDO_COMM
from hydrahil.errors import ConfigError
from hydrahil.matrix.topology import DeviceSpec

EDS_NAME = "cia404_pressure"
FIELD_VALUE, SCALING_1_FV, SCALING_1_PV, SCALING_2_FV, SCALING_2_PV = 0x9100, 0x9120, 0x9121, 0x9122, 0x9123
PROCESS_VALUE, SPAN_START, SPAN_END = 0x9130, 0x9148, 0x9149
PHYSICAL_UNIT, DECIMAL_DIGITS, STATUS = 0x6131, 0x6132, 0x6150
#: 0x6150 status bits.
NOT_VALID, POSITIVE_OVERLOAD, NEGATIVE_OVERLOAD = 0x01, 0x02, 0x04
#: 0x6131 physical unit: CiA 303-2 SI unit code in bits 16-23 (prefix in 24-31): bar.
UNIT_BAR = 0x004E0000
PORTS = ("A", "B")
_I32 = (-2**31, 2**31 - 1)


def process_value(field_value: int, scaling: tuple[int, int, int, int]) -> int:
    """The process value of ``field_value`` on the line through (FV1, PV1) and (FV2, PV2) [increments]."""
    fv1, pv1, fv2, pv2 = scaling
    if fv1 == fv2:
        return pv1
    return round(pv1 + (field_value - fv1) * (pv2 - pv1) / (fv2 - fv1))


class TransducerNode(CanopenSlave):
    """A CiA 404 pressure transducer on one port of the drive.

    Parameters
    ----------
    sample : callable
        ``sample(now) -> dict | None``: the plant's signals at ``now`` [s] in DBC units
        (``PressureA`` / ``PressureB`` [bar]); None keeps the last value.
    port : {"A", "B"}
        The port whose pressure it measures.
    node_id : int
        CANopen node ID, 1..127, or 0xFF: unconfigured, set by LSS.
    serial : int
        Serial number (0x1018 sub 4), what tells two transducers of one type apart.
    cycle_s : float
        Sampling cycle [s]: the default event timer of TPDO1 [ms] and the tick.
    drift_ppm : float
        Clock error [ppm]: its tick period is ``cycle_s * (1 + drift_ppm * 1e-6)``.
    phase_s : float or None
        First tick after start [s]; None: one period.
    od : canopen.ObjectDictionary, optional
        Default: the shipped ``cia404_pressure`` EDS, its TPDO1 event timer set to the cycle.
    """

    def __init__(self, sample: Callable[[float], dict | None], port: str, node_id: int, serial: int,
                 cycle_s: float = 1e-3, drift_ppm: float = 0.0, phase_s: float | None = None,
                 od: canopen.ObjectDictionary | None = None, name: str = ""):
        if port not in PORTS:
            raise ConfigError(f"a pressure transducer measures port {' or '.join(PORTS)}, not {port!r}")
        if od is None:
            od = load_eds(EDS_NAME, node_id)
            event_timer = od.get_variable(TPDO_COMM, 5)
            if event_timer is not None:
                event_timer.default = max(1, round(cycle_s * 1e3))
        serial_number = od.get_variable(IDENTITY, 4)
        if serial_number is None:
            raise ConfigError(f"{name or 'the transducer'}: its object dictionary has no serial number 0x1018 sub 4")
        serial_number.default = serial
        super().__init__(od, node_id, cycle_s * (1.0 + drift_ppm * 1e-6), name or f"pressure-{port}")
        self.phase_s = phase_s
        self.sample = sample
        self.signal = f"Pressure{port}"
        self.invalid_samples = 0
        self.overloads = 0

    def device_tick(self, now: float) -> None:
        """Sample the port pressure; store field value, process value and status."""
        signals = self.sample(now)
        pressure = None if signals is None else signals.get(self.signal)
        if pressure is None or not math.isfinite(pressure):
            self.invalid_samples += 1
            self._store_status(self.integer(STATUS, 1) | NOT_VALID)
            return
        field = min(max(round(pressure * 10 ** self.integer(DECIMAL_DIGITS, 1)), _I32[0]), _I32[1])
        value = process_value(field, self.scaling())
        low, high = self.integer(SPAN_START, 1), self.integer(SPAN_END, 1)
        status = POSITIVE_OVERLOAD if value > high else NEGATIVE_OVERLOAD if value < low else 0
        self.overloads += status != 0
        self.set_value(FIELD_VALUE, 1, field)
        self.set_value(PROCESS_VALUE, 1, min(max(value, low), high))
        self._store_status(status)

    def scaling(self) -> tuple[int, int, int, int]:
        """(FV1, PV1, FV2, PV2) of the input scaling, 0x9120-0x9123 sub 1 [increments]."""
        fv1, pv1, fv2, pv2 = (self.integer(index, 1) for index in (SCALING_1_FV, SCALING_1_PV,
                                                                     SCALING_2_FV, SCALING_2_PV))
        return fv1, pv1, fv2, pv2

    def _store_status(self, status: int) -> None:
        if self.integer(STATUS, 1) != status:
            self.set_value(STATUS, 1, status)

    def summary(self) -> dict:
        """The slave's counts, invalid samples, overloads and the last process value [increments]."""
        return {**super().summary(), "port": self.signal[-1], "serial": self.integer(IDENTITY, 4),
                "invalid_samples": self.invalid_samples, "overloads": self.overloads,
                "process_value": self.integer(PROCESS_VALUE, 1)}


def build_transducers(specs: Sequence[DeviceSpec], sample: Callable[[float], dict | None],
                      first_serial: int = 1) -> dict[str, TransducerNode]:
    """The ``cia404`` devices of a topology (:mod:`hydrahil.matrix.topology`) by name, sampling
    ``sample``; serial numbers ``first_serial``, ``first_serial + 1``, ... in their order."""
    transducers = [spec for spec in specs if spec.kind == "cia404"]
    return {spec.name: TransducerNode(sample, spec.port or "", spec.node_id or UNCONFIGURED, first_serial + k,
                                      spec.cycle_s or 1e-3, spec.drift_ppm, spec.phase_s, name=spec.name)
            for k, spec in enumerate(transducers)}
