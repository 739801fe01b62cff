"""The safety reactions expected of each fault, checked while the run goes.

For every opened fault :func:`expected_watches` says what must follow and within how
many plant cycles (the table of ``docs/safety.md``; each kind's flags in
:data:`~hydrahil.faults.kinds.KINDS`); :class:`ReactionMonitor`, a stage
of the plant node, looks after every plant tick at what the previous tick left behind
and records each reaction's measured time, plus invariants that hold at every tick.

Cycles are plant periods counted from the tick that opened the fault (a reaction in
that same tick takes 0 cycles). ``N`` is the plant's command timeout and ``S`` the
controller's stale-sensor threshold, both in plant cycles.
"""
from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeGuard

from hydrahil.bus.j1939 import ClaimingNode
from hydrahil.errors import ConfigError
from hydrahil.faults.base import Effect, FaultedNode
from hydrahil.faults.frames import Drop, FrameFault
from hydrahil.faults.kinds import KINDS
from hydrahil.matrix.e2e import Verdict
from hydrahil.nodes.controller_node import ControllerNode, ControllerState
from hydrahil.nodes.plant_node import PlantNode, PlantState

#: Cycles of scheduling noise allowed beyond each bound in real time (0 in lockstep).
REALTIME_SLACK_CYCLES = 5
#: Cycles after the end of an outage by which the loop must be running again.
RECOVERY_CYCLES = 3
#: Cycles a flood's backlog (bounded transmit queues) may take to clear after it stops.
FLOOD_DRAIN_CYCLES = 2
#: Flood load up to which the loop (about 35 % of 1 Mbit/s) must keep running [-].
HARMLESS_FLOOD_LOAD = 0.5
_EPS = 1e-9
#: Plant states that count as safe once commands are gone (never ran, fail-safe, FAULT).
SAFE_PLANT_STATES = (PlantState.INIT, PlantState.FAIL_SAFE, PlantState.FAULT)
#: Controller states that send no law output (never ran, stale: zero command).
QUIET_CONTROLLER_STATES = (ControllerState.INIT, ControllerState.STALE)


@dataclass
class Watch:
    """One reaction expected of one fault.

    ``holds()`` is the reaction (or, for a ``never`` watch, its violation); it is
    judged from absolute time ``t_from`` [s], within ``within`` cycles, or until
    ``until`` [s] (the run's end by default) for a ``never`` watch. ``verdict`` ends as ``ok``, ``late``,
    ``missed``, ``violated`` or ``void`` (another fault overlapped it, the run ended
    first, or ``relevant()`` says the fault never had anything to act on).
    """

    fault: str
    kind: str
    reaction: str
    holds: Callable[[], bool]
    t_from: float
    within: float | None = None
    until: float = math.inf
    measured: float | None = None
    verdict: str = "pending"
    relevant: Callable[[], bool] | None = None
    kept_by_overlap: bool = False

    @property
    def never(self) -> bool:
        return self.within is None

    def row(self) -> dict:
        """The watch as a table row."""
        bound = f"<= {self.within:g}" if not self.never else "never"
        return {"fault": self.fault, "kind": self.kind, "reaction": self.reaction, "expected": bound,
                "measured_cycles": self.measured, "verdict": self.verdict}


class ReactionMonitor:
    """Checks every fault's expected reactions and the loop's invariants (a plant-node stage).

    Parameters
    ----------
    plant : PlantNode
    controller : ControllerNode, optional
        Reactions of the controller are checked only when it is given.
    slack_cycles : float
        Cycles allowed beyond each bound (0 in lockstep; scheduling noise in real time).
    arbitrated : bool
        The bus arbitrates by ID (a modelled link with a bit rate): a flood can starve it.
    """

    def __init__(self, plant: PlantNode | ClaimingNode, controller: ControllerNode | ClaimingNode | None = None,
                 slack_cycles: float = 0.0, arbitrated: bool = True) -> None:
        if plant.status_codec is None:
            raise ConfigError("reactions are judged from the plant's status message, and "
                              f"{plant.drive.name} sends none")
        self.plant = plant
        self.status_codec = plant.status_codec
        self.controller = controller
        self.period = plant.period_s
        self.slack = slack_cycles
        self.arbitrated = arbitrated
        self.watches: list[Watch] = []
        self._pending: list[Watch] = []
        self._open: set = set()
        self.faults_opened = 0
        self.non_finite_opened = False
        self.violations: Counter = Counter()
        self.status: dict = {}
        self.status_time = -math.inf
        self._previous_tick = None

    # -- thresholds --------------------------------------------------------------

    @property
    def timeout_cycles(self) -> int:
        """``N``: plant cycles without a valid command before fail-safe."""
        return self.plant.timeout_ticks

    @property
    def stale_cycles(self) -> int:
        """``S``: plant cycles without a complete sensor set before the controller goes stale."""
        return math.floor(self.controller.stale_after_s / self.period + _EPS) if self.controller else 0

    @property
    def status_cycles(self) -> int:
        """Plant cycles between two status frames."""
        return self.plant.every[self.status_codec.name]

    # -- plant-node stage --------------------------------------------------------

    def wrap_send(self, send):
        status = self.status_codec

        def peek(msg):
            if msg.arbitration_id == status.frame_id:
                self.status = status.decode(msg.data)
                self.status_time = msg.timestamp
            send(msg)

        return peek

    def filter_sensors(self, signals, now):
        return signals

    def before_tick(self, node, now):
        seen, self._previous_tick = self._previous_tick, now
        if seen is not None:
            self._check_invariants(seen)
            self._judge(seen)

    # -- injector callbacks ------------------------------------------------------

    def on_open(self, effect: Effect, node: FaultedNode, now: float) -> None:
        """A fault's window opened at ``now`` [s] on ``node``."""
        self.faults_opened += 1
        for watch in self._pending:
            if (watch.never or watch.reaction == "recovers") and not watch.kept_by_overlap:
                watch.verdict = "void"  # overlapped by this fault: not judged
        self._pending = [w for w in self._pending if w.verdict == "pending"]
        self._open.add(effect)
        if effect.spec.kind == "non-finite":
            self.non_finite_opened = True
        self._add(expected_watches(effect, node, now, self))

    def on_close(self, effect: Effect, node: FaultedNode, now: float) -> None:
        """A fault's window closed at ``now`` [s]."""
        self._open.discard(effect)
        if self._open or self.non_finite_opened:
            return  # recovery is judged only after a fault that ran alone; FAULT is latched
        watch = recovery_watch(effect, node, now, self)
        if watch is not None:
            self._add([watch])

    def finish(self, now: float) -> None:
        """End of the run at ``now`` [s]: judge what is still pending."""
        self._judge(now)
        for watch in self._pending:
            if watch.within is None:
                watch.verdict = "ok"
            else:
                overdue = now - watch.t_from > (watch.within + self.slack + 1) * self.period
                watch.verdict = "missed" if overdue and self._relevant(watch) else "void"
        self._pending = []

    # -- results -----------------------------------------------------------------

    def rows(self) -> list[dict]:
        """Every watch as a table row, in the order the faults opened."""
        return [w.row() for w in self.watches]

    def failures(self) -> list[Watch]:
        """Watches that ended ``late``, ``missed`` or ``violated``."""
        return [w for w in self.watches if w.verdict in ("late", "missed", "violated")]

    def summary(self) -> dict:
        """Counts for a run summary."""
        judged = [w for w in self.watches if w.verdict != "void"]
        return {"faults_opened": self.faults_opened, "reactions_checked": len(judged),
                "reactions_failed": len(self.failures()), "invariant_violations": dict(self.violations),
                "reactions": [f"{w.fault}: {w.reaction} {w.verdict}"
                              + (f" after {w.measured:g} cycles" if w.measured is not None else "")
                              for w in self.watches]}

    # -- internals ---------------------------------------------------------------

    def _add(self, watches):
        self.watches += watches
        self._pending += watches

    def running(self) -> bool:
        """Plant and controller (when watched) both running."""
        return self.plant.state is PlantState.RUNNING and (
            self.controller is None or self.controller.state is ControllerState.RUNNING)

    def _judge(self, seen: float) -> None:
        still = []
        for watch in self._pending:
            if seen < watch.t_from - _EPS:
                still.append(watch)
                continue
            cycles = round((seen - watch.t_from) / self.period, 3)
            if watch.holds():
                watch.measured = cycles
                watch.verdict = "violated" if watch.within is None else (
                    "ok" if cycles <= watch.within + self.slack else "late")
            elif watch.never and seen >= watch.until - _EPS:
                watch.verdict = "ok"
            elif watch.within is not None and cycles > watch.within + self.slack:
                watch.verdict = "missed" if self._relevant(watch) else "void"
            else:
                still.append(watch)
        self._pending = still

    @staticmethod
    def _relevant(watch: Watch) -> bool:
        return watch.relevant is None or watch.relevant()

    def _check_invariants(self, seen: float) -> None:
        plant = self.plant
        if plant.state is PlantState.RUNNING and plant.ticks_since_command >= plant.timeout_ticks:
            self.violations["command held past the timeout"] += 1
        if plant.state is PlantState.FAULT and not self.non_finite_opened:
            self.violations[f"unexpected FAULT: {plant.fault_message}"] += 1
        controller = self.controller
        if (controller is not None and controller.state is ControllerState.RUNNING
                and controller.last_valid_set is not None
                and seen - controller.last_valid_set > controller.stale_after_s + (1 + self.slack) * self.period):
            self.violations["controller ran on stale sensors"] += 1


def _outage(effect: Effect, node: FaultedNode, now: float, monitor: ReactionMonitor) -> tuple[str, float, float] | None:
    """(side that stops hearing, shortest and longest outage [plant cycles]) of a fault, or None.

    A window open from the tick at ``now`` [s] keeps the frames of its ticks away; a
    delay keeps them away for its length, up to one cycle more for a sender that sends
    between its ticks (it is released at the first send or tick at or after its due time).
    """
    spec = effect.spec
    if spec.kind == "non-finite":
        return "controller", math.inf, math.inf
    if not isinstance(effect, FrameFault) or not KINDS[spec.kind].outage or _partial_drop(effect):
        return None   # every fault with an outage but non-finite acts on frames
    side = "controller" if spec.family == "sensor" or spec.options.get("sender") == "plant" else "plant"
    heard = {c.frame_id for c in (monitor.plant.rx if side == "plant" else monitor.plant.sensor_codecs)}
    hit = heard & set(effect.codecs)
    if not hit:
        return None  # only messages nobody on that side listens to (status frames)
    # hitting only some sensor messages, the controller may complete a set with the
    # unhit message of the first silent cycle: one cycle less of outage, one cycle later
    partial = int(hit != heard)
    if spec.kind == "delay":
        cycles = spec["ms"] * 1e-3 / monitor.period
        return side, cycles - partial, math.floor(cycles + _EPS) + 1
    cycles = _whole_cycles(spec.end_s + node.t0 - now, node.period_s)
    return side, cycles - partial, cycles


def _whole_cycles(seconds: float, period: float) -> float:
    """Ticks of period ``period`` [s] in a window of ``seconds`` [s] opened at a tick (inf stays inf)."""
    return math.inf if math.isinf(seconds) else math.ceil(seconds / period - _EPS)


def _outages(effect: Effect, node: FaultedNode, now: float, monitor: ReactionMonitor) -> list[tuple[str, float, float]]:
    """Every side's outage, with what it causes: an event-triggered controller that hears no
    sensors sends no commands until it goes stale (then zero commands)."""
    outage = _outage(effect, node, now, monitor)
    if _starves(effect, monitor):
        cycles = _whole_cycles(effect.spec.duration_s, monitor.period)
        return [("plant", cycles, cycles), ("controller", cycles, cycles)]
    if outage is None:
        return []
    sides = [outage]
    controller = monitor.controller
    if (outage[0] == "controller" and controller is not None and controller.trigger == "event"
            and effect.spec.kind != "non-finite"):
        # the zero command of the stale controller reaches the plant in its S-th silent
        # cycle or the one before, depending on the phase of the two nodes' ticks
        s = monitor.stale_cycles
        sides.append(("plant", min(outage[1], s - 1), min(outage[2], s)))
    return sides


def _starves(effect: Effect, monitor: ReactionMonitor) -> bool:
    """A flood that takes the whole arbitrated bus."""
    return effect.spec.kind == "flood" and monitor.arbitrated and effect.spec["load"] >= 1.0


def _harmless(effect: Effect, sides: list[tuple[str, float, float]], monitor: ReactionMonitor) -> bool:
    """The fault must leave the loop running: no fail-safe, no stale controller."""
    kind = effect.spec.kind
    if kind in ("dropout", "non-finite") or _partial_drop(effect):
        return False
    if kind == "flood":  # in real time a flood loads the receivers' CPU: only the invariants hold
        return monitor.arbitrated and effect.spec["load"] <= HARMLESS_FLOOD_LOAD
    if KINDS[kind].outage:
        return not sides
    return True  # other sensor, plant and frame faults (duplicates)


def _partial_drop(effect: Effect) -> TypeGuard[Drop]:
    """A drop at a rate below 1: some frames get through."""
    return effect.spec.kind == "drop" and isinstance(effect, Drop) and effect.rate < 1.0


def _first_hit_cycles(effect: FrameFault, node: PlantNode | ControllerNode) -> int:
    """Cycles of ``node`` by which a frame fault meets its first frame.

    One cycle of the most frequent message it hits: an event-triggered controller sends
    nothing in a cycle whose sensor set was incomplete.
    """
    return min(node.every.get(c.name, 1) for c in effect.codecs.values())


def _grew(read: Callable[[], float]) -> Callable[[], bool]:
    """A predicate: ``read()`` has grown past its value now."""
    base = read()
    return lambda: read() > base


def _any_of(*predicates: Callable[[], bool]) -> Callable[[], bool]:
    """A predicate: any of ``predicates`` holds."""
    return lambda: any(p() for p in predicates)


def _status_bit(monitor: ReactionMonitor, name: str, since: float) -> Callable[[], bool]:
    """A predicate: a status frame sent at or after ``since`` [s] carries bit ``name``."""
    return lambda: monitor.status.get(name) == 1 and monitor.status_time >= since - _EPS


def expected_watches(effect: Effect, node: FaultedNode, now: float, monitor: ReactionMonitor) -> list[Watch]:
    """The reactions ``effect`` (just opened at ``now`` [s] on ``node``) must be followed by."""
    spec = effect.spec
    plant, controller = monitor.plant, monitor.controller
    sender = node if isinstance(node, (PlantNode, ControllerNode)) else None   # None: a flooding node
    watches = []

    def watch(reaction, holds, within=None, until=math.inf, t_from=now, relevant=None, kept_by_overlap=False):
        if within is None and monitor.slack > 0 and not kept_by_overlap:
            return  # "never" is judged in lockstep only: in real time a late tick may time out by itself
        watches.append(Watch(spec.text, spec.kind, reaction, holds, t_from, within, until, relevant=relevant,
                             kept_by_overlap=kept_by_overlap))

    if spec.kind == "non-finite":
        watch("FAULT", lambda: plant.state is PlantState.FAULT and plant.faults["FaultNonFinite"] == 1
              and bool(plant.fault_message), within=0)
        watch("FaultNonFinite in status", _status_bit(monitor, "FaultNonFinite", now), within=monitor.status_cycles)
        watch("stays FAULT", lambda: plant.state is not PlantState.FAULT, until=math.inf,
              t_from=now + monitor.period, kept_by_overlap=True)
    else:
        first = _first_hit_cycles(effect, sender) if isinstance(effect, FrameFault) and sender is not None else 0
        watch("applied", lambda: effect.applied_at is not None, within=first)
    receiver = controller if spec.options.get("sender") == "plant" else plant
    reason = KINDS[spec.kind].rejected_as
    if (reason and receiver is not None and isinstance(effect, FrameFault) and sender is not None
            and {c.frame_id for c in receiver.rx} & set(effect.codecs)):
        rejected = Verdict(reason)
        watch(f"rejected ({reason}) at the {'controller' if receiver is controller else 'plant'}",
              _grew(lambda: receiver.inbox.rejected[rejected]), within=_first_hit_cycles(effect, sender) + 1)
    if spec.kind == "bus-off" and sender is not None:
        watch("send errors counted", _grew(lambda: sender.send_errors), within=1)
    if _partial_drop(effect) and receiver is not None:
        watch("loss counted (or fail-safe)", _any_of(_grew(lambda: receiver.inbox.lost), _grew(lambda: _gaps(receiver))),
              within=spec.duration_s / monitor.period + monitor.timeout_cycles,
              relevant=lambda: effect.withheld > 0)
    sides = _outages(effect, node, now, monitor)
    for side, shortest, longest in sides:
        if side == "plant":
            n = monitor.timeout_cycles
            if shortest >= n - _EPS:
                watch("fail-safe", _any_of(_grew(lambda: plant.fail_safe_entries),
                                           lambda: plant.state in SAFE_PLANT_STATES), within=n)
                watch("FaultCommandTimeout in status", _status_bit(monitor, "FaultCommandTimeout", now),
                      within=n + monitor.status_cycles)
            elif longest < n - _EPS:
                watch("holds the last command (no fail-safe)", _grew(lambda: plant.fail_safe_entries),
                      until=now + (longest + 1) * monitor.period)
        elif controller is not None:
            s = monitor.stale_cycles
            if shortest >= s - _EPS:
                watch("controller stale, zero command", _any_of(_grew(lambda: controller.stale_entries),
                                                                lambda: controller.state in QUIET_CONTROLLER_STATES),
                      within=s + (longest - shortest if longest < math.inf else 0))
            elif longest < s - _EPS:
                watch("controller holds (not stale)", _grew(lambda: controller.stale_entries),
                      until=now + (longest + 1) * monitor.period)
    if _harmless(effect, sides, monitor):
        until = now + spec.duration_s + monitor.period
        watch("no fail-safe", _grew(lambda: plant.fail_safe_entries), until=until)
        if controller is not None:
            watch("controller not stale", _grew(lambda: controller.stale_entries), until=until)
    return watches


def recovery_watch(effect: Effect, node: FaultedNode, now: float, monitor: ReactionMonitor) -> Watch | None:
    """After an outage ends (a window closed at ``now`` [s]): the loop runs again."""
    spec, opened = effect.spec, effect.activated_at
    if opened is None or not _outages(effect, node, opened + node.t0, monitor):
        return None
    end = now
    if spec.kind == "delay":
        end = max(now, opened + node.t0 + spec["ms"] * 1e-3 + node.period_s)
    return Watch(spec.text, spec.kind, "recovers", monitor.running, end,
                 within=RECOVERY_CYCLES + (FLOOD_DRAIN_CYCLES if spec.kind == "flood" else 0))


def _gaps(node: PlantNode | ControllerNode | ClaimingNode) -> int:
    """Timeouts a node has gone through (fail-safe entries of a plant, stale entries of a controller)."""
    return node.fail_safe_entries if isinstance(node, PlantNode) else node.stale_entries
