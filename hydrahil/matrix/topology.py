"""A topology: the emulated drive split into CAN devices, each its own node.

In a binding file::

    [topology]
    pairing = "window"              # "window" (default), "extrapolate" or "newest"
    pairing_window_s = 0.0005       # default: half the sensor cycle

    [[device]]
    name = "valve"
    role = "valve"                  # takes the command, integrates the plant
    messages = ["VALVE_FB"]         # what it sends (sensor messages of the binding)
    drift_ppm = 50.0
    phase_s = 0.0002

    [[device]]
    name = "position"               # role "sensor" (default): samples the plant, keeps sending
    messages = ["CYL_POS"]
    drift_ppm = -100.0
    phase_s = 0.0006

    [[device]]
    name = "pressure-a"
    kind = "cia404"                 # a CiA 404 pressure transducer, a CANopen node of its own
    port = "A"                      # the cylinder port it measures: "A" or "B"
    node_id = 0xFF                  # 1..127, or 0xFF (default): unconfigured, set by LSS
    cycle_s = 0.001                 # its TPDO's event timer (default 1 ms)

Every sensor message of the binding is sent by exactly one device; one device is the
valve. A device's cycle [s] is the GCD of its messages' cycle times unless given
(``cycle_s``); its clock runs ``drift_ppm`` fast (its period is
``cycle_s * (1 + drift_ppm * 1e-6)``) and ticks first ``phase_s`` after start
(default: one period). The valve's command timeout is the run's ``timeout_cycles``.
A device of kind ``cia404`` (role ``transducer``, no DBC messages) is built by
:func:`hydrahil.devices.cia404.build_transducers`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hydrahil.errors import ConfigError

ROLES = ("valve", "sensor")
#: Device kinds: a device of the binding's DBC, or a CiA 404 pressure transducer (role ``transducer``).
KINDS = ("dbc", "cia404")
TRANSDUCER_PORTS = ("A", "B")
#: Node ID of a transducer that gets its node ID by LSS.
NODE_ID_BY_LSS = 0xFF
PAIRINGS = ("window", "extrapolate", "newest")
_DEVICE_KEYS = {"name", "role", "messages", "drift_ppm", "phase_s", "cycle_s", "kind", "port", "node_id"}
_TRANSDUCER_KEYS = {"name", "kind", "port", "node_id", "drift_ppm", "phase_s", "cycle_s"}
_TOPOLOGY_KEYS = {"pairing", "pairing_window_s"}
#: Largest clock error of a device [ppm].
DRIFT_LIMIT_PPM = 10_000.0


@dataclass(frozen=True)
class DeviceSpec:
    """One CAN device of a topology (see the module docstring); times in s, drift in ppm.

    ``kind`` ``cia404``: ``port`` ("A" / "B") and ``node_id`` (1..127, 0xFF: by LSS) of the transducer.
    """

    name: str
    role: str
    messages: tuple[str, ...]
    drift_ppm: float = 0.0
    phase_s: float | None = None
    cycle_s: float | None = None
    kind: str = "dbc"
    port: str | None = None
    node_id: int | None = None


@dataclass(frozen=True)
class Topology:
    """The devices of a drive and how the controller pairs their readings.

    Attributes
    ----------
    devices : tuple of DeviceSpec
    pairing : {"window", "extrapolate", "newest"}
        ``window``: a law step waits until every reading is younger than
        ``pairing_window_s``; ``extrapolate``: it runs and extrapolates each older
        reading to its time; ``newest``: it runs on the newest reading of each message.
    pairing_window_s : float or None
        Age window [s]; None: half the sensor cycle.
    """

    devices: tuple[DeviceSpec, ...]
    pairing: str = "window"
    pairing_window_s: float | None = None

    @property
    def valve(self) -> DeviceSpec:
        """The device that takes the command."""
        return next(d for d in self.devices if d.role == "valve")

    def check(self, where: str, sensor_messages: tuple[str, ...]) -> None:
        """Refuse a topology that does not send each sensor message from exactly one device."""
        sent = [m for d in self.devices for m in d.messages]
        for name in sent:
            if name not in sensor_messages:
                raise ConfigError(f"{where}: device message {name} is not a sensor message of the binding")
            if sent.count(name) > 1:
                raise ConfigError(f"{where}: message {name} is sent by more than one device")
        missing = [m for m in sensor_messages if m not in sent]
        if missing:
            raise ConfigError(f"{where}: sensor message {missing[0]} is sent by no device")


def _number(where: str, key: str, value: object, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= value <= high:
        raise ConfigError(f"{where}: {key} must be a number in [{low:g}, {high:g}], got {value!r}")
    return float(value)


def _transducer(at: str, name: str, item: dict) -> DeviceSpec:
    """The :class:`DeviceSpec` of a ``cia404`` device table ``item``."""
    if set(item) - _TRANSDUCER_KEYS:
        raise ConfigError(f"{at}: a cia404 device takes {', '.join(sorted(_TRANSDUCER_KEYS))}")
    port = item.get("port")
    if port not in TRANSDUCER_PORTS:
        raise ConfigError(f"{at}: port must be one of {', '.join(TRANSDUCER_PORTS)}, got {port!r}")
    node_id = item.get("node_id", NODE_ID_BY_LSS)
    if isinstance(node_id, bool) or not isinstance(node_id, int) or not (1 <= node_id <= 127 or node_id == NODE_ID_BY_LSS):
        raise ConfigError(f"{at}: node_id must be 1..127 or 0xFF (set by LSS), got {node_id!r}")
    phase, cycle = item.get("phase_s"), item.get("cycle_s", 1e-3)
    return DeviceSpec(name, "transducer", (), _number(at, "drift_ppm", item.get("drift_ppm", 0.0), -DRIFT_LIMIT_PPM,
                                                      DRIFT_LIMIT_PPM),
                      None if phase is None else _number(at, "phase_s", phase, 0.0, 10.0),
                      _number(at, "cycle_s", cycle, 1e-5, 10.0), "cia404", port, node_id)


def parse_topology(where: str, table: Any, devices: Any) -> Topology | None:
    """The :class:`Topology` of a binding file's ``[topology]`` and ``[[device]]`` (None without devices)."""
    if devices is None:
        if table is not None:
            raise ConfigError(f"{where}: [topology] without any [[device]]")
        return None
    table = {} if table is None else table
    if not isinstance(table, dict) or set(table) - _TOPOLOGY_KEYS:
        raise ConfigError(f"{where}: [topology] takes {', '.join(sorted(_TOPOLOGY_KEYS))}")
    pairing = table.get("pairing", "window")
    if pairing not in PAIRINGS:
        raise ConfigError(f"{where}: pairing must be one of {', '.join(PAIRINGS)}, got {pairing!r}")
    window = table.get("pairing_window_s")
    if window is not None:
        window = _number(where, "pairing_window_s", window, 1e-6, 10.0)
    if not isinstance(devices, list) or not devices:
        raise ConfigError(f"{where}: [[device]] must be a list of device tables")
    specs = []
    for item in devices:
        if not isinstance(item, dict) or set(item) - _DEVICE_KEYS:
            raise ConfigError(f"{where}: a [[device]] takes {', '.join(sorted(_DEVICE_KEYS))}")
        name = item.get("name")
        if not isinstance(name, str) or not name:
            raise ConfigError(f"{where}: every [[device]] needs a name")
        kind = item.get("kind", "dbc")
        if kind not in KINDS:
            raise ConfigError(f"{where}: device {name}: kind must be one of {', '.join(KINDS)}, got {kind!r}")
        if kind == "cia404":
            specs.append(_transducer(f"{where}: device {name}", name, item))
            continue
        role = item.get("role", "sensor")
        if role not in ROLES:
            raise ConfigError(f"{where}: device {name}: role must be one of {', '.join(ROLES)}, got {role!r}")
        messages = item.get("messages", [])
        if not isinstance(messages, list) or not all(isinstance(m, str) for m in messages):
            raise ConfigError(f"{where}: device {name}: messages must be a list of message names")
        if role == "sensor" and not messages:
            raise ConfigError(f"{where}: sensor device {name} sends no message")
        at = f"{where}: device {name}"
        drift = _number(at, "drift_ppm", item.get("drift_ppm", 0.0), -DRIFT_LIMIT_PPM, DRIFT_LIMIT_PPM)
        phase = item.get("phase_s")
        cycle = item.get("cycle_s")
        specs.append(DeviceSpec(name, role, tuple(messages), drift,
                                None if phase is None else _number(at, "phase_s", phase, 0.0, 10.0),
                                None if cycle is None else _number(at, "cycle_s", cycle, 1e-5, 10.0)))
    names = [d.name for d in specs]
    if len(set(names)) < len(names) or "controller" in names:
        raise ConfigError(f"{where}: device names must be unique and not 'controller'")
    node_ids = [d.node_id for d in specs if d.node_id is not None and d.node_id != NODE_ID_BY_LSS]
    if len(set(node_ids)) < len(node_ids):
        raise ConfigError(f"{where}: cia404 devices need their own node IDs, got {sorted(node_ids)}")
    valves = [d for d in specs if d.role == "valve"]
    if len(valves) != 1:
        raise ConfigError(f"{where}: a topology has exactly one device of role valve, got {len(valves)}")
    return Topology(tuple(specs), pairing, window)
