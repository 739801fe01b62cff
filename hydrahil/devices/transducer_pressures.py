"""Port pressures from CiA 404 transducers for hydrahil's CANopen master.

:class:`TransducerPressures` is a :class:`~hydrahil.devices.canopen_master.MasterProfile`
around the drive's own (the CiA 408 valve's, the CiA 402 drive's): the master drives the
same device, and the signals ``PressureA`` / ``PressureB`` (and ``LoadPressure``, their
difference) come from the transducers on the same bus instead of the device's objects.
Nothing in the master changes: it configures, supervises (heartbeat, EMCY) and reads
every node its profile names, the transducers among them.

Configuration of each transducer (SDO, pre-operational): identity (0x1018 vendor and
product) as its EDS gives it, physical unit 0x6131 sub 1 (bar), decimal digits 0x6132
sub 1, TPDO1 mapping the process value 0x9130 sub 1 and the status 0x6150 sub 1, sent by
its event timer at the transducer's cycle (transmission type 254). A law step takes the
newest value each transducer sent; before every transducer has sent one, none runs.
"""
from __future__ import annotations

from collections.abc import Mapping

import canopen
from canopen.pdo import PdoMap, PdoVariable

from hydrahil.devices.canopen_master import MasterProfile
from hydrahil.devices.cia404 import (
    DECIMAL_DIGITS,
    EDS_NAME,
    NOT_VALID,
    PHYSICAL_UNIT,
    PORTS,
    PROCESS_VALUE,
    STATUS,
    UNIT_BAR,
)
from hydrahil.devices.cia408_master import map_only
from hydrahil.devices.eds import load_eds
from hydrahil.devices.eds_check import check_identity
from hydrahil.errors import BusError, ConfigError

#: Transmission type of the transducers' TPDO: event-driven (event timer).
EVENT_DRIVEN = 254


class TransducerPressures:
    """The drive's master profile ``profile``, its port pressures read from CiA 404 transducers.

    Parameters
    ----------
    profile : MasterProfile
        The profile of the device the law drives.
    transducers : dict
        Name -> ``(node ID, port "A" or "B")``: one transducer per port.
    cycle_ms : int
        Event timer of the transducers' TPDO [ms].

    Attributes
    ----------
    invalid_readings : int
        Process values received with status bit 0 (no valid sample) set.
    """

    def __init__(self, profile: MasterProfile, transducers: Mapping[str, tuple[int, str]], cycle_ms: int = 1):
        ports = sorted(port for _, port in transducers.values())
        if ports != sorted(PORTS):
            raise ConfigError(f"pressure transducers: one per port {' and '.join(PORTS)}, got ports {ports}")
        clash = set(transducers) & set(profile.devices)
        if clash:
            raise ConfigError(f"pressure transducer name {sorted(clash)[0]!r} is a device of the {profile.name} master")
        self.profile = profile
        self.name = profile.name
        self.ports = {name: port for name, (_, port) in transducers.items()}
        self.devices = {**profile.devices,
                        **{name: (node_id, load_eds(EDS_NAME, node_id)) for name, (node_id, _) in transducers.items()}}
        self.cycle_ms = cycle_ms
        self.invalid_readings = 0
        self._values: dict[str, tuple[PdoVariable, PdoVariable, float]] = {}
        self._received: set[str] = set()

    @property
    def node_classes(self) -> dict[str, type[canopen.RemoteNode]]:
        """The profile's node classes (each transducer is a plain ``RemoteNode``)."""
        return self.profile.node_classes

    def configure(self, nodes: dict[str, canopen.RemoteNode]) -> None:
        """The profile's own configuration, then each transducer's (see the module docstring)."""
        self.profile.configure({name: nodes[name] for name in self.profile.devices})
        for name in self.ports:
            node = nodes[name]
            check_identity(node, f"{EDS_NAME}.eds (shipped)", 404)
            unit = node.sdo[PHYSICAL_UNIT][1].raw
            if unit != UNIT_BAR:
                raise BusError(f"pressure transducer {name} (node {node.id}) measures in unit 0x{unit:08X} "
                               f"(0x6131), not bar (0x{UNIT_BAR:08X})")
            bar_per_increment = 10.0 ** -node.sdo[DECIMAL_DIGITS][1].raw
            pdo = map_only(node.tpdo, [(PROCESS_VALUE, 1), (STATUS, 1)], EVENT_DRIVEN)
            pdo.event_timer = self.cycle_ms
            pdo.save()
            pdo.add_callback(self._on_tpdo)
            value, status = pdo.map
            self._values[name] = (value, status, bar_per_increment)

    def _on_tpdo(self, pdo: PdoMap) -> None:
        name = next(name for name, (value, _, _) in self._values.items() if value in pdo.map)
        self._received.add(name)

    def pressures(self) -> dict[str, float] | None:
        """``PressureA`` and ``PressureB`` [bar], the newest the transducers sent; None before each sent one."""
        if len(self._received) < len(self._values):
            return None
        signals = {}
        for name, (value, status, bar_per_increment) in self._values.items():
            self.invalid_readings += bool(int(status.raw) & NOT_VALID)
            signals[f"Pressure{self.ports[name]}"] = int(value.raw) * bar_per_increment
        return signals

    # -- the profile's own part ------------------------------------------------------------
    def measurements(self) -> dict[str, float] | None:
        """The profile's fresh signals with the transducers' pressures in place of its own."""
        signals = self.profile.measurements()
        pressures = self.pressures()
        if signals is None or pressures is None:
            return None
        signals.update(pressures, LoadPressure=pressures["PressureA"] - pressures["PressureB"])
        return signals

    def enable_step(self, now: float) -> bool:
        return self.profile.enable_step(now)

    def write_commands(self, commands: dict[str, float]) -> None:
        self.profile.write_commands(commands)

    def disable(self) -> None:
        self.profile.disable()
