"""One run described once: drive, nodes, link, bus, faults, recorders and their checked ranges.

A :class:`RunSpec` holds plain values only. It is checked when made (every number
against its :data:`RANGES` entry, the law's options against the law class, the trace
against :data:`TRACE_TICKS_LIMIT`) so that a bad value is refused before any run, and
it builds everything a run needs: the plant and controller nodes, the modelled link
(:class:`LinkSpec`), the python-can bus (:class:`BusSpec`), the fault session, the
frame recorder and the host tuning (:class:`HostSpec`). The command line makes one
per run; :class:`hydrahil.testing.PlantUnderTest` makes one too.
"""
from __future__ import annotations

import math
import sys
from collections.abc import Iterator, Mapping, Sequence
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass, field, fields, replace
from functools import cached_property
from typing import TYPE_CHECKING, Any, TypeVar

import can
from can.io.generic import MessageWriter

from hydrahil.bus.link import BITRATE_RANGE, TX_QUEUE_DEPTH, CanLink
from hydrahil.drives import Drive, get_drive
from hydrahil.errors import ConfigError, HydrahilError
from hydrahil.nodes.controller_node import TRIGGERS
from hydrahil.runtime.realtime import SPIN_S

if TYPE_CHECKING:
    from hydrahil.bus.j1939 import ClaimingNode
    from hydrahil.controllers.base import ControlLaw
    from hydrahil.controllers.reference_base import Reference
    from hydrahil.faults import FaultSession
    from hydrahil.faults.spec import FaultSpec
    from hydrahil.matrix.binding import BoundMatrix
    from hydrahil.nodes.controller_node import ControllerNode
    from hydrahil.nodes.plant_node import PlantNode
    from hydrahil.stimulus import Stimulus

_Value = TypeVar("_Value")

CLOCKS = ("realtime", "virtual")
#: How the drive speaks on the bus: hydrahil's own CAN matrix, or as CANopen devices.
DEVICES = ("native", "cia408", "cia402")
#: The drives each CANopen device kind emulates, and its default node ID.
CANOPEN_MODELS = {"cia408": ("valve-cylinder", "eha"), "cia402": ("pump-cylinder",)}
CANOPEN_NODE_IDS = {"cia408": 16, "cia402": 32}
#: How hydrahil's CANopen master watches its devices (:class:`~hydrahil.devices.canopen_master.CanopenMaster`).
ERROR_CONTROLS = ("auto", "heartbeat", "guarding")
#: The shipped EDS files of each device kind (:mod:`hydrahil.devices.eds`): the device, then its encoder.
CANOPEN_EDS = {"cia408": ("cia408_valve", "cia406_encoder"), "cia402": ("cia402_drive", "cia406_encoder")}
#: Ticks a traced node may record in one run (a trace row costs a few hundred bytes).
TRACE_TICKS_LIMIT = 1_000_000
#: Shortest controller cycle [s]: a traced run of it lasts at most ``TRACE_TICKS_LIMIT`` of these.
SHORTEST_CYCLE_S = 0.5e-3


@dataclass(frozen=True)
class Range:
    """Allowed values of one number: ``low <= value <= high`` (``low`` excluded when ``open_low``).

    ``unit`` is the SI unit the range is given in; ``integer`` asks for a whole number.
    """

    low: float
    high: float
    unit: str = ""
    integer: bool = False
    open_low: bool = False

    def text(self, scale: float = 1.0, unit: str | None = None) -> str:
        """The range in a unit ``scale`` SI units large, e.g. ``"0.5..100 ms"``."""
        unit = self.unit if unit is None else unit
        low, high = (_shown(v / scale) for v in (self.low, self.high))
        span = f"> {low} and <= {high}" if self.open_low else f"{low}..{high}"
        return f"{span} {unit}".strip()

    def contains(self, value: object) -> bool:
        """Whether ``value`` (SI) is allowed."""
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return False
        if self.integer and value != int(value):
            return False
        above = value > self.low if self.open_low else value >= self.low
        return above and value <= self.high

    def check(self, name: str, value: _Value, scale: float = 1.0, unit: str | None = None) -> _Value:
        """``value`` (SI) if allowed, else a :class:`ConfigError` naming ``name`` and the range."""
        if not self.contains(value):
            shown: object = value   # as given: 128, not 128.0
            if isinstance(value, (int, float)) and not isinstance(value, bool) and scale != 1.0:
                shown = value / scale
            raise ConfigError(f"{name} must be {self.text(scale, unit)}, got {shown!r}")
        return value


def implied_model(device: str) -> str:
    """The drive a run of ``device`` emulates when no model is named: the first of
    :data:`CANOPEN_MODELS` (pump-cylinder for cia402), else valve-cylinder."""
    return CANOPEN_MODELS.get(device, ("valve-cylinder",))[0]


def _shown(value: float) -> str:
    return str(int(value)) if math.isfinite(value) and value == int(value) and abs(value) < 1e10 else f"{value:g}"


#: Range of every number of a run, in SI units (``RunSpec`` field or option name -> range).
RANGES = {
    "duration_s": Range(0.0, 7 * 86400.0, "s", open_low=True),
    "cycle_s": Range(SHORTEST_CYCLE_S, 0.1, "s"),
    "timeout_cycles": Range(1, 1_000_000, integer=True),
    "stale_cycles": Range(1, 1_000_000, integer=True),
    "spin_s": Range(0.0, 1e-3, "s"),
    "echo_count": Range(1, 100_000, integer=True),
    "bitrate": Range(*BITRATE_RANGE, "bit/s", integer=True),
    "bus_bitrate": Range(5_000, 1_000_000, "bit/s", integer=True),        # classic CAN, as controllers offer
    "bus_data_bitrate": Range(5_000, 16_000_000, "bit/s", integer=True),  # CAN FD's data phase
    "seed": Range(0, 2**32 - 1, integer=True),
    "latency_s": Range(0.0, 1.0, "s"),
    "jitter_s": Range(0.0, 1.0, "s"),
    "drop": Range(0.0, 1.0),
    "corrupt": Range(0.0, 1.0),
    "param": Range(-1e12, 1e12),
    "rt_priority": Range(1, 99, integer=True),
    "cpu": Range(0, 1023, integer=True),
    "timer_slack_ns": Range(1, 1e9, "ns", integer=True),
    "resolution": Range(0.0, 1000.0, open_low=True),
    "count": Range(1, 100_000, integer=True),
    # a lockstep run of a study, sweep or search: its trace fits at every cycle
    "study_duration_s": Range(0.0, TRACE_TICKS_LIMIT * SHORTEST_CYCLE_S, "s", open_low=True),
    "workers": Range(1, 256, integer=True),
    "node_id": Range(1, 127, integer=True),
    "heartbeat_s": Range(1e-3, 65.535, "s"),
    "phase_timeout_s": Range(0.1, 600.0, "s"),
    "boot_timeout_s": Range(0.1, 600.0, "s"),
    "stream_rate_hz": Range(0.0, 1000.0, "Hz", open_low=True),   # --stream's samples per second and node
}


def x0_range(drive: Drive) -> Range:
    """Allowed initial position of ``drive``: the range its first tracked signal travels in the DBC."""
    name = drive.tracked_signals()[0]
    contract = next(c for c in drive.contract if c.name == name)
    low = -math.inf if contract.minimum is None else contract.minimum
    high = math.inf if contract.maximum is None else contract.maximum
    return Range(low, high, contract.unit)


@dataclass(frozen=True)
class LinkSpec:
    """The modelled CAN link of a lockstep run (see :class:`~hydrahil.bus.link.CanLink`).

    ``bitrate`` [bit/s] (None: an ideal link), ``seed`` of jitter, drops and corruption,
    ``latency_s`` and ``jitter_s`` [s], ``drop`` and ``corrupt`` probabilities, and
    ``tx_queue_depth`` frames per transmit queue (bounded as a SocketCAN device's
    ``txqueuelen``, so a flood cannot queue without limit).
    """

    bitrate: int | None = 1_000_000
    seed: int = 0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    drop: float = 0.0
    corrupt: float = 0.0
    tx_queue_depth: int | None = TX_QUEUE_DEPTH

    def __post_init__(self):
        if self.bitrate is not None:
            RANGES["bitrate"].check("link bit rate", self.bitrate)
        for name in ("seed", "latency_s", "jitter_s", "drop", "corrupt"):
            RANGES[name].check(name, getattr(self, name))

    def build(self) -> CanLink:
        """A fresh link."""
        return CanLink(self.bitrate, seed=self.seed, latency_s=self.latency_s, jitter_s=self.jitter_s,
                       drop=self.drop, corrupt=self.corrupt, tx_queue_depth=self.tx_queue_depth)


@dataclass(frozen=True)
class BusSpec:
    """A python-can bus; unset values fall back to python-can's config file and ``CAN_*`` variables.

    ``options`` are further ``can.Bus`` keywords (``fd``, ``data_bitrate``, ``timing``, ...).
    """

    interface: str | None = None
    channel: str | int | None = None
    bitrate: int | None = None
    options: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.bitrate is not None:
            RANGES["bus_bitrate"].check("bus bit rate", self.bitrate)
        if self.options.get("data_bitrate") is not None:
            RANGES["bus_data_bitrate"].check("bus data bit rate", self.options["data_bitrate"])

    def open(self) -> can.BusABC:
        """Open the bus (a :class:`~hydrahil.errors.BusError` when it cannot be)."""
        from hydrahil.bus.transport import open_bus
        return open_bus(self.interface, self.channel, self.bitrate, **self.options)


@dataclass(frozen=True)
class HostSpec:
    """Host tuning of a real-time node (see :func:`hydrahil.runtime.host.prepare_realtime`)."""

    gc_freeze: bool = True
    rt_priority: int | None = None
    cpu: int | None = None
    timer_slack_ns: int | None = None

    def __post_init__(self):
        for name in ("rt_priority", "cpu", "timer_slack_ns"):
            if getattr(self, name) is not None:
                RANGES[name].check(name, getattr(self, name))

    def prepare(self) -> dict:
        """Apply the tunings; those in effect (:meth:`applied` undoes them after a block)."""
        from hydrahil.runtime.host import prepare_realtime
        return prepare_realtime(self.gc_freeze, self.rt_priority, self.cpu, self.timer_slack_ns)

    @contextmanager
    def applied(self) -> Iterator[dict]:
        """The tunings applied for the ``with`` block (yields those in effect), then undone: the
        collector, scheduler, affinity and timer slack as they were before."""
        from hydrahil.runtime.host import release_realtime
        tuning = self.prepare()
        try:
            yield tuning
        finally:
            release_realtime(tuning)


@dataclass(frozen=True)
class RunSpec:
    """Everything one run is made of, checked when made (a :class:`ConfigError` for a bad value).

    Attributes
    ----------
    model : str or None
        Drive name (:data:`hydrahil.drives.DRIVES`); None: the one :attr:`device` implies
        (:data:`CANOPEN_MODELS`: pump-cylinder for cia402), else valve-cylinder.
    dbc : str or None
        CAN matrix instead of the drive's own.
    resolution : float
        Factor on every physical signal's resolution of the matrix (1: as in the DBC; a
        :func:`~hydrahil.matrix.variants.matrix_variant` otherwise, for what-if studies).
    duration_s : float or None
        Run time [s]; None: until stopped (real time only).
    params : dict
        Plant parameter overrides (SI).
    x0 : float
        Initial position of the plant [unit of the drive's first tracked signal].
    timeout_cycles : int
        Command cycles without a valid command before the plant's fail-safe.
    law : str or None
        Control law (None: the drive's default).
    gains : str or None
        Printed gain set of the law (one of its class's ``printed_gain_sets``).
    law_settings : dict
        Gains and options of the law by name, applied when the law is made: keyword options
        of its class (fsmc's ``lam``, ``eps``, ``k``; ``delay_cycles``) or gains it holds, e.g.
        robust-pi-printed's ``K1`` [m/m, m s/m, m/Pa] and ``K2`` [1/s] in place of a printed
        set (a gain search's candidate).
    reference : str, Reference or None
        Reference of the controller (``step:0.1``, ``A|B`` per axis, ..., or a made
        :class:`~hydrahil.controllers.reference_base.Reference`); None: the drive's default.
    trigger : {"event", "cycle"}
    cycle_s : float or None
        Controller cycle [s] (None: the command message's ``GenMsgCycleTime``).
    stale_cycles : int
        Sensor cycles without valid data before the controller's zero command.
    faults : tuple of FaultSpec
        Faults to inject (checked by :func:`hydrahil.faults.parse_fault`).
    clock : {"realtime", "virtual"}
        Wall clock, or lockstep on :attr:`link`.
    link : LinkSpec
        The modelled link of a virtual-clock run.
    bus : BusSpec
        The python-can bus of a real-time node.
    host : HostSpec
        Host tuning of a real-time node, applied by :meth:`HostSpec.prepare` (the
        ``plant`` and ``controller`` commands do; a node in a shared process does not).
    spin_s : float
        Busy-wait before each deadline of a real-time node [s].
    log : str or None
        Record every frame to this python-can log file.
    record : bool
        Keep the nodes' traces (for tracking metrics and plots).
    echo_count : int
        Round trips of the raw python-can echo measured next to a real-time demo.
    latency_from : str or None
        Recording whose sensor-to-command latencies delay the controller in lockstep.
    binding : str or None
        Binding file mapping the model's signals onto any DBC (:mod:`hydrahil.matrix.binding`);
        its DBC is :attr:`dbc` or the one the file names.
    device : {"native", "cia408", "cia402"}
        ``native``: hydrahil's CAN matrix; ``cia408``: the valve-cylinder as a CiA 408 valve
        and a CiA 406 encoder, driven by hydrahil's CANopen master; ``cia402``: the
        pump-cylinder's servo motor as a CiA 402 drive and its encoder.
    node_id : int or None
        CANopen node ID of the device (None: 16 for cia408, 32 for cia402).
    encoder_node_id : int or None
        CANopen node ID of the position encoder (None: :attr:`node_id` + 1).
    master_node_id : int
        CANopen node ID of the master's heartbeat.
    heartbeat_s : float
        Heartbeat producer time of the CANopen devices and the master [s] (whole ms); each
        side misses a heartbeat after 2.5 times that.
    eds, encoder_eds : str or None
        The valve's and its encoder's own EDS files for hydrahil's master (``device`` cia408;
        None: the shipped ones), checked by the master before any frame; with ``device``
        cia402 the emulated drive's too (:func:`hydrahil.devices.cia402.drive_od`).
    error_control : str
        How the master watches the devices: ``heartbeat``, ``guarding`` (node guarding) or
        ``auto`` (heartbeat where a device has 0x1017, else guarding).
    phase_timeout_s : float
        Time the master gives each phase of operation after the one before [s].
    boot_timeout_s : float
        Time the master waits for every device's boot-up after its reset communication [s].
    rest_bus : str or None
        Send the DBC's other messages from a rest bus (:mod:`hydrahil.restbus`): this DBC,
        or ``""`` for the binding's ``[rest_bus]`` DBC, else the run's own; None: only when
        the binding has a ``[rest_bus]`` table.
    rest_bus_faults : tuple of (str, str)
        (rest-bus node, fault as ``--fault`` writes it) beside the binding's ``[rest_bus.faults]``.
    fmu : str or None
        An FMU as the plant (:mod:`hydrahil.plants.fmu`), bound by the binding's ``[fmu]`` table;
        None: the table's ``file``, else the drive's own plant. :attr:`params` then set the
        FMU's parameters by name.
    fmu_solver : {"rk4", "cvode"}
        Integrator of a model-exchange FMU.
    fmu_start : SavedStart or None
        The saved initialised FMU state the plant starts from (:mod:`hydrahil.plants.fmu.start`,
        a sweep's); None: the plant initialises its FMU.
    stimulus : Stimulus or None
        Plant inputs and parameters set at the plant's ticks (its faults and reference are
        already in :attr:`faults` and :attr:`reference`).
    """

    model: str | None = None
    dbc: str | None = None
    resolution: float = 1.0
    duration_s: float | None = 10.0
    params: dict = field(default_factory=dict)
    x0: float = 0.0
    timeout_cycles: int = 3
    law: str | None = None
    gains: str | None = None
    law_settings: dict = field(default_factory=dict)
    reference: str | Reference | None = None
    trigger: str = "event"
    cycle_s: float | None = None
    stale_cycles: int = 3
    faults: tuple = ()
    clock: str = "realtime"
    link: LinkSpec = field(default_factory=LinkSpec)
    bus: BusSpec = field(default_factory=BusSpec)
    host: HostSpec = field(default_factory=HostSpec)
    spin_s: float = SPIN_S
    log: str | None = None
    record: bool = True
    echo_count: int = 1000
    latency_from: str | None = None
    binding: str | None = None
    device: str = "native"
    node_id: int | None = None
    encoder_node_id: int | None = None
    master_node_id: int = 1
    heartbeat_s: float = 0.05
    eds: str | None = None
    encoder_eds: str | None = None
    error_control: str = "auto"
    phase_timeout_s: float = 2.0
    boot_timeout_s: float = 10.0
    rest_bus: str | None = None
    rest_bus_faults: tuple = ()
    fmu: str | None = None
    fmu_solver: str = "rk4"
    fmu_start: Any = None
    stimulus: Stimulus | None = None

    def __post_init__(self):
        if self.model is None:
            object.__setattr__(self, "model", implied_model(self.device))
        drive = get_drive(self.model)
        for name in ("timeout_cycles", "stale_cycles", "spin_s", "echo_count", "resolution"):
            RANGES[name].check(name, getattr(self, name))
        for name in ("duration_s", "cycle_s"):
            if getattr(self, name) is not None:
                RANGES[name].check(name, getattr(self, name))
        if self.duration_s is None and self.clock == "virtual":
            raise ConfigError("a virtual-clock run needs a duration")
        x0_range(drive).check("x0", self.x0)
        for name, value in self.params.items():
            RANGES["param"].check(f"parameter {name}", value)
        if self.clock not in CLOCKS:
            raise ConfigError(f"clock must be one of {', '.join(CLOCKS)}, got {self.clock!r}")
        if self.trigger not in TRIGGERS:
            raise ConfigError(f"trigger must be one of {', '.join(TRIGGERS)}, got {self.trigger!r}")
        self._check_law_options(drive)
        self._check_device()
        if self.binding is not None:
            self.codec  # noqa: B018 (a binding that does not fit its DBC is refused now)
        self._check_fmu()

    def __getstate__(self) -> dict:
        """The fields only: what is made from them and cached (the matrix with its generated
        packing functions, the FMU's maker) is made again where the spec is unpickled."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def _check_fmu(self) -> None:
        if self.fmu is not None and (self.binding is None or self.codec.fmu is None):
            raise ConfigError("--fmu runs an FMU as the plant through a binding's [fmu] table (inputs, outputs): "
                              "give --binding B.toml with one")
        if self.uses_fmu:
            if self.device != "native":
                raise ConfigError(f"an FMU plant speaks the native matrix of its binding, not device {self.device}")
            if self.x0 != 0.0:
                raise ConfigError("--x0 places a native plant; an FMU starts from its own start values "
                                  "(set them in the binding's [fmu] start table)")
            self.fmu_plant_maker  # noqa: B018 (an FMU that does not fit its binding is refused now)

    @property
    def uses_fmu(self) -> bool:
        """Whether the plant is an FMU (:attr:`fmu`, or the binding's ``[fmu]`` table)."""
        return self.binding is not None and self.codec.fmu is not None

    @cached_property
    def fmu_plant_maker(self):
        """Maker of fresh FMU plants, the FMU checked against the binding when first asked (FMPy's
        validation problems each a ``warning:`` line on stderr)."""
        from hydrahil.plants.fmu import fmu_plant_maker
        table = self.codec.fmu
        path = self.fmu or table.file
        if path is None:
            raise ConfigError(f"binding {self.binding}: [fmu] names no file; give --fmu FILE.fmu")
        return fmu_plant_maker(path, table, self.drive.contract, self.codec.signals, dict(self.params),
                               self.fmu_solver, warn=lambda line: print(f"warning: {line}", file=sys.stderr),
                               start=self.fmu_start)

    def make_plant(self):
        """A fresh plant: the FMU (its step times in a histogram), else the drive's own with :attr:`params`."""
        if self.uses_fmu:
            from hydrahil.metrics.streaming import DurationHistogram
            return self.fmu_plant_maker(DurationHistogram())
        return self.drive.make_plant(params=dict(self.params), x0=self.x0)

    def _check_device(self) -> None:
        if self.device not in DEVICES:
            raise ConfigError(f"device must be one of {', '.join(DEVICES)}, got {self.device!r}")
        for name in ("eds", "encoder_eds"):
            if getattr(self, name) is not None and self.device == "native":
                raise ConfigError(f"--{name.replace('_', '-')} describes a CANopen device or its encoder: "
                                  f"give --device {' or '.join(CANOPEN_MODELS)}")
        if self.error_control not in ERROR_CONTROLS:
            raise ConfigError(f"error control must be one of {', '.join(ERROR_CONTROLS)}, got {self.error_control!r}")
        if self.device == "native":
            for name in ("node_id", "encoder_node_id"):
                if getattr(self, name) is not None:
                    raise ConfigError(f"--{name.replace('_', '-')} is for a CANopen device (--device "
                                      f"{' or '.join(CANOPEN_MODELS)}), not the native matrix")
            return
        if self.model not in CANOPEN_MODELS[self.device]:
            raise ConfigError(f"device {self.device} emulates model {' or '.join(CANOPEN_MODELS[self.device])}, "
                              f"not {self.model}")
        for option, given in (("--binding", self.binding), ("--dbc", self.dbc), ("--fault/--scenario", self.faults),
                              ("--rest-bus", self.rest_bus is not None or self.rest_bus_faults),
                              ("--latency-from", self.latency_from), ("--trigger", self.trigger != "event"),
                              ("--stale-cycles", self.stale_cycles != 3), ("--timeout-cycles", self.timeout_cycles != 3)):
            if given:
                raise ConfigError(f"{option} works on the native CAN matrix only, not on device {self.device} "
                                  "(its master runs the law on each SYNC's TPDOs; the device has its own "
                                  "command timeout)")
        RANGES["heartbeat_s"].check("heartbeat", self.heartbeat_s, 1e-3, "ms")
        RANGES["phase_timeout_s"].check("phase timeout", self.phase_timeout_s)
        RANGES["boot_timeout_s"].check("boot timeout", self.boot_timeout_s)
        ids = self.canopen_node_ids()
        for name, value in ids.items():
            if not RANGES["node_id"].contains(value):
                raise ConfigError(f"{name} node ID must be {RANGES['node_id'].text()}, got {value}")
        if len(set(ids.values())) != len(ids):
            raise ConfigError("CANopen node IDs must differ, got "
                              + ", ".join(f"{name} {value}" for name, value in ids.items()))

    def canopen_node_ids(self) -> dict[str, int]:
        """CANopen node IDs of the device, its encoder and the master (device kinds other than native)."""
        node_id = CANOPEN_NODE_IDS[self.device] if self.node_id is None else self.node_id
        encoder = node_id + 1 if self.encoder_node_id is None else self.encoder_node_id
        return {"device": node_id, "encoder": encoder, "master": self.master_node_id}

    def _check_law_options(self, drive: Drive) -> None:
        law = self.law_name
        if law not in drive.laws:
            raise ConfigError(f"unknown law {law!r} for model {drive.name}; choose from: {', '.join(drive.laws)}")
        if self.gains is None:
            return
        sets = drive.law_class(law).printed_gain_sets
        if self.gains not in sets:
            offer = f"choose from: {', '.join(sets)}" if sets else "it takes no printed gain set"
            owners = [other for other in drive.laws if self.gains in drive.law_class(other).printed_gain_sets]
            elsewhere = f"; give --law {' or '.join(owners)} with it" if owners else ""
            raise ConfigError(f"gains {self.gains!r} are not a printed gain set of law {law} ({offer}){elsewhere}")

    # -- what the run is made of ----------------------------------------------------

    @cached_property
    def drive(self) -> Drive:
        """The emulated drive; with a :attr:`binding`, its messages are the bound DBC's."""
        drive = get_drive(self.model_name)
        if self.binding is None:
            return drive
        codec = self.codec
        return replace(drive, dbc=codec.path, sensor_messages=codec.sensor_messages,
                       command_messages=codec.command_messages, plant_status=codec.plant_status,
                       controller_status=codec.controller_status)

    @property
    def model_name(self) -> str:
        """:attr:`model`, resolved when made (the one :attr:`device` implies when none was named)."""
        return self.model or implied_model(self.device)

    @property
    def law_name(self) -> str:
        """The controller's law: :attr:`law` or the drive's default."""
        return self.law or self.drive.default_law

    @cached_property
    def codec(self):
        """The drive's CAN matrix (or :attr:`dbc`), loaded and contract-checked once.

        With a :attr:`binding`: the :class:`~hydrahil.matrix.binding.BoundMatrix` of the DBC; with a
        :attr:`resolution` other than 1: the matrix's variant at that resolution.
        """
        if self.binding is not None:
            return bound_matrix(get_drive(self.model_name), self.binding, self.dbc, self.law)
        from hydrahil.nodes.factory import load_matrix
        codec = load_matrix(self.drive, self.dbc)
        if self.resolution == 1.0:
            return codec
        from hydrahil.matrix.variants import matrix_variant
        return matrix_variant(codec, self.resolution)

    def law_options(self) -> dict:
        """Keyword options of the law: the printed gain set, and those of :attr:`law_settings` its class takes."""
        options = {"gains": self.gains} if self.gains is not None else {}
        gains = self.law_gains()
        return {**options, **{name: value for name, value in self.law_settings.items() if name not in gains}}

    def law_gains(self) -> dict:
        """The entries of :attr:`law_settings` the law's class does not take as options: gains set on
        the made law (:meth:`set_law_gains`)."""
        if not self.law_settings:
            return {}
        import inspect
        taken = set(inspect.signature(self.drive.law_class(self.law_name)).parameters)
        return {name: value for name, value in self.law_settings.items() if name not in taken}

    def set_law_gains(self, law: ControlLaw) -> None:
        """Set the gains of :meth:`law_gains` on ``law`` (arrays as float arrays); a
        :class:`ConfigError` for a gain the law does not have."""
        import numpy as np
        for name, value in self.law_gains().items():
            if not hasattr(law, name):
                raise ConfigError(f"law {self.law_name} has no gain {name!r}")
            setattr(law, name, np.asarray(value, dtype=float) if np.ndim(value) else float(value))

    def check_trace(self, period_s: float) -> None:
        """Refuse a traced run of a node ticking every ``period_s`` [s] that would record too much."""
        if not self.record or self.duration_s is None:
            return
        ticks = self.duration_s / period_s
        if ticks > TRACE_TICKS_LIMIT:
            raise ConfigError(f"duration {self.duration_s:g} s records {ticks:.0f} ticks of trace, more than "
                              f"{TRACE_TICKS_LIMIT}: at most {TRACE_TICKS_LIMIT * period_s:g} s at a "
                              f"{period_s * 1e3:g} ms cycle")

    def ready_kernels(self) -> None:
        """On the wall clock, load the compiled kernels of the models built so far now, before any bus
        is open (a lockstep run lets them load once it is long enough to gain)."""
        if self.clock == "realtime":
            from hydrahil.jit import resolve_kernels
            resolve_kernels()

    def plant_node(self):
        """A fresh plant node (its trace checked by :meth:`check_trace`); on J1939 it claims its address."""
        from hydrahil.bus.j1939 import claiming
        from hydrahil.nodes.factory import build_plant_node
        if self.uses_fmu:
            from hydrahil.nodes.plant_node import PlantNode
            node = PlantNode(self.drive, self.codec, self.make_plant(), timeout_cycles=self.timeout_cycles,
                             record=self.record)
        else:
            node = build_plant_node(self.drive, self.dbc, self.timeout_cycles, dict(self.params), self.x0,
                                    record=self.record, codec=self.codec)
        if self.stimulus is not None:
            self.stimulus.stage(node)
        self.check_trace(node.period_s)
        self.ready_kernels()
        return claiming(node)

    def controller_node(self):
        """A fresh controller node (its trace checked by :meth:`check_trace` before the law is made);
        on J1939 it claims its address."""
        from hydrahil.bus.j1939 import claiming
        from hydrahil.nodes.factory import build_controller_node
        if self.cycle_s is not None:
            self.check_trace(self.cycle_s)  # before a law design for the cycle
        node = build_controller_node(self.drive, self.law, self.reference, self.dbc, self.cycle_s, self.trigger,
                                     self.stale_cycles, self.law_options(), record=self.record, codec=self.codec,
                                     pairing_window_s=self.pairing_window_s(),
                                     pairing="window" if self.topology is None else self.topology.pairing)
        self.set_law_gains(node.law)
        self.check_trace(node.period_s)
        self.ready_kernels()
        return claiming(node)

    @property
    def topology(self):
        """The binding's :class:`~hydrahil.matrix.topology.Topology` (None: the drive is one plant node)."""
        return None if self.binding is None else self.codec.topology

    def pairing_window_s(self) -> float | None:
        """The controller's pairing window [s]: the topology's (default half the sensor cycle), else none."""
        topology = self.topology
        if topology is None or topology.pairing == "newest":
            return None
        if topology.pairing_window_s is not None:
            return topology.pairing_window_s
        return 0.5 * max(self.codec.by_name[n].cycle_s for n in self.drive.sensor_messages)

    def device_nodes(self) -> dict:
        """The drive's nodes by name, fresh: each device of the topology (the valve first, then the
        DBC's sensor devices, then the CiA 404 transducers beside them), else ``{"plant": ...}``."""
        topology = self.topology
        if topology is None:
            return {"plant": self.plant_node()}
        from hydrahil.bus.node import TickedNode
        from hydrahil.devices.cia404 import build_transducers
        from hydrahil.nodes.device_node import build_device_nodes
        from hydrahil.nodes.plant_node import PlantNode
        drive = self.drive
        plant = self.make_plant()
        nodes: dict[str, TickedNode] = dict(build_device_nodes(drive, self.codec, topology, plant,
                                                               self.timeout_cycles, record=self.record))
        valve = nodes[topology.valve.name]
        assert isinstance(valve, PlantNode), "the valve device integrates the plant"
        if self.stimulus is not None:
            self.stimulus.stage(valve)
        nodes.update(build_transducers(topology.devices, valve.sample))
        self.check_trace(min(node.period_s for node in nodes.values()))
        self.ready_kernels()
        return nodes

    def rest_bus_nodes(self):
        """The :class:`~hydrahil.restbus.build.RestBus` of this run, fresh (None: no rest bus); a
        ``warning:`` line on stderr for each message it leaves out."""
        from hydrahil.restbus.setup import rest_bus_of
        bus = rest_bus_of(self.drive, self.codec, self.rest_bus, self.rest_bus_faults)
        if bus is not None:
            for line in bus.warnings:
                print(f"warning: {line}", file=sys.stderr)
        return bus

    # -- CANopen devices ---------------------------------------------------------------

    @property
    def canopen(self) -> bool:
        """Whether the drive runs as CANopen devices (:attr:`device` other than native)."""
        return self.device != "native"

    def law_cycle_s(self) -> float:
        """The controller's cycle [s]: :attr:`cycle_s`, else the command message's ``GenMsgCycleTime``."""
        if self.cycle_s is not None:
            return self.cycle_s
        return max(self.codec.by_name[n].cycle_s for n in self.drive.command_messages)

    def canopen_devices(self) -> dict:
        """The drive's CANopen device nodes by name, fresh (the device first, then its encoder)."""
        ids = self.canopen_node_ids()
        plant = self.drive.make_plant(params=dict(self.params), x0=self.x0)
        build = _canopen_part(self.device, "build_valve_devices" if self.device == "cia408"
                              else "build_drive_devices")
        makers = {}
        if self.eds is not None:
            makers["od"] = _canopen_part(self.device, "valve_od" if self.device == "cia408" else "drive_od")(
                self.eds, ids["device"])
        if self.encoder_eds is not None:
            from hydrahil.devices.cia406 import encoder_od

            makers["encoder_od"] = encoder_od(self.encoder_eds, ids["encoder"])
        nodes = build(self.drive, plant, node_id=ids["device"], encoder_node_id=ids["encoder"], record=self.record,
                      **{name: made.od for name, made in makers.items()})
        device, encoder = nodes.values()
        for node, name in ((device, "od"), (encoder, "encoder_od")):
            if name in makers:
                node.eds_warnings = makers[name].warnings
        self.check_trace(min(node.period_s for node in nodes.values()))
        self.ready_kernels()
        return nodes

    def canopen_master(self, transport=None):
        """hydrahil's CANopen master for the devices of :meth:`canopen_devices`, fresh; ``transport``
        configures them when it starts (:mod:`hydrahil.devices.config_exchange`)."""
        from hydrahil.controllers import make_law
        from hydrahil.controllers.references import parse_reference
        from hydrahil.devices.canopen_master import CanopenMaster

        ids = self.canopen_node_ids()
        drive, cycle_s = self.drive, self.law_cycle_s()
        self.check_trace(cycle_s)
        law = make_law(self.law_name, drive, cycle_s, **self.law_options())
        self.set_law_gains(law)
        if self.device == "cia408":
            from hydrahil.devices.cia408_master import Valve408Master
            profile = Valve408Master(ids["device"], ids["encoder"], drive=drive,
                                     params=drive.make_params(dict(self.params)), eds=self.eds,
                                     encoder_eds=self.encoder_eds, law=law)
        else:
            profile = _canopen_part("cia402_master", "Drive402Master")(
                ids["device"], ids["encoder"], params=drive.make_params(dict(self.params)), eds=self.eds,
                encoder_eds=self.encoder_eds, law=law)
        reference = self.reference or drive.default_reference
        if isinstance(reference, str):
            reference = parse_reference(reference)
        return CanopenMaster(drive, profile, law, reference, transport, master_node_id=ids["master"],
                             heartbeat_ms=round(self.heartbeat_s * 1e3), record=self.record,
                             error_control=self.error_control, phase_timeout_s=self.phase_timeout_s,
                             boot_timeout_s=self.boot_timeout_s)

    def nodes(self) -> tuple:
        """``(plant, controller)``, fresh."""
        return self.plant_node(), self.controller_node()

    def fault_session(self, plant: PlantNode | ClaimingNode, controller: ControllerNode | ClaimingNode | None = None,
                      bitrate: float | None = None) -> FaultSession | None:
        """The :class:`~hydrahil.faults.FaultSession` of :attr:`faults` on the nodes, None without faults.

        ``bitrate`` sizes floods on a modelled link [bit/s] (lockstep runs only).
        """
        if not self.faults:
            return None
        self.check_faults(self.faults)
        from hydrahil.faults import FaultSession
        from hydrahil.faults.reactions import REALTIME_SLACK_CYCLES
        lockstep = self.clock == "virtual"
        return FaultSession(plant, controller, self.faults, bitrate=bitrate if lockstep else None,
                            lockstep=lockstep, slack_cycles=0.0 if lockstep else REALTIME_SLACK_CYCLES)

    def check_faults(self, faults: Sequence[FaultSpec]) -> None:
        """Refuse faults the matrix cannot show: their reactions are judged from the plant's
        status message, and CRC and alive-counter faults need E2E-protected messages."""
        if not faults or self.binding is None:
            return
        from hydrahil.faults.kinds import KINDS
        drive, codec = self.drive, self.codec
        if drive.plant_status is None:
            raise ConfigError(f"fault {faults[0].text}: reactions are judged from the plant's status message, "
                              f"and binding {self.binding} names none ([messages] plant_status)")
        for spec in faults:
            if KINDS[spec.kind].rejected_as not in ("crc", "counter"):
                continue
            status = drive.plant_status if spec["sender"] == "plant" else drive.controller_status
            sent = drive.sensor_messages if spec["sender"] == "plant" else drive.command_messages
            hit = [spec["message"]] if spec["message"] else [*sent, *([status] if status else [])]
            bare = [name for name in hit if name in codec.by_name and not codec.by_name[name].protected]
            if bare:
                raise ConfigError(f"fault {spec.text} acts on E2E fields, and {', '.join(bare)} "
                                  "carry none (unprotected in the DBC)")

    def frame_logger(self, nodes: Mapping[str, Any] | None = None) -> AbstractContextManager[Any]:
        """Context manager: the recorder of :attr:`log` (None without one); an ``.mf4`` also
        decodes the matrix's signals and writes the traces of ``nodes`` (name -> node)."""
        from hydrahil.metrics.mdf4 import is_mdf4
        codec = self.codec if is_mdf4(self.log) and not self.canopen else None
        return frame_logger(self.log, codec, nodes)

    def run_realtime(self, node, bus, stop=None, logger=None, progress=None):
        """Run ``node`` on ``bus`` on the wall clock with this run's duration and spin."""
        from hydrahil.runtime.realtime import run_realtime
        return run_realtime(node, bus, self.duration_s, stop, spin_s=self.spin_s, logger=logger, progress=progress)


def spec_default(name: str, of: type | None = None) -> Any:
    """The default of field ``name`` of :class:`RunSpec` (or of ``of``, one of its parts such as
    :class:`LinkSpec`), in the field's own unit: the one place a command line's default is written.

    Its type is the named field's (a number, a string, None), known only from ``name``."""
    from dataclasses import MISSING, fields

    found = {f.name: f for f in fields(of or RunSpec)}[name]
    if found.default is not MISSING:
        return found.default
    assert found.default_factory is not MISSING, name  # every field of a spec has a default
    return found.default_factory()


def watchdog_cycles(spec: RunSpec) -> int:
    """Command cycles of the plant's watchdog for a controller on its own cycle ``spec.cycle_s``.

    Three of the controller's cycles, as a matrix with the command's GenMsgCycleTime set
    to that cycle would allow.
    """
    if spec.cycle_s is None:
        raise ConfigError("watchdog_cycles: the spec has no controller cycle (cycle_s)")
    key = (spec.model_name, spec.dbc, spec.binding)
    command_cycle_s = _command_cycles.get(key)
    if command_cycle_s is None:  # a sweep asks for every run; loading the matrix took longer than the run
        command_cycle_s = _command_cycles[key] = max(spec.codec.by_name[n].cycle_s
                                                     for n in spec.drive.command_messages)
    return 3 * max(1, math.ceil(spec.cycle_s / command_cycle_s - 1e-9))


#: The command messages' longest cycle [s] by (model, DBC path, binding path).
_command_cycles: dict[tuple, float] = {}


def _canopen_part(module: str, name: str) -> Any:
    """``name`` of ``hydrahil.devices.<module>`` (``cia408`` -> its device module); a
    :class:`HydrahilError` when this build does not have it. Its type is the named part's (a
    builder function or a master class), known only from ``name``."""
    import importlib
    full = f"hydrahil.devices.{module}"
    try:
        return getattr(importlib.import_module(full), name)
    except (ImportError, AttributeError):
        raise HydrahilError(f"{full}.{name} is not part of this build of hydrahil") from None


def bound_matrix(drive: Drive, binding: str, dbc: str | None = None, law: str | None = None) -> BoundMatrix:
    """The :class:`~hydrahil.matrix.binding.BoundMatrix` of ``binding`` for ``drive`` on ``dbc`` (or the
    file's DBC), binding what law ``law`` (default: the drive's) needs; a ``warning:`` line on stderr
    for each DBC message that fails cantools' strict check."""
    from hydrahil.matrix.binding import BoundMatrix, load_binding
    bound = load_binding(binding)
    path = dbc or bound.dbc
    if path is None:
        raise ConfigError(f"binding {binding} names no DBC (dbc = \"FILE\"); give --dbc")
    law = law or drive.default_law
    matrix = BoundMatrix(path, bound, drive.contract, needed=drive.signals_needed(law), law=law,
                         alternatives=drive.laws_served(bound.signals))
    for line in matrix.warnings:
        print(f"warning: {line}", file=sys.stderr)
    return matrix


#: The recording formats of ``--log``, told by the file's suffix (python-can's writers; hydrahil's for .mf4).
LOG_SUFFIXES = ".log candump, .asc, .blf, .csv, .trc, .mf4 ASAM MDF4 with decoded signals and traces"


@contextmanager
def frame_logger(path: str | None, codec: Any = None,
                 nodes: Mapping[str, Any] | None = None) -> Iterator[MessageWriter | can.Listener | None]:
    """A python-can ``Logger`` for ``path`` (None: no recording), stopped on exit; for an ``.mf4``
    an :class:`~hydrahil.metrics.mdf4.Mdf4Recorder` with ``codec`` and ``nodes``."""
    if path is None:
        yield None
        return
    from hydrahil.metrics.mdf4 import Mdf4Recorder, is_mdf4
    try:
        logger = Mdf4Recorder(path, codec, nodes) if is_mdf4(path) else can.Logger(path)
    except ConfigError:   # the recorder's own one line
        raise
    except ValueError as exc:   # a suffix python-can has no writer for
        raise ConfigError(f"cannot record to {path}: {exc}; give a file ending in one of {LOG_SUFFIXES}") from None
    except OSError as exc:
        raise ConfigError(f"cannot record to {path}: {exc}") from None
    try:
        yield logger
    finally:
        logger.stop()
