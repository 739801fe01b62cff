"""An operator's joystick: the J1939 Basic Joystick Message 1 from a scripted profile.

BJM1 (PGN 64982, every 20 ms, priority 3; ``dbc/iso11783_aux_valves.dbc``) carries per
axis the deflection 0..100 % (0.1 %/bit, 10 bits) in the direction its status bits give
(lever left/back: negative, right/forward: positive; each 2 bits: 0 off, 1 on, 2 error,
3 not available) and a neutral status. Raw 1022 is an error, 1023 not available; an
axis in error sends 1022 with every status of the axis at *error*, and a DTC
(:data:`AXIS_SPNS`, FMI 2) while it lasts.

The operator profile is TOML::

    period_ms = 20            # optional
    [[point]]                 # the axes at t, linear in between [s, %]
    t = 0.0
    x = 0.0
    y = 0.0
    [[error]]                 # an axis reports error or not available over [from, to) [s]
    axis = "y"
    from = 2.0
    to = 2.5
    kind = "error"            # or "not-available"
"""
from __future__ import annotations

import bisect
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from hydrahil.bus import j1939_diagnostics as dm
from hydrahil.bus.j1939 import Name
from hydrahil.bus.j1939_ecu import J1939Ecu
from hydrahil.devices.aux_valve import RawLayout, matrix_messages
from hydrahil.errors import ConfigError

PGN_BJM1 = 64982
ADDRESS = 0x2C
PRIORITY = 3
PERIOD_S = 0.02
ERROR_RAW, NOT_AVAILABLE_RAW = 1022, 1023
OFF, ON, ERROR, NOT_AVAILABLE = 0, 1, 2, 3
#: Deflection under which the axis reports neutral [%].
NEUTRAL_BAND_PERCENT = 0.5
AXES = ("x", "y")
#: Manufacturer-assigned SPNs of the axes (after the valve sections' block of 16 x 16).
AXIS_SPNS = {"x": dm.PROPRIETARY_SPN + 256, "y": dm.PROPRIETARY_SPN + 257}
AXIS_ERROR_FMI = 2
ERROR_KINDS = ("error", "not-available")


@dataclass(frozen=True)
class AxisFault:
    """An axis reporting ``kind`` over [``start``, ``end``) [s]."""

    axis: str
    start: float
    end: float
    kind: str


@dataclass(frozen=True)
class OperatorProfile:
    """Axis deflections over time (linear between points) and error windows.

    Attributes: ``times`` [s]; ``x``, ``y`` [%, -100..100]; ``faults``; ``period_s``.
    """

    times: tuple[float, ...]
    x: tuple[float, ...]
    y: tuple[float, ...]
    faults: tuple[AxisFault, ...] = ()
    period_s: float = PERIOD_S

    def position(self, axis: str, t: float) -> float:
        """Deflection of ``axis`` at ``t`` [s] [%]."""
        values = self.x if axis == "x" else self.y
        k = bisect.bisect_right(self.times, t)
        if k == 0:
            return values[0]
        if k == len(self.times):
            return values[-1]
        t0, t1 = self.times[k - 1], self.times[k]
        return values[k - 1] + (values[k] - values[k - 1]) * (t - t0) / (t1 - t0)

    def fault(self, axis: str, t: float) -> str | None:
        """The kind of error ``axis`` reports at ``t`` [s], if any."""
        return next((f.kind for f in self.faults if f.axis == axis and f.start <= t < f.end), None)


def _number(table: dict, key: str, where: str, low: float = -math.inf, high: float = math.inf) -> float:
    value = table.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float) or not low <= value <= high:
        raise ConfigError(f"{where}: {key} must be a number in [{low:g}, {high:g}], got {value!r}")
    return float(value)


def load_profile(path: str | Path) -> OperatorProfile:
    """The operator profile of a TOML file; every mistake a :class:`ConfigError` naming it."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(f"cannot read operator profile {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path.name}: not TOML: {exc}") from None
    unknown = set(data) - {"period_ms", "point", "error"}
    if unknown:
        raise ConfigError(f"{path.name}: unknown key(s) {', '.join(sorted(unknown))} (period_ms, point, error)")
    period_s = _number(data, "period_ms", path.name, 1, 1000) / 1e3 if "period_ms" in data else PERIOD_S
    points = data.get("point", [])
    if not isinstance(points, list) or not points:
        raise ConfigError(f"{path.name}: no [[point]] (t, x, y) given")
    times, xs, ys = [], [], []
    for k, point in enumerate(points):
        where = f"{path.name} point {k + 1}"
        times.append(_number(point, "t", where, 0.0))
        xs.append(_number(point, "x", where, -100, 100))
        ys.append(_number(point, "y", where, -100, 100))
        if k and times[-1] <= times[-2]:
            raise ConfigError(f"{where}: t = {times[-1]:g} s does not follow {times[-2]:g} s")
    faults = []
    for k, entry in enumerate(data.get("error", [])):
        where = f"{path.name} error {k + 1}"
        axis, kind = entry.get("axis"), entry.get("kind", "error")
        if axis not in AXES or kind not in ERROR_KINDS:
            raise ConfigError(f"{where}: axis must be x or y and kind error or not-available, "
                              f"got axis {axis!r}, kind {kind!r}")
        start, end = _number(entry, "from", where, 0.0), _number(entry, "to", where, 0.0)
        if end <= start:
            raise ConfigError(f"{where}: to = {end:g} s must come after from = {start:g} s")
        faults.append(AxisFault(axis, start, end, kind))
    return OperatorProfile(tuple(times), tuple(xs), tuple(ys), tuple(faults), period_s)


def axis_fields(prefix: str, side_negative: str, side_positive: str, percent: float,
                fault: str | None) -> dict[str, int]:
    """Raw BJM1 fields of one axis: position and its neutral/direction statuses."""
    if fault is not None:
        status = ERROR if fault == "error" else NOT_AVAILABLE
        raw = ERROR_RAW if fault == "error" else NOT_AVAILABLE_RAW
        return {f"{prefix}Position": raw, f"{prefix}NeutralStatus": status, side_negative: status,
                side_positive: status}
    magnitude = min(abs(percent), 100.0)
    neutral = magnitude < NEUTRAL_BAND_PERCENT
    return {f"{prefix}Position": 0 if neutral else round(magnitude * 10),
            f"{prefix}NeutralStatus": ON if neutral else OFF,
            side_negative: ON if not neutral and percent < 0 else OFF,
            side_positive: ON if not neutral and percent > 0 else OFF}


class JoystickNode(J1939Ecu):
    """The joystick: BJM1 every ``profile.period_s`` from the operator profile, DM1 with axis errors.

    Parameters
    ----------
    profile : OperatorProfile
    address : int
        Source address (default 0x2C).
    drift_ppm : float
        Clock error [ppm].
    phase_s : float or None
        First tick after start [s]; None: one period.
    """

    def __init__(self, profile: OperatorProfile, address: int = ADDRESS, drift_ppm: float = 0.0,
                 phase_s: float | None = None):
        super().__init__(Name(identity_number=0x2C00, function=0x8F, industry_group=2), address, profile.period_s,
                         drift_ppm, phase_s, label="joystick")
        self.profile = profile
        self.listens = frozenset()
        self.layout = RawLayout(matrix_messages()["BJM1"])
        self.sent = 0
        self._start: float | None = None

    def device_tick(self, now: float) -> None:
        """BJM1 at the profile's time since the first tick; axis errors as DTCs."""
        if self._start is None:
            self._start = now
        t = now - self._start
        fields: dict[str, int] = {name: OFF for name in ("YAxisDetentStatus", "XAxisDetentStatus", "Button1Status",
                                                         "Button2Status", "Button3Status", "Button4Status")}
        for axis, negative, positive in (("x", "LeverLeftNegative", "LeverRightPositive"),
                                         ("y", "LeverBackNegative", "LeverForwardPositive")):
            prefix = f"{axis.upper()}Axis"
            fault = self.profile.fault(axis, t)
            fields |= axis_fields(prefix, f"{prefix}{negative}Status", f"{prefix}{positive}Status",
                                  self.profile.position(axis, t), fault)
            self.diagnostics.set(AXIS_SPNS[axis], AXIS_ERROR_FMI, fault == "error")
        if self.send_pg(PGN_BJM1, self.layout.pack(fields), now, priority=PRIORITY):
            self.sent += 1
