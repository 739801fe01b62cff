"""The controller of a machine's pump as a J1939 device of its own.

It claims its address (default 0x60) and sends, every ``status_period_s`` on its own
clock, PUMPS (proprietary B PGN 0xFF60 of ``dbc/iso11783_aux_valves.dbc``: pump and LS
pressure [bar], delivered flow [l/min], displacement [% of its maximum], whether the
flow limit or the pressure cut-off holds the pump) and DM1.

It takes PUMPC (0xFF61) from the machine controller: a pressure cut-off [bar] and a
flow limit [% of the maximum flow] below the pump's own. A value above the pump's own
setting (raw all ones: not available) leaves that one; no PUMPC for ``limits_timeout_s``
and the pump's own settings hold again. The limits go to the pump model through
:meth:`PumpModel.set_limits`.

Fault kind ``pump-at-limit``: the pump's maximum flow is cut to
:data:`AT_LIMIT_FLOW_FRACTION` of its own (a worn pump, a slipping drive), with its DTC
:data:`PUMP_FLOW_DTC` in DM1.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from hydrahil.bus import j1939_diagnostics as dm
from hydrahil.bus.j1939 import Name
from hydrahil.bus.j1939_ecu import J1939Ecu
from hydrahil.bus.j1939_transport import Received
from hydrahil.devices.aux_valve import RawLayout, matrix_messages
from hydrahil.errors import ConfigError

ADDRESS = 0x60
PGN_PUMP_STATUS, PGN_PUMP_LIMITS = 0xFF60, 0xFF61
PRIORITY = 3
STATUS_PERIOD_S = 0.02
LIMITS_TIMEOUT_S = 0.3
#: Fraction of its own maximum flow a pump at its limit delivers.
AT_LIMIT_FLOW_FRACTION = 0.5
#: Manufacturer-assigned SPN of the pump's flow (after the joystick's axes), FMI 18: below normal.
PUMP_FLOW_SPN = dm.PROPRIETARY_SPN + 272
PUMP_FLOW_DTC = (PUMP_FLOW_SPN, 18)
FAULT_KINDS = ("pump-at-limit",)
PA_PER_BAR = 1e5
LITRE_PER_MIN_PER_M3_S = 6e4


@dataclass(frozen=True)
class PumpReading:
    """The pump at one instant: ``pressure_pa``, ``ls_pressure_pa`` [Pa], ``flow_m3_s`` [m^3/s],
    ``displacement`` [fraction of its maximum], ``flow_limited``, ``pressure_limited``."""

    pressure_pa: float
    ls_pressure_pa: float
    flow_m3_s: float
    displacement: float
    flow_limited: bool
    pressure_limited: bool


class PumpModel(Protocol):
    """What the pump controller reads from and sets on the machine's pump."""

    def pump_reading(self) -> PumpReading:
        """The pump now."""
        ...

    def set_limits(self, cutoff_pa: float | None, flow_fraction: float) -> None:
        """Hold the pump pressure at most at ``cutoff_pa`` [Pa] (None: its own cut-off) and its flow
        at most at ``flow_fraction`` of its own maximum."""
        ...


class PumpControllerNode(J1939Ecu):
    """The pump controller on the J1939 bus.

    Parameters
    ----------
    pump : PumpModel
        The pump it reads and limits.
    address : int
        Source address (default 0x60).
    period_s : float
        Tick of its own clock [s].
    status_period_s : float
        Cycle of PUMPS [s].
    limits_timeout_s : float
        Longest wait for the next PUMPC before its limits lapse [s].
    drift_ppm : float
        Clock error [ppm].
    phase_s : float or None
        First tick after start [s]; None: one period.
    """

    def __init__(self, pump: PumpModel, address: int = ADDRESS, period_s: float = 0.01,
                 status_period_s: float = STATUS_PERIOD_S, limits_timeout_s: float = LIMITS_TIMEOUT_S,
                 drift_ppm: float = 0.0, phase_s: float | None = None):
        if not status_period_s >= period_s > 0 or not limits_timeout_s > 0:
            raise ConfigError("a pump controller needs 0 < period <= status period and a limits timeout > 0")
        super().__init__(Name(identity_number=0x1300, function=130, industry_group=2), address, period_s, drift_ppm,
                         phase_s, label="pump")
        messages = matrix_messages()
        self.pump = pump
        self.listens = frozenset({PGN_PUMP_LIMITS})
        self.status_layout = RawLayout(messages["PUMPS"])
        self.limits_layout = RawLayout(messages["PUMPC"])
        self._pack_status = self.status_layout.packer(("PumpPressure", "LSPressure", "PumpFlow", "Displacement"),
                                                      ("FlowLimited", "PressureLimited"))
        self.status_period_s = status_period_s
        self.limits_timeout_s = limits_timeout_s
        self.cutoff_pa: float | None = None
        self.flow_fraction = 1.0
        self.last_limits: float | None = None
        self.limits_taken, self.limits_lapsed = 0, 0
        self.faults: set[str] = set()
        self.reading: PumpReading | None = None
        self._applied: tuple[float | None, float] | None = None
        self._next_status = 0.0

    def inject(self, kind: str, active: bool = True) -> None:
        """Start (or end) a fault of ``kind`` (:data:`FAULT_KINDS`) with its DTC."""
        if kind not in FAULT_KINDS:
            raise ConfigError(f"a pump controller has no fault {kind!r}; it has {', '.join(FAULT_KINDS)}")
        self.diagnostics.set(*PUMP_FLOW_DTC, active)
        (self.faults.add if active else self.faults.discard)(kind)

    def on_message(self, message: Received) -> None:
        """PUMPC from any source: the machine controller's lower limits."""
        if message.pgn != PGN_PUMP_LIMITS or len(message.data) < self.limits_layout.length:
            return
        fields = self.limits_layout.unpack(message.data)
        cutoff_raw, flow_raw = fields["PressureCutOff"], fields["FlowLimit"]
        self.cutoff_pa = None if cutoff_raw == 0xFFFF else cutoff_raw * 0.01 * PA_PER_BAR
        self.flow_fraction = 1.0 if flow_raw > 1000 else flow_raw / 1000.0
        self.last_limits = message.time
        self.limits_taken += 1

    def device_tick(self, now: float) -> None:
        """Limits lapse on timeout; the limits in force to the pump; PUMPS when due."""
        if self.last_limits is not None and now - self.last_limits > self.limits_timeout_s:
            self.last_limits = None
            self.cutoff_pa, self.flow_fraction = None, 1.0
            self.limits_lapsed += 1
        fraction = self.flow_fraction * (AT_LIMIT_FLOW_FRACTION if "pump-at-limit" in self.faults else 1.0)
        if self._applied != (self.cutoff_pa, fraction):
            self._applied = (self.cutoff_pa, fraction)
            self.pump.set_limits(self.cutoff_pa, fraction)
        if now >= self._next_status:
            self._next_status = now + self.status_period_s
            self._send_status(now)

    def _send_status(self, now: float) -> None:
        r = self.reading = self.pump.pump_reading()
        payload = self._pack_status(r.pressure_pa / PA_PER_BAR, r.ls_pressure_pa / PA_PER_BAR,
                                    r.flow_m3_s * LITRE_PER_MIN_PER_M3_S, 100.0 * r.displacement,
                                    int(r.flow_limited), int(r.pressure_limited))
        self.send_pg(PGN_PUMP_STATUS, payload, now, priority=PRIORITY)

    def summary(self) -> dict:
        """The ECU's counts, the limits taken and lapsed, and the pump's last reading."""
        r = self.reading
        return {**super().summary(), "limits_taken": self.limits_taken, "limits_lapsed": self.limits_lapsed,
                "cutoff_bar": None if self.cutoff_pa is None else self.cutoff_pa / PA_PER_BAR,
                "flow_limit_percent": 100.0 * self.flow_fraction,
                "pump_pressure_bar": None if r is None else r.pressure_pa / PA_PER_BAR,
                "pump_flow_l_min": None if r is None else r.flow_m3_s * LITRE_PER_MIN_PER_M3_S}
