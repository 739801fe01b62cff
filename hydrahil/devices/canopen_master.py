"""hydrahil's CANopen master: a controller node that drives CANopen devices through ``canopen``.

The master is a :class:`canopen.Network` with one :class:`canopen.RemoteNode` per device
(object dictionary from the shipped EDS, :func:`hydrahil.devices.eds.load_eds`), whose
frames go wherever the present phase routes them:

Configuration (once, before operation; canopen's blocking SDO client)
    NMT reset communication and the boot-up of every device, NMT pre-operational,
    heartbeat producer 0x1017 and consumer 0x1016 on each device, then the device part
    (:class:`MasterProfile`: PDO mapping, modes), then NMT start. It runs over a
    configuration transport (:mod:`hydrahil.devices.config_exchange`): in lockstep a
    synchronous exchange at one instant, in real time a ``can.Notifier`` on the bus.
Operation (Node protocol: ``start``, ``on_frame``, ``on_tick``, ``stop``)
    Every tick sends SYNC (the law's cycle) and, every heartbeat period, the master's
    heartbeat. Until the device is enabled, each tick takes one step of its control-word
    sequence. The TPDOs answering a SYNC are the drive's signals [DBC units]; a complete
    fresh set runs the law, whose commands go out by RPDO. Without a fresh set there is
    no law step and no RPDO: the device's own command timeout then makes it safe.
Phases
    Configuration (boot-up within ``boot_timeout_s``, every SDO answered), then every
    device OPERATIONAL, a first complete set of TPDOs, the device enabled (OPERATION
    ENABLED, ACTIVE): each within :data:`PHASE_TIMEOUT_S` of the one before, else a
    :class:`~hydrahil.errors.BusError` naming the phase and the last thing seen.
Error control
    Heartbeat (0x1017 on the device) or, for a device with only 0x100C/0x100D, node
    guarding: a remote frame on 0x700 + node ID every heartbeat period, its answer
    watched as a heartbeat is; the device's life time is :data:`LIFE_FACTOR` periods.
Reaction
    A device heartbeat missing for longer than the consumer time, a heartbeat that reports
    a state other than OPERATIONAL (a reset device's boot-up too), or an EMCY (any code
    but error reset) is counted and written down (:attr:`CanopenMaster.reactions`); the
    master disables the device (:meth:`MasterProfile.disable`) and sends that fail-safe
    command every cycle from then on, latched until the run ends, and stops the law.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from enum import IntEnum
from functools import partial
from typing import ClassVar, Protocol

import can
import canopen
from canopen.emcy import EmcyError
from canopen.nmt import NMT_STATES
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError

from hydrahil.bus.busload import frame_bits_worst_case
from hydrahil.bus.node import Clock, Send, TickedNode
from hydrahil.controllers.base import ControlLaw
from hydrahil.controllers.references import check_reference_axes
from hydrahil.devices.eds import load_eds
from hydrahil.devices.eds_check import object_of
from hydrahil.drives import Drive
from hydrahil.errors import BusError, ConfigError, EdsError
from hydrahil.metrics.streaming import TrackingAccumulator
from hydrahil.nodes.law_steps import LawStepRecorder
from hydrahil.trace import controller_trace, values_of

HEARTBEAT_COB = 0x700
SDO_REQUEST_COB = 0x600
NMT_OPERATIONAL_STATE = 0x05
#: Heartbeat producer time of the devices and of the master [ms].
HEARTBEAT_MS = 50
#: Consumer time over producer time: a heartbeat is missed after this many periods.
CONSUMER_FACTOR = 2.5
#: Time a device has to send its boot-up after reset communication [s].
BOOT_TIMEOUT_S = 10.0
#: Reactions kept in :attr:`CanopenMaster.reactions` (all are counted).
REACTIONS_KEPT = 20
#: Time each phase of operation has after the one before [s]: every device OPERATIONAL
#: after NMT start, then a first complete set of TPDOs, then the device enabled.
PHASE_TIMEOUT_S = 2.0
PRODUCER_TIME, CONSUMER_TIMES, GUARD_TIME, LIFE_TIME_FACTOR = 0x1017, 0x1016, 0x100C, 0x100D
#: Life time factor 0x100D the master sets on a guarded device: its life time is this many guard times.
LIFE_FACTOR = 3


class MasterProfile(Protocol):
    """The device-specific part of the master (CiA 408 valve, CiA 402 drive, ...).

    Attributes
    ----------
    name : str
        Device kind shown in summaries (``cia408``).
    devices : dict
        The nodes it drives: name -> ``(node ID, object dictionary)``, the object
        dictionary a shipped EDS name (:func:`hydrahil.devices.eds.load_eds`) or a
        :class:`canopen.ObjectDictionary`. The first is the device that is enabled.
    node_classes : dict
        Name -> the ``canopen.RemoteNode`` subclass the master builds for that device
        (e.g. ``canopen.profiles.p402.BaseNode402``); a device not named gets ``RemoteNode``.
    """

    name: str
    devices: dict[str, tuple[int, str | canopen.ObjectDictionary]]
    node_classes: ClassVar[dict[str, type[canopen.RemoteNode]]]

    def configure(self, nodes: dict[str, canopen.RemoteNode]) -> None:
        """Configure the devices by SDO (blocking canopen calls: PDO mapping, modes); pre-operational."""

    def enable_step(self, now: float) -> bool:
        """Send the next control word toward enabled (by RPDO, zero setpoint); True once enabled."""

    def write_commands(self, commands: dict[str, float]) -> None:
        """Send the law's commands [DBC units] by RPDO."""

    def measurements(self) -> dict[str, float] | None:
        """The drive's signals [DBC units] when a fresh complete set of TPDOs arrived since the
        last set returned, else None."""

    def disable(self) -> None:
        """Send the fail-safe command: device disabled, zero setpoint (by RPDO)."""


class MasterState(IntEnum):
    """Phase of the master."""

    CONFIGURING = 0
    ENABLING = 1
    RUNNING = 2
    FAULT = 3


class ConfigTransport(Protocol):
    """How configuration frames travel while canopen's SDO client waits for answers."""

    def open(self, network: canopen.Network) -> Callable[[can.Message], None]:
        """Begin: frames received go to ``network.notify``; returns the send of the phase."""

    def wait(self, done: Callable[[], bool], timeout_s: float) -> bool:
        """Whether ``done()`` holds, waiting up to ``timeout_s`` [s] for frames to arrive."""

    def close(self) -> None:
        """End of the configuration phase."""


class RoutedNetwork(canopen.Network):
    """A :class:`canopen.Network` that hands each frame to :attr:`route` instead of a bus.

    ``route(can.Message)`` is set by the phase (configuration transport, runtime send);
    ``clock()`` stamps the frames [s]. :attr:`last_sent` is the last frame sent.
    """

    def __init__(self, clock: Callable[[], float] = lambda: 0.0):
        super().__init__(bus=None)
        self.route: Callable[[can.Message], None] | None = None
        self.clock = clock
        self.last_sent: can.Message | None = None

    def send_message(self, can_id: int, data: Sequence[int], remote: bool = False) -> None:
        if self.route is None:
            raise BusError("the CANopen master sent a frame before it was started")
        msg = can.Message(arbitration_id=can_id, is_extended_id=can_id > 0x7FF, data=bytes(data),
                          is_remote_frame=remote, timestamp=self.clock())
        self.last_sent = msg
        self.route(msg)


def sdo_failure(exc: Exception, request: can.Message | None) -> BusError:
    """A :class:`BusError` naming the node and object of the failed SDO ``request``."""
    where = "CANopen configuration"
    if request is not None and SDO_REQUEST_COB < request.arbitration_id <= SDO_REQUEST_COB + 127 \
            and len(request.data) >= 4:
        index = request.data[1] | request.data[2] << 8
        where = f"CANopen node {request.arbitration_id - SDO_REQUEST_COB}, SDO 0x{index:04X}:{request.data[3]:02X}"
    kind = "abort" if isinstance(exc, SdoAbortedError) else "failed"
    return BusError(f"{where}: {kind}: {exc}")


class CanopenMaster(LawStepRecorder, TickedNode):
    """A control law driving CANopen devices: a Node for :func:`~hydrahil.runtime.lockstep.drive_nodes`
    and :func:`~hydrahil.runtime.realtime.run_realtime`.

    Parameters
    ----------
    drive : Drive
        The drive whose law runs (signal names and units of its contract).
    profile : MasterProfile
    law : ControlLaw
        Its ``cycle_s`` is the SYNC period [s].
    reference : callable
        r(t) [SI], t from the first signal set after the device is enabled [s].
    transport : ConfigTransport, optional
        Configuration transport used by :meth:`start` when :meth:`configure` was not called.
    master_node_id : int
        Node ID of the master's heartbeat (consumed by the devices, 0x1016).
    heartbeat_ms : int
        Heartbeat producer time of devices and master [ms]; consumer time
        ``CONSUMER_FACTOR`` times that.
    record : bool
        Keep :attr:`trace` (one row per law step); :attr:`tracking` is kept either way.

    Attributes
    ----------
    trace : LabelledTrace
        As :class:`~hydrahil.nodes.controller_node.ControllerNode`'s: time since the reference
        started [s], reference and measured value of each tracked signal, commands [DBC units].
    enabled_at : float or None
        When the device reported itself enabled [s since start].
    reactions : list of (float, str)
        Time [s since start] and text of each reaction to a missed heartbeat or an EMCY (the first
        :data:`REACTIONS_KEPT`).
    """

    def __init__(self, drive: Drive, profile: MasterProfile, law: ControlLaw, reference: Callable[[float], float],
                 transport: ConfigTransport | None = None, master_node_id: int = 1, heartbeat_ms: int = HEARTBEAT_MS,
                 record: bool = True, boot_timeout_s: float = BOOT_TIMEOUT_S, error_control: str = "auto",
                 phase_timeout_s: float = PHASE_TIMEOUT_S) -> None:
        self.drive = drive
        self.profile = profile
        self.law = law
        self.reference = reference
        self.transport = transport
        self.period_s = law.cycle_s
        self.master_node_id = master_node_id
        self.heartbeat_ms = heartbeat_ms
        self.consumer_s = CONSUMER_FACTOR * heartbeat_ms * 1e-3
        self.boot_timeout_s = boot_timeout_s
        self.phase_timeout_s = phase_timeout_s
        #: When the next heartbeat (and guard request) is due [s]: on time, however late the ticks come.
        self._heartbeat_due: float | None = None
        self.network = RoutedNetwork(self._now)
        self.nodes: dict[str, canopen.RemoteNode] = {}
        #: Node ID of each device by name.
        self.node_ids: dict[str, int] = {name: node_id for name, (node_id, _) in profile.devices.items()}
        for name, (node_id, od) in profile.devices.items():
            if isinstance(od, str):
                od = load_eds(od, node_id)
            node_class = profile.node_classes.get(name, canopen.RemoteNode)
            node = self.network.add_node(node_class(node_id, od))
            node.emcy.add_callback(partial(self._on_emcy, name))
            self.network.subscribe(HEARTBEAT_COB + node_id, self._on_heartbeat)
            self.nodes[name] = node
        ids = list(self.node_ids.values())
        if master_node_id in ids or len(set(ids)) != len(ids):
            raise ConfigError(f"CANopen node IDs must differ: devices {ids}, master {master_node_id}")
        #: How each device is watched: ``"heartbeat"`` or ``"guarding"``, by node ID.
        #: (``error_control`` is for the enabled device, the first; the others take ``auto``).
        self.error_control = {self.node_ids[name]: error_control_of(node.object_dictionary,
                                                                    error_control if k == 0 else "auto", name,
                                                                    self.node_ids[name])
                              for k, (name, node) in enumerate(self.nodes.items())}
        self.nmt_heard: dict[int, tuple[float, int]] = {}
        self.first_set_at: float | None = None
        self.phase_reached: dict[str, float] = {}
        self.state = MasterState.CONFIGURING
        self.configured = False
        self.booted: set[int] = set()
        self.last_heartbeat: dict[int, float] = {}
        self.silent: set[int] = set()
        self.operational: set[int] = set()
        self.left_operational: set[int] = set()
        self.heartbeat_misses = 0
        self.emcy_received = 0
        self.emcy_resets = 0
        self.fault_reactions = 0
        self.reactions: list[tuple[float, str]] = []
        self.fault: str | None = None
        self.steps = self.syncs = self.ticks = self.law_errors = 0
        self.frames_sent = self.bits_sent = self.send_errors = self.overruns = 0
        self.enabled_at: float | None = None
        self.t_ref0: float | None = None
        self.t0 = 0.0
        self.clock: Callable[[], float] | None = None
        self._frame_now = 0.0
        self.record = record
        tracked = drive.tracked_signals()
        check_reference_axes(reference, tracked)
        units = {c.name: c.unit for c in drive.contract}
        commands = [c.name for c in drive.contract if c.sender == "controller"]
        self.zero_command = {name: 0.0 for name in commands}
        self.trace = controller_trace({n: units[n] for n in tracked}, {n: units[n] for n in commands})
        self.tracking = TrackingAccumulator(len(tracked), drive.position_bounds)
        self._tracked_values = values_of(tracked)
        self._command_values = values_of(commands)

    # -- configuration ----------------------------------------------------------------

    def configure(self, transport: ConfigTransport) -> None:
        """Configure every device over ``transport`` and start them (NMT operational).

        Raises
        ------
        BusError
            A device sent no boot-up, or refused or did not answer an SDO request.
        """
        self.network.route = transport.open(self.network)
        try:
            self.booted.clear()  # boot-ups from now on only
            for node in self.nodes.values():
                node.nmt.state = "RESET COMMUNICATION"
            ids = set(self.node_ids.values())
            if not transport.wait(lambda: ids <= self.booted, self.boot_timeout_s):
                missing = ", ".join(str(i) for i in sorted(ids - self.booted))
                raise BusError(f"no boot-up from CANopen node {missing} within {self.boot_timeout_s:g} s "
                               "after reset communication")
            for node in self.nodes.values():
                node.nmt.state = "PRE-OPERATIONAL"
                self._configure_error_control(node)
            self.profile.configure(dict(self.nodes))
            for node in self.nodes.values():
                node.nmt.state = "OPERATIONAL"
        except (SdoAbortedError, SdoCommunicationError) as exc:
            raise sdo_failure(exc, self.network.last_sent) from None
        finally:
            transport.close()
        self.configured = True
        self.state = MasterState.ENABLING

    def _configure_error_control(self, node: canopen.RemoteNode) -> None:
        """Heartbeat producer time 0x1017, or guard time 0x100C and life time factor 0x100D;
        and where the device has one, heartbeat consumer 0x1016 sub 1 watching the master."""
        if self.error_control.get(node.id or 0) == "heartbeat":
            node.sdo[PRODUCER_TIME].raw = self.heartbeat_ms
        else:
            node.sdo[GUARD_TIME].raw = self.heartbeat_ms
            node.sdo[LIFE_TIME_FACTOR].raw = LIFE_FACTOR
        consumer = object_of(node.object_dictionary, CONSUMER_TIMES, 1)
        entry = self.master_node_id << 16 | math.ceil(self.consumer_s * 1e3)
        if consumer is not None and (consumer.max is None or entry <= consumer.max):   # else it cannot watch us
            node.sdo[CONSUMER_TIMES][1].raw = entry

    # -- Node protocol ----------------------------------------------------------------

    def _now(self) -> float:
        return self.clock() if self.clock is not None else self._frame_now

    def start(self, now: float, send: Send, clock: Clock | None = None) -> None:
        """Begin operation at ``now`` [s] sending through ``send``; configures first if not yet done."""
        self.t0 = now
        self.clock = clock or (lambda: now)
        self._frame_now = now
        if not self.configured:
            if self.transport is None:
                raise ConfigError("the CANopen master needs a configuration transport")
            self.configure(self.transport)
        self.network.route = self._counted(send)
        self.last_heartbeat = {node_id: now for node_id in self.node_ids.values()}  # supervision from now on

    def _counted(self, send: Send) -> Send:
        def counted(msg: can.Message) -> None:
            self.frames_sent += 1
            self.bits_sent += frame_bits_worst_case(len(msg.data), msg.is_extended_id, False)
            try:
                send(msg)
            except can.CanError as exc:
                self.on_send_error(exc)
        return counted

    def on_frame(self, msg: can.Message, now: float) -> None:
        if msg.is_error_frame or msg.is_remote_frame:
            return
        self._frame_now = now
        self.network.notify(msg.arbitration_id, msg.data, now)
        signals = self.profile.measurements()
        if signals is not None and self.first_set_at is None:
            self.first_set_at = now
        if signals is not None and self.state is MasterState.RUNNING:
            self._control(signals, now)

    def on_tick(self, now: float) -> None:
        self._frame_now = now
        self._supervise(now)
        self._check_phases(now)
        if self.state is MasterState.ENABLING:
            if self.profile.enable_step(now):
                self.state = MasterState.RUNNING
                self.enabled_at = now - self.t0
        elif self.state is MasterState.FAULT:
            self.profile.disable()
        self.network.sync.transmit()
        self.syncs += 1
        if self._heartbeat_due is None or now >= self._heartbeat_due - self.period_s / 2:
            period = max(self.heartbeat_ms * 1e-3, self.period_s)
            due = now if self._heartbeat_due is None else self._heartbeat_due
            self._heartbeat_due = due + period if due + period > now else now + period   # a stalled loop skips
            self.network.send_message(HEARTBEAT_COB + self.master_node_id, [NMT_OPERATIONAL_STATE])
            for node_id, watch in self.error_control.items():
                if watch == "guarding":
                    self.network.send_message(HEARTBEAT_COB + node_id, [], remote=True)
        self.ticks += 1

    def stop(self, now: float) -> None:
        """End of the run: the device is disabled."""
        if self.configured and self.network.route is not None:
            self.profile.disable()

    def on_send_error(self, exc: Exception) -> None:
        """A frame could not be sent: counted, not fatal."""
        self.send_errors += 1

    # -- law ------------------------------------------------------------------------------

    def _control(self, signals: dict[str, float], now: float) -> None:
        if self.t_ref0 is None:
            self.t_ref0 = now
        t = now - self.t_ref0
        r = self.reference(t)
        commands = self.law.step(signals, r)
        if not all(math.isfinite(commands.get(name, math.nan)) for name in self.zero_command):
            self.law_errors += 1
            commands = self.zero_command
        self.profile.write_commands(commands)
        self.steps += 1
        self.record_step(t, r, signals, commands)

    def trace_signals(self) -> tuple[str, ...]:
        """Signals recorded with every law step, one per axis."""
        return self.drive.tracked_signals()

    # -- supervision ----------------------------------------------------------------------

    def _on_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        node_id = can_id - HEARTBEAT_COB
        state = data[0] & 0x7F if data else None   # bit 7: the toggle bit of a guard answer
        if state is not None:
            self.nmt_heard[node_id] = (self._frame_now, state)
        if state == 0:
            self.booted.add(node_id)
        if node_id not in self.last_heartbeat:  # not in operation yet
            return
        now = self._frame_now
        self.last_heartbeat[node_id] = now
        self.silent.discard(node_id)
        if state == NMT_OPERATIONAL_STATE:
            self.operational.add(node_id)
        elif node_id not in self.left_operational and (node_id in self.operational
                                                       or now - self.t0 > self.consumer_s):
            # a heartbeat sent before NMT start may still arrive just after it
            self.left_operational.add(node_id)
            self.react(f"node {node_id} is not OPERATIONAL: NMT state "
                       f"{NMT_STATES.get(state, state) if state is not None else 'missing'}")

    def _on_emcy(self, name: str, entry: EmcyError) -> None:
        if entry.code & 0xFF00 == 0:
            self.emcy_resets += 1
            return
        self.emcy_received += 1
        if self.configured:
            self.react(f"EMCY 0x{entry.code:04X} from {name} (node {self.node_ids[name]}): {entry.get_desc()}")

    def _supervise(self, now: float) -> None:
        for node_id, last in self.last_heartbeat.items():
            if node_id not in self.silent and now - last > self.consumer_s:
                self.silent.add(node_id)
                self.heartbeat_misses += 1
                self.react(f"heartbeat of node {node_id} missed ({(now - last) * 1e3:.0f} ms, "
                           f"consumer time {self.consumer_s * 1e3:g} ms)")

    def _phases(self) -> list[tuple[str, bool]]:
        """The phases of operation in order, and whether each has been reached."""
        enabled = getattr(self.profile, "enabled_state", "enabled")
        return [("OPERATIONAL", set(self.node_ids.values()) <= self.operational),
                ("first complete set of TPDOs", self.first_set_at is not None),
                (enabled, self.enabled_at is not None)]

    def _check_phases(self, now: float) -> None:
        """Each phase within :attr:`phase_timeout_s` of the one before; else a :class:`BusError`."""
        since, previous = self.t0, "NMT start"
        for phase, reached in self._phases():
            if phase in self.phase_reached:
                since, previous = self.phase_reached[phase], phase
                continue
            if reached:
                self.phase_reached[phase] = now
                since, previous = now, phase
                continue
            if now - since > self.phase_timeout_s:
                if self.configured and self.network.route is not None:
                    self.profile.disable()
                raise BusError(f"CANopen phase {phase}: not reached within {self.phase_timeout_s:g} s of "
                               f"{previous}; last seen: {self.last_seen(phase)}")
            return

    def last_seen(self, phase: str) -> str:
        """The last thing heard that bears on ``phase``: NMT states, or the device's own account."""
        if phase == "OPERATIONAL":
            heard = []
            for name, node_id in self.node_ids.items():
                if node_id not in self.nmt_heard:
                    heard.append(f"{name} (node {node_id}) nothing")
                    continue
                at, state = self.nmt_heard[node_id]
                when = f"at {at - self.t0:.3f} s" if at >= self.t0 else "before NMT start"
                heard.append(f"{name} (node {node_id}) {NMT_STATES.get(state, f'state 0x{state:02X}')} {when}")
            return ", ".join(heard)
        seen = getattr(self.profile, "last_seen", None)
        return seen() if seen is not None else "no complete set of TPDOs"

    def react(self, reason: str) -> None:
        """Fail-safe: count and write down ``reason``, disable the device, stop the law."""
        self.fault_reactions += 1
        if len(self.reactions) < REACTIONS_KEPT:
            self.reactions.append((self._now() - self.t0, reason))
        if self.fault is None:
            self.fault = reason
        self.state = MasterState.FAULT
        self.profile.disable()

    # -- report ---------------------------------------------------------------------------

    def pdo_layout(self) -> list[str]:
        """The enabled PDOs of every device: direction, COB-ID, transmission type, mapped objects."""
        lines = []
        for name, node in self.nodes.items():
            for kind, maps in (("RPDO", node.rpdo.map), ("TPDO", node.tpdo.map)):
                for number, pdo in (maps or {}).items():
                    if not pdo.enabled or pdo.cob_id is None:
                        continue
                    objects = ", ".join(f"0x{v.index:04X}:{v.subindex:02X}" for v in pdo.map)
                    lines.append(f"{name} {kind}{number} 0x{pdo.cob_id:03X} type {pdo.trans_type}: {objects}")
        return lines

    def summary(self) -> dict:
        """Counts and states of the run: SYNC, law steps, heartbeat misses, EMCY, reactions."""
        return {"role": "canopen-master", "device": self.profile.name, "law": self.law.name,
                "reference": getattr(self.reference, "text", str(self.reference)),
                "state": self.state.name.lower(), "nodes": dict(self.node_ids),
                "master_node_id": self.master_node_id, "sync_period_ms": self.period_s * 1e3,
                "heartbeat_ms": self.heartbeat_ms, "consumer_ms": self.consumer_s * 1e3,
                "error_control": {str(node_id): watch for node_id, watch in self.error_control.items()},
                "syncs_sent": self.syncs, "law_steps": self.steps, "law_errors": self.law_errors,
                "enabled_at_s": self.enabled_at, "frames_sent": self.frames_sent, "send_errors": self.send_errors,
                "heartbeat_misses": self.heartbeat_misses, "emcy_received": self.emcy_received,
                "emcy_resets": self.emcy_resets, "fault_reactions": self.fault_reactions, "fault": self.fault,
                "reactions": [f"{t:.4f} s: {text}" for t, text in self.reactions],
                "pdo_layout": self.pdo_layout()}


def error_control_of(od: canopen.ObjectDictionary, wanted: str, name: str, node_id: int) -> str:
    """How the master watches a device of object dictionary ``od``: ``"heartbeat"`` or ``"guarding"``.

    ``wanted``: ``"auto"`` (heartbeat where the device has 0x1017, else node guarding),
    ``"heartbeat"`` or ``"guarding"``.

    Raises
    ------
    EdsError
        The device has not what ``wanted`` needs (0x1017; 0x100C and 0x100D).
    """
    heartbeat, guarding = PRODUCER_TIME in od, GUARD_TIME in od and LIFE_TIME_FACTOR in od
    if wanted == "auto":
        wanted = "heartbeat" if heartbeat or not guarding else "guarding"
    if wanted == "heartbeat" and not heartbeat:
        raise EdsError(f"{name} (node {node_id}) has no 0x1017 (producer heartbeat time)"
                       + ("; give --error-control guarding" if guarding else " and no node guarding (0x100C, 0x100D)"))
    if wanted == "guarding" and not guarding:
        absent = " and ".join(f"0x{i:04X}" for i in (GUARD_TIME, LIFE_TIME_FACTOR) if i not in od)
        raise EdsError(f"{name} (node {node_id}) has no {absent} for node guarding")
    return wanted
