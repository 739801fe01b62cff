"""A machine's sensors as J1939 devices: one position sensor per function, one pressure-sensor node.

- :class:`PositionSensorNode` n (default address 0x80 + n) sends POSnn (proprietary B PGN
  0xFF50 + n of ``dbc/iso11783_aux_valves.dbc``) every ``period_s``: the cylinder's stroke
  [m] or the motor's angle wrapped to -pi..pi [rad], its rate, and the sensor's status
  (0 ok, 1 error).
- :class:`PressureSensorNode` (default 0x61) sends PRESS (0xFF62) every ``period_s``: the
  pump's outlet and the LS line [bar], each through a transducer of its own (a gain and
  an offset error, drawn once from the seed).

Both send DM1. A sensor fault (the kinds of :data:`SENSOR_FAULTS`: ``stuck`` holds the
last value, ``dropout`` and the others report status *error*) shows as its DTC
(:func:`~hydrahil.bus.j1939_diagnostics.fault_dtc` on the sensor's section).
"""
from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from hydrahil.bus import j1939_diagnostics as dm
from hydrahil.bus.j1939 import Name
from hydrahil.bus.j1939_ecu import J1939Ecu
from hydrahil.devices.aux_valve import RawLayout, matrix_messages
from hydrahil.errors import ConfigError

FIRST_POSITION_ADDRESS = 0x80
PRESSURE_ADDRESS = 0x61
PGN_POSITION, PGN_PRESSURES = 0xFF50, 0xFF62
PRIORITY = 3
PERIOD_S = 0.01
POSITION_SENSORS = 4
SENSOR_OK, SENSOR_ERROR = 0, 1
SENSOR_FAULTS = ("stuck", "dropout", "offset", "noise")
#: Manufacturer-assigned SPNs of the two transducers (after the pump's), FMI by fault kind.
PRESSURE_SPNS = (dm.PROPRIETARY_SPN + 288, dm.PROPRIETARY_SPN + 289)
PA_PER_BAR = 1e5

#: ``read() -> (position, velocity)`` [m, m/s or rad, rad/s].
PositionSource = Callable[[], tuple[float, float]]
#: ``read() -> (pump_pressure, ls_pressure)`` [Pa].
PressureSource = Callable[[], tuple[float, float]]


def wrapped_angle(angle: float) -> float:
    """``angle`` [rad] wrapped to -pi..pi."""
    return math.remainder(angle, 2.0 * math.pi)


class _SensorEcu(J1939Ecu):
    """A J1939 sensor node: a fault set with their DTCs on ``spn``."""

    spn: int

    def _init_faults(self) -> None:
        self.faults: set[str] = set()
        self.sent = 0

    def inject(self, kind: str, active: bool = True) -> None:
        """Start (or end) a sensor fault of ``kind`` (:data:`SENSOR_FAULTS`) with its DTC."""
        if kind not in SENSOR_FAULTS:
            raise ConfigError(f"a sensor has no fault {kind!r}; it has {', '.join(SENSOR_FAULTS)}")
        self.diagnostics.set(self.spn, dm.FAULT_DTCS[kind][1], active)
        (self.faults.add if active else self.faults.discard)(kind)

    @property
    def status(self) -> int:
        """SensorStatus: error while any fault but ``stuck`` (which the sensor cannot see) is active."""
        return SENSOR_ERROR if self.faults - {"stuck"} else SENSOR_OK


class PositionSensorNode(_SensorEcu):
    """The position sensor of machine function ``function``.

    Parameters
    ----------
    function : int
        Function number n (0..3): PGN 0xFF50 + n.
    read : callable
        The function's position and velocity (:data:`PositionSource`).
    angle : bool
        A motor's angle: wrapped to -pi..pi.
    address : int, optional
        Source address (default 0x80 + n).
    period_s : float
        Cycle of POSnn on its own clock [s].
    drift_ppm : float
        Clock error [ppm].
    phase_s : float or None
        First tick after start [s]; None: one period.
    """

    def __init__(self, function: int, read: PositionSource, angle: bool = False, address: int | None = None,
                 period_s: float = PERIOD_S, drift_ppm: float = 0.0, phase_s: float | None = None):
        if not 0 <= function < POSITION_SENSORS:
            raise ConfigError(f"the matrix has position sensors 0..{POSITION_SENSORS - 1}, not {function}")
        address = FIRST_POSITION_ADDRESS + function if address is None else address
        super().__init__(Name(identity_number=0x1200 + function, function=131, function_instance=function,
                              industry_group=2), address, period_s, drift_ppm, phase_s, label=f"position-{function}")
        self._init_faults()
        self.function = function
        self.spn = dm.section_spn(function, "sensor")
        self.read, self.angle = read, angle
        self.listens = frozenset()
        self.layout = RawLayout(matrix_messages()[f"POS{function:02d}"])
        self._pack = self.layout.packer(("Position", "Velocity"), ("SensorStatus",))
        self.position, self.velocity = 0.0, 0.0

    def device_tick(self, now: float) -> None:
        """POSnn: the position and velocity now (held while stuck)."""
        if "stuck" not in self.faults:
            position, self.velocity = self.read()
            self.position = wrapped_angle(position) if self.angle else position
        payload = self._pack(self.position, self.velocity, self.status)
        self.sent += self.send_pg(PGN_POSITION + self.function, payload, now, priority=PRIORITY)

    def summary(self) -> dict:
        """The ECU's counts and the last position sent."""
        return {**super().summary(), "sent": self.sent, "position": self.position, "status": self.status}


class PressureSensorNode(_SensorEcu):
    """The pump-outlet and LS-line pressure transducers on one node.

    Parameters
    ----------
    read : callable
        The true pressures (:data:`PressureSource`).
    seed : int
        Draws each transducer's gain error (sd 0.1 %) and offset (sd 0.1 bar).
    address : int
        Source address (default 0x61).
    period_s : float
        Cycle of PRESS on its own clock [s].
    drift_ppm : float
        Clock error [ppm].
    phase_s : float or None
        First tick after start [s]; None: one period.
    """

    def __init__(self, read: PressureSource, seed: int = 0, address: int = PRESSURE_ADDRESS,
                 period_s: float = PERIOD_S, drift_ppm: float = 0.0, phase_s: float | None = None):
        super().__init__(Name(identity_number=0x1301, function=132, industry_group=2), address, period_s, drift_ppm,
                         phase_s, label="pressures")
        self._init_faults()
        self.spn = PRESSURE_SPNS[0]
        self.read = read
        self.listens = frozenset()
        self.layout = RawLayout(matrix_messages()["PRESS"])
        self._pack = self.layout.packer(("PumpPressure", "LSPressure"))
        rng = np.random.default_rng(seed)
        self.gains = tuple(float(g) for g in 1.0 + 1e-3 * rng.standard_normal(2))
        self.offsets_pa = tuple(float(o) for o in 0.1 * PA_PER_BAR * rng.standard_normal(2))
        self.pressures_pa = (0.0, 0.0)

    def device_tick(self, now: float) -> None:
        """PRESS: both transducers' readings now (held while stuck)."""
        if "stuck" not in self.faults:
            true = self.read()
            self.pressures_pa = (max(0.0, true[0] * self.gains[0] + self.offsets_pa[0]),
                                 max(0.0, true[1] * self.gains[1] + self.offsets_pa[1]))
        payload = self._pack(self.pressures_pa[0] / PA_PER_BAR, self.pressures_pa[1] / PA_PER_BAR)
        self.sent += self.send_pg(PGN_PRESSURES, payload, now, priority=PRIORITY)

    def summary(self) -> dict:
        """The ECU's counts and the last pressures sent [bar]."""
        return {**super().summary(), "sent": self.sent,
                "pressures_bar": [p / PA_PER_BAR for p in self.pressures_pa]}
