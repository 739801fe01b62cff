"""End-of-run summaries of the nodes: one dict each, and a one-screen text form."""
from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from enum import Enum
from typing import Any, Protocol, runtime_checkable

import numpy as np

from hydrahil.bus.node import DurationStore
from hydrahil.matrix.codec import FrameInbox, MessageCodec
from hydrahil.metrics import performance
from hydrahil.metrics.streaming import DurationHistogram, duration_percentiles_us
from hydrahil.metrics.tracking import tracking_errors, within
from hydrahil.trace import LabelledTrace, reference_name

# What the summaries read of a run's tick statistics and of its nodes (the classes of
# hydrahil.runtime and hydrahil.nodes, above this layer): read-only attributes.

class TickStatistics(Protocol):
    """Ticks run, overrun and skipped, frames queued at start, and the ticks' lateness [s]."""

    @property
    def ticks(self) -> int: ...
    @property
    def overruns(self) -> int: ...
    @property
    def skipped(self) -> int: ...
    @property
    def queued_at_start(self) -> int: ...
    @property
    def lateness(self) -> DurationStore: ...


class SendingNode(Protocol):
    """A node's frames sent and failed sends."""

    @property
    def frames_sent(self) -> int: ...
    @property
    def send_errors(self) -> int: ...


class MatrixNode(Protocol):
    """A node's sent and received messages and its E2E-checking inbox."""

    @property
    def tx(self) -> Sequence[MessageCodec]: ...
    @property
    def rx(self) -> Sequence[MessageCodec]: ...
    @property
    def inbox(self) -> FrameInbox: ...


class Named(Protocol):
    """A drive or control law: its name."""

    @property
    def name(self) -> str: ...


class BoundedDrive(Named, Protocol):
    """A drive: its name and the bounds of its tracked positions (low, high) [SI]."""

    @property
    def position_bounds(self) -> Sequence[tuple[float, float]]: ...


@runtime_checkable
class TrackingNode(Protocol):
    """A controller's labelled trace and its drive (may also keep a running ``tracking``)."""

    @property
    def trace(self) -> LabelledTrace: ...
    @property
    def drive(self) -> BoundedDrive: ...


class ReferencedNode(Protocol):
    """A controller's reference r(t) [SI] and when it started on the node's clock [s]."""

    @property
    def t_ref0(self) -> float | None: ...
    @property
    def reference(self) -> Callable[[float], float | tuple[float, ...]]: ...


class TracedNode(Protocol):
    """A node's labelled trace (a plant's: its states first)."""

    @property
    def trace(self) -> LabelledTrace: ...


class TickedNodeTiming(SendingNode, Protocol):
    """A device node of a topology: frames sent, tick period [s] and phase [s] (None: one period)."""

    @property
    def period_s(self) -> float: ...
    @property
    def phase_s(self) -> float | None: ...


class PlantSummarised(SendingNode, MatrixNode, Protocol):
    """What :func:`plant_summary` reads of a plant node."""

    @property
    def drive(self) -> Named: ...
    @property
    def state(self) -> Enum: ...
    @property
    def plant(self) -> object: ...
    @property
    def fail_safe_entries(self) -> int: ...
    @property
    def fault_message(self) -> str: ...
    @property
    def sensor_codecs(self) -> Sequence[MessageCodec]: ...
    @property
    def latencies(self) -> DurationHistogram | Sequence[float]: ...


class PairingNode(Protocol):
    """How a controller paired its readings (see :func:`pairing_summary`)."""

    @property
    def pairing_spread(self) -> DurationHistogram | Sequence[float]: ...
    @property
    def pairing_window_s(self) -> float | None: ...
    @property
    def stale_pairings(self) -> int: ...
    @property
    def pairings_held(self) -> int: ...
    @property
    def pairings_forced(self) -> int: ...
    @property
    def pairings_extrapolated(self) -> int: ...
    @property
    def steps_with_missed_frames(self) -> int: ...


class ControllerSummarised(SendingNode, MatrixNode, TrackingNode, PairingNode, Protocol):
    """What :func:`controller_summary` reads of a controller node."""

    @property
    def law(self) -> Named: ...
    @property
    def trigger(self) -> str: ...
    @property
    def reference(self) -> object: ...
    @property
    def state(self) -> Enum: ...
    @property
    def steps(self) -> int: ...
    @property
    def stale_entries(self) -> int: ...
    @property
    def command_codecs(self) -> Sequence[MessageCodec]: ...


def _kept_durations(store: DurationStore) -> DurationHistogram | Sequence[float]:
    """A store of durations [s] as :func:`duration_percentiles_us` reads it: counted in bins or
    kept each (an ``array``, what :meth:`hydrahil.bus.node.TickedNode.duration_store` makes)."""
    if isinstance(store, (DurationHistogram, Sequence)):
        return store
    raise TypeError(f"durations kept in a {type(store).__name__}: neither a histogram nor a sequence")


def timing_summary(stats: TickStatistics, node: SendingNode) -> dict[str, Any]:
    """Cycles, overruns and tick lateness of one node's run.

    ``queued_at_start``: frames that were waiting on the bus when the node started
    (recorded, never judged; :func:`hydrahil.runtime.realtime.run_realtime`).
    """
    late = duration_percentiles_us(_kept_durations(stats.lateness), points=(50, 99))
    return {"cycles": stats.ticks, "overruns": stats.overruns, "skipped": stats.skipped,
            "queued_at_start": stats.queued_at_start,
            "tick_late_p50_us": late["p50"], "tick_late_p99_us": late["p99"],
            "frames_sent": node.frames_sent, "send_errors": node.send_errors}


def rejection_summary(node: MatrixNode) -> dict[str, Any]:
    """E2E verdicts of one node's inbox: accepted frames by verdict, rejected by reason, lost.

    ``passed``: ok, ok_some_lost, initial; ``rejected``: crc, length, counter (repeated),
    wrong_sequence, sync (see :class:`hydrahil.matrix.e2e.Verdict`); ``foreign``: frames of
    IDs (or ID formats) the node does not listen to; ``no_new_data``: message cycles
    that passed without a frame.
    """
    inbox = node.inbox
    rejected = {str(k.value): v for k, v in inbox.rejected.items()}
    passed = {str(k.value): v for k, v in inbox.passed.items()}
    return {"frames_accepted": sum(passed.values()), "passed": passed, "rejected": rejected,
            "rejected_total": sum(rejected.values()), "lost": inbox.lost, "foreign": inbox.foreign,
            "no_new_data": inbox.no_new_data}


def tracking_summary(controller_node: TrackingNode, horizon_s: float | None = None) -> dict[str, Any]:
    """ITSE, MSE, overshoot, settling time (first axis), max/RMS error and bound violations.

    Read from the controller's labelled trace (received signals against the reference),
    rows up to ``horizon_s`` [s] after the reference started; without a trace, from
    its running figures (:class:`~hydrahil.metrics.streaming.TrackingAccumulator`,
    every law step; ``horizon_s`` must then be None).
    """
    trace = controller_node.trace
    tracking = getattr(controller_node, "tracking", None)
    if not len(trace) and tracking is not None and tracking.n and horizon_s is None:
        return tracking.figures()
    if not len(trace):
        return {"itse": float("nan"), "mse_mm2": float("nan"), "overshoot_pct": float("nan"),
                "settling_time_s": float("nan"), "final_error": float("nan"), **tracking_errors(trace)}
    first = trace.tracked()[0]
    keep = within(trace, horizon_s)
    t, r, x = trace.time[keep], trace[reference_name(first)][keep], trace[first][keep]
    e = r - x
    return {"itse": performance.itse(t, e),
            "mse_mm2": float(np.mean((e * 1e3) ** 2)),
            "overshoot_pct": 100.0 * performance.overshoot(t, x, r[-1], x[0]),
            "settling_time_s": performance.settling_time(t, x, r[-1]),
            "final_error": float(e[-1]),
            **tracking_errors(trace, controller_node.drive.position_bounds, horizon_s)}


def plant_itse(plant_node: TracedNode, controller_node: ReferencedNode) -> float:
    """ITSE of the plant's true position (its trace's first state) against the controller's
    reference, from the reference's start [SI unit^2 s^2]: what the loop did, whatever the
    controller saw (NaN without a trace or a start)."""
    trace, start = plant_node.trace, controller_node.t_ref0
    if not len(trace) or start is None:
        return float("nan")
    t = trace.time
    keep = t >= start
    t = t[keep] - start
    r = np.array([controller_node.reference(v) for v in t], dtype=float)
    return performance.itse(t, r - trace[trace.names("state")[0]][keep])


def unprotected_messages(*nodes: MatrixNode) -> list[str]:
    """Messages the nodes send or receive without E2E protection (staleness by timeout only)."""
    return sorted({c.name for node in nodes for c in (*node.tx, *node.rx) if not c.protected})


def unbound_signals(node: MatrixNode) -> dict[str, list[str]]:
    """``unbound_signals``: the model signals a binding leaves unbound (the node never sends them);
    empty when it binds them all or the node runs on the model's own matrix."""
    unbound = getattr(getattr(node, "codec", None), "unbound", ())
    return {"unbound_signals": list(unbound)} if unbound else {}


def plant_summary(node: PlantSummarised, stats: TickStatistics) -> dict[str, Any]:
    """Summary of a plant node's run."""
    return {"role": "plant", "model": node.drive.name, "state": node.state.name.lower(),
            **timing_summary(stats, node), **rejection_summary(node),
            "fail_safe_entries": node.fail_safe_entries, "fault": node.fault_message or None,
            "sensor_saturations": sum(sum(c.saturations.values()) for c in node.sensor_codecs),
            "commands_guarded": getattr(getattr(node.plant, "guard", None), "total", 0),
            "plant_round_trip_us": duration_percentiles_us(node.latencies),
            "unprotected_messages": unprotected_messages(node), **unbound_signals(node)}


def controller_summary(node: ControllerSummarised, stats: TickStatistics,
                       horizon_s: float | None = None) -> dict[str, Any]:
    """Summary of a controller node's run."""
    return {"role": "controller", "law": node.law.name, "trigger": node.trigger,
            "reference": getattr(node.reference, "text", str(node.reference)),
            "state": node.state.name.lower(), **timing_summary(stats, node), **rejection_summary(node),
            "law_steps": node.steps, "stale_entries": node.stale_entries, **pairing_summary(node),
            "command_saturations": sum(sum(c.saturations.values()) for c in node.command_codecs),
            "unprotected_messages": unprotected_messages(node), **tracking_summary(node, horizon_s)}


def pairing_summary(node: PairingNode) -> dict[str, Any]:
    """How the controller paired readings of different messages: receive-time spread [us]
    of each law step's set, steps with a reading older than one sensor cycle, sets held
    back by the pairing window and sets run anyway, steps with extrapolated readings and
    steps run although a frame of the set was lost."""
    spread = duration_percentiles_us(node.pairing_spread, points=(50, 99))
    return {"pairing_age_spread_us": {"p50": spread["p50"], "p99": spread["p99"], "max": spread["max"]},
            "stale_pairings": node.stale_pairings, "pairing_window_us": _us(node.pairing_window_s),
            "pairings_held": node.pairings_held,
            "pairings_forced": node.pairings_forced, "pairings_extrapolated": node.pairings_extrapolated,
            "steps_with_missed_frames": node.steps_with_missed_frames}


def device_summary(nodes: Mapping[str, TickedNodeTiming], stats: Mapping[str, TickStatistics]) -> dict[str, Any]:
    """Per device node of a topology: its cycles, the due cycles it skipped (a late host), frames
    sent, tick period [us] and phase [us]."""
    return {name: {"cycles": stats[name].ticks, "skipped": stats[name].skipped, "frames_sent": node.frames_sent,
                   "period_us": node.period_s * 1e6, "phase_us": _us(node.phase_s)}
            for name, node in nodes.items()}


def _us(seconds: float | None) -> float | None:
    return None if seconds is None else seconds * 1e6


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, dict):
        return "  ".join(f"{k}={_fmt(v)}" for k, v in value.items())
    return str(value)


def _is_table(value: object) -> bool:
    """A block of one entry per device (name -> its own dict of figures)."""
    return isinstance(value, dict) and bool(value) and all(isinstance(v, dict) for v in value.values())


def _table(name: str, rows: Mapping[str, Mapping[str, object]], width: int) -> list[str]:
    """``rows`` (device -> figures) as a table under ``name``: one line per figure (indented, its
    name in ``width`` columns), one column per device."""
    columns = list(rows)
    keys = _table_keys(rows)
    cells = {(key, c): _fmt(rows[c][key]) if key in rows[c] else "-" for key in keys for c in columns}
    widths = {c: max([len(c)] + [len(cells[key, c]) for key in keys]) for c in columns}
    lines = [f"{name:<{width}}  " + "  ".join(f"{c:<{widths[c]}}" for c in columns).rstrip()]
    lines += [f"{'  ' + key:<{width}}  " + "  ".join(f"{cells[key, c]:<{widths[c]}}" for c in columns).rstrip()
              for key in keys]
    return lines


def _table_keys(rows: Mapping[str, Mapping[str, object]]) -> list[str]:
    return list(dict.fromkeys(key for figures in rows.values() for key in figures))


def format_summary(summary: Mapping[str, object], title: str = "summary") -> str:
    """One screen of ``key  value`` lines; a block of one dict per device (``devices``) as a
    table, one column per device."""
    width = max(len(k) for k in summary)
    for value in summary.values():
        if _is_table(value):
            assert isinstance(value, dict)
            width = max([width] + [2 + len(key) for key in _table_keys(value)])
    lines = [f"--- {title} ---"]
    for key, value in summary.items():
        if _is_table(value):
            assert isinstance(value, dict)
            lines += _table(key, value, width)
        else:
            lines.append(f"{key:<{width}}  {_fmt(value)}")
    return "\n".join(lines)
