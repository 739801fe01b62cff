"""Helpers and pytest fixtures for HIL tests against the emulated drive.

A test starts the plant on a bus, lets the controller under test (a real ECU on the
same bus, or any node) close the loop, optionally changes the load during the run,
and asserts on the captured trace::

    from hydrahil.testing import PlantUnderTest

    def test_my_ecu_settles():
        with PlantUnderTest(interface="socketcan", channel="vcan0") as hil:
            hil.at(1.0, F0=100.0)          # a 100 N load step after 1 s
            hil.fault("bad-crc", start_s=2.0, duration_s=0.05)   # 50 ms of corrupted sensor frames
            trace = hil.run(3.0)
        trace.assert_settles(0.1, within_s=0.5)
        trace.assert_latency_p99(budget_us=2000)
        trace.assert_reactions()           # every fault followed by the emulator's expected reaction

Or with the ``hil_plant`` fixture, which the installed package's pytest plugin
(:mod:`hydrahil.pytest_plugin`) gives every test session::

    def test_fail_safe(hil_plant):     # plant on an in-process virtual bus
        trace = hil_plant.run(0.5)     # no controller at all
        trace.assert_never_running()
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hydrahil.errors import ConfigError
from hydrahil.faults import FaultSession, make_fault
from hydrahil.faults.effects import make_effect
from hydrahil.faults.reactions import REALTIME_SLACK_CYCLES
from hydrahil.metrics import performance
from hydrahil.metrics.latency import percentiles_us
from hydrahil.nodes.plant_node import PlantState
from hydrahil.run_spec import BusSpec, RunSpec
from hydrahil.runtime.realtime import SHARED_SPIN_S, TickStats, run_realtime
from hydrahil.trace import LabelledTrace


@dataclass
class Trace:
    """What the plant saw during a run, read by signal name.

    Attributes
    ----------
    plant : LabelledTrace
        The plant node's trace: time [s] since start, states [SI], held inputs [SI] and
        the true sensor signals [DBC units] (layout in :mod:`hydrahil.trace`).
    tracked_name : str
        The drive's first tracked signal (``PistonPosition`` [m] for the cylinders,
        ``Joint1Angle`` [rad] for the arm), which the settling and overshoot checks judge.
    node_states : ndarray
        :class:`PlantState` of the node at every tick.
    latencies_s : ndarray
        Sensor-to-command latencies measured at the plant [s].
    """

    plant: LabelledTrace
    tracked_name: str
    node_states: np.ndarray
    latencies_s: np.ndarray
    ticks: int
    overruns: int
    reactions: tuple = ()
    reaction_failures: tuple = ()

    @property
    def t(self) -> np.ndarray:
        """Time of every tick since the plant started [s]."""
        return self.plant.time

    def signal(self, name: str) -> np.ndarray:
        """Column ``name`` of the plant's trace (a state, held input or sensor signal)."""
        return self.plant[name]

    def unit(self, name: str) -> str:
        """Unit of column ``name``."""
        return self.plant.unit(name)

    @property
    def tracked(self) -> np.ndarray:
        """The true value of :attr:`tracked_name` at every tick [:attr:`tracked_unit`]."""
        return self.signal(self.tracked_name)

    @property
    def tracked_unit(self) -> str:
        """Unit of :attr:`tracked` (m or rad)."""
        return self.unit(self.tracked_name)

    def settling_time(self, target: float, band: float = 0.02) -> float:
        """Time [s] after which :attr:`tracked` stays within ``band`` of the step to ``target``."""
        x = self.tracked
        return performance.settling_time(self.t, x, target, band, x0=float(x[0]))

    def overshoot(self, target: float) -> float:
        """Overshoot of :attr:`tracked` past ``target`` as a fraction of the step [-]."""
        x = self.tracked
        return performance.overshoot(self.t, x, target, float(x[0]))

    def latency_us(self) -> dict:
        """Sensor-to-command latency percentiles [us] measured at the plant."""
        return percentiles_us(self.latencies_s)

    def first_time_in(self, state: PlantState) -> float | None:
        """First time [s] the plant node was in ``state``, None if never."""
        hits = np.flatnonzero(self.node_states == int(state))
        return float(self.t[hits[0]]) if hits.size else None

    def summary(self) -> dict:
        """The run's figures for a test report: ticks, overruns, the tracked signal's last value,
        latency percentiles [us], first fail-safe [s] and the fault reactions that failed."""
        latency = self.latency_us()
        x = self.tracked
        return {"duration_s": float(self.t[-1]) if len(self.t) else 0.0, "ticks": self.ticks,
                "overruns": self.overruns,
                f"{self.tracked_name}_final_{self.tracked_unit}": float(x[-1]) if len(x) else math.nan,
                "latency_n": latency["n"], "latency_p50_us": latency["p50"], "latency_p99_us": latency["p99"],
                "first_fail_safe_s": self.first_time_in(PlantState.FAIL_SAFE),
                "fault_reactions": len(self.reactions), "reaction_failures": list(self.reaction_failures)}

    def figure(self):
        """A matplotlib figure of the run: the tracked signal, the held inputs and the node's state
        over time, whole run and transient (:func:`~hydrahil.metrics.trace_plot.run_panels`)."""
        from hydrahil.metrics.trace_plot import Curve, run_panels, transient_window

        t, x, plant = self.t, self.tracked, self.plant
        states = self.node_states[:len(t)].astype(float)
        rows = [[Curve(t, x, "-", f"{self.tracked_name} (plant, true)")],
                [Curve(t, plant[name], "-", plant.label(name)) for name in plant.names("input")],
                [Curve(t[:len(states)], states, "-", "plant node state (PlantState)")]]
        ylabels = [plant.label(self.tracked_name), "held input", "state"]
        window = transient_window(t, x - x[-1]) if len(x) else (0.0, 1.0)
        return run_panels(rows, ylabels, window, "HIL test: the plant's trace")

    def assert_settles(self, target: float, within_s: float, band: float = 0.02) -> None:
        """Fail unless :attr:`tracked` settles at ``target`` within ``within_s`` seconds."""
        settling = self.settling_time(target, band)
        assert settling <= within_s, f"settling time {settling:.3f} s > {within_s} s"

    def assert_overshoot_below(self, target: float, fraction: float) -> None:
        """Fail when the overshoot of :attr:`tracked` past ``target`` exceeds ``fraction`` of the step."""
        value = self.overshoot(target)
        assert value <= fraction, f"overshoot {value:.1%} > {fraction:.1%}"

    def assert_latency_p99(self, budget_us: float) -> None:
        """Fail when the 99th percentile of the sensor-to-command latency exceeds the budget."""
        p99 = self.latency_us()["p99"]
        assert p99 <= budget_us, f"latency p99 {p99:.0f} us > budget {budget_us:.0f} us"

    def assert_safe_within(self, after_s: float, cycles: int, period_s: float = 1e-3) -> None:
        """Fail unless the plant is in fail-safe at most ``cycles`` cycles after ``after_s``."""
        late = self.t >= after_s
        hits = np.flatnonzero(late & (self.node_states == int(PlantState.FAIL_SAFE)))
        assert hits.size, f"no fail-safe after {after_s} s"
        reaction = (self.t[hits[0]] - after_s) / period_s
        assert reaction <= cycles + 0.5, f"fail-safe after {reaction:.1f} cycles > {cycles}"

    def assert_reactions(self) -> None:
        """Fail unless every injected fault was followed by its expected reactions in time."""
        assert not self.reaction_failures, "; ".join(self.reaction_failures)

    def assert_never_running(self) -> None:
        """Fail if any command moved the plant out of its initial, closed-spool state."""
        assert not np.any(self.node_states == int(PlantState.RUNNING)), "plant received valid commands"


class _Scenario:
    """Plant parameter changes at given times, applied at the first tick at or after each."""

    def __init__(self, node):
        self.node = node
        self.events: list[tuple[float, dict]] = []
        self.node_states: list[int] = []
        self._on_tick = node.on_tick
        node.on_tick = self.on_tick

    def on_tick(self, now):
        t = now - self.node.t0
        while self.events and self.events[0][0] <= t:
            _, overrides = self.events.pop(0)
            plant = self.node.plant
            plant.params = plant.params.with_overrides(**overrides)
        self._on_tick(now)
        self.node_states.append(int(self.node.state))


class PlantUnderTest:
    """The plant emulator in a background thread on a python-can bus, for HIL tests.

    Parameters
    ----------
    interface, channel : str
        python-can bus of the controller under test (default: in-process ``virtual``).
    model, dbc, params, timeout_cycles, x0
        As for ``hydrahil plant`` (the same :class:`~hydrahil.run_spec.RunSpec`, checked the same way).
    spin_s : float
        Busy-wait before each deadline [s] (default: none, as the plant shares its process
        with the test and, often, the controller under test).
    binding : str or Path, optional
        Binding file putting the model's signals onto the controller's own DBC
        (``--binding``; :mod:`hydrahil.matrix.binding`).
    fmu : str or Path, optional
        An FMU as the plant, bound by the binding's ``[fmu]`` table (``--fmu``; ``params`` then
        set its parameters by name).
    """

    def __init__(self, interface: str = "virtual", channel: str = "hydrahil-hil", model: str = "valve-cylinder",
                 dbc: str | Path | None = None, params: dict | None = None, timeout_cycles: int = 3, x0: float = 0.0,
                 spin_s: float = SHARED_SPIN_S, binding: str | Path | None = None, fmu: str | Path | None = None):
        self.spec = RunSpec(model=model, dbc=None if dbc is None else str(dbc), params=dict(params or {}),
                            timeout_cycles=timeout_cycles, x0=x0, spin_s=spin_s, duration_s=None,
                            bus=BusSpec(interface, channel), binding=None if binding is None else str(binding),
                            fmu=None if fmu is None else str(fmu))
        self.node = self.spec.plant_node()
        self.scenario = _Scenario(self.node)
        self.bus = self.spec.bus.open()
        self.spin_s = spin_s
        #: Tick counts of the last run (None before one).
        self.stats: TickStats | None = None
        self.faults: list = []
        #: The :class:`Trace` of the last run (None before one): the pytest plugin reports it.
        self.last_trace: Trace | None = None

    def at(self, t: float, **overrides: float) -> PlantUnderTest:
        """Change plant parameters (SI, e.g. ``F0=100.0``, ``Ps=14e6``) at run time ``t`` [s]."""
        if self.spec.uses_fmu:
            raise ConfigError("at() changes a native plant's parameters; an FMU plant's are set before the run "
                              "(params)")
        self.node.plant.params.with_overrides(**overrides)  # refuse bad names now
        self.scenario.events.append((t, overrides))
        self.scenario.events.sort(key=lambda e: e[0])
        return self

    def fault(self, kind: str, start_s: float, duration_s: float = math.inf,
              **options: str | float) -> PlantUnderTest:
        """Inject a fault of ``kind`` from run time ``start_s`` for ``duration_s`` [s].

        Any fault of :mod:`hydrahil.faults` acting on the plant: its sensors, the frames
        it sends (``sender="plant"``), its physics, or a flood from its interface.
        """
        spec = make_fault(kind, start_s, duration_s, None, **options)   # where: None, not in a file
        if spec.family == "frame" and spec["sender"] != "plant":
            raise ConfigError(f"fault {spec.text}: the controller under test is not ours to fault")
        self.spec.check_faults((spec,))
        make_effect(spec).bind(self.node)  # refuse bad signal, message or parameter names now
        self.faults.append(spec)
        return self

    def run(self, duration: float) -> Trace:
        """Run the plant for ``duration`` seconds of wall time and return its trace."""
        result: dict[str, TickStats] = {}
        errors: list[BaseException] = []
        session = None
        if self.faults:
            session = FaultSession(self.node, None, self.faults, bitrate=None, lockstep=False,
                                   slack_cycles=REALTIME_SLACK_CYCLES)

        def target():
            try:
                result["stats"] = run_realtime(self.node, self.bus, duration, spin_s=self.spin_s)
            except BaseException as exc:  # surfaced in the test's thread
                errors.append(exc)

        thread = threading.Thread(target=target, name="hil-plant")
        thread.start()
        thread.join()
        if errors:
            raise errors[0]
        stats = self.stats = result["stats"]
        reactions: tuple[dict, ...] = ()
        failures: tuple[str, ...] = ()
        if session is not None:
            session.finish(self.node.clock())
            reactions = tuple(session.monitor.rows())
            failures = tuple(f"{w.fault}: {w.reaction} {w.verdict}" for w in session.monitor.failures())
            failures += tuple(f"{name} ({count}x)" for name, count in session.monitor.violations.items())
        self.last_trace = Trace(self.node.trace, self.node.drive.tracked_signals()[0],
                                np.asarray(self.scenario.node_states), np.asarray(self.node.latencies),
                                stats.ticks, stats.overruns, reactions, failures)
        return self.last_trace

    def close(self) -> None:
        """Release the bus."""
        self.bus.shutdown()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
