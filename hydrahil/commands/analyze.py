"""``hydrahil analyze``: controller reaction, cycle times, E2E errors and tracking from a recording."""
from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hydrahil.commands import common
from hydrahil.drives import Drive
from hydrahil.matrix.codec import MatrixCodec
from hydrahil.metrics import performance
from hydrahil.metrics.latency import percentiles_us
from hydrahil.metrics.log_files import FORMAT_NAMES
from hydrahil.metrics.recording import Recording, controller_reactions, read_recording
from hydrahil.run_spec import RunSpec

#: What ``controller_reaction_us`` measures, as printed.
CONTROLLER_REACTION = "controller reaction (last sensor frame of a set -> next command frame, recording timestamps)"


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "analyze", help="analyse a recorded bus (.log, .asc, .blf, .csv, .trc, .mf4, candump output)",
        description="Decode a recording with the model's DBC (or --dbc), check E2E on every frame, "
                    "and report per-message cycle times, rejected and lost frames, the "
                    "controller's reaction time and, with --reference, the tracking metrics. "
                    "The format is told by the content; a damaged file is read up to the damage "
                    "and a warning says where it is.")
    parser.add_argument("log", metavar="LOG",
                        help="recording in any python-can log format, or candump's default output")
    common.add_model_arguments(parser)
    parser.add_argument("--reference", default=None,
                        help="reference the controller followed (e.g. step:0.1) for ITSE/MSE; "
                             "time 0 = the first complete sensor set after the first command frame")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=run)


def analyze(path: str | Path, drive: Drive, codec: MatrixCodec, reference: str | None = None) -> dict:
    """The analysis of one recording as a flat dict; a damaged file's ``warning:`` goes to stderr."""
    recording = read_recording(path, codec)
    if recording.damage is not None:
        print(f"warning: {recording.damage}", file=sys.stderr)
    reactions = controller_reactions(recording, drive.sensor_messages, drive.command_messages)
    summary: dict[str, Any] = {"log": str(path), "format": recording.format, "damage": recording.damage,
               "frames": recording.frames, "duplicate_frames": recording.copies,
               "foreign_frames": recording.foreign,
               "rejected": {k.value: v for k, v in recording.rejected.items()}, "lost": recording.lost,
               "controller_reaction_us": percentiles_us(reactions),
               "messages": {name: {"frames": len(track.times), "cycle_us": track.cycle_stats()}
                            for name, track in recording.tracks.items() if track.times}}
    if reference is not None:
        from hydrahil.controllers.references import parse_reference
        position = drive.contract[0].name
        origin = reference_origin(recording, drive.sensor_messages, drive.command_messages)
        t, x = law_step_samples(recording, position, drive.sensor_messages, drive.command_messages, origin)
        if len(t):
            t = t - origin
            e = parse_reference(reference)(t) - x
            summary.update(itse=performance.itse(t, e), mse_mm2=float(np.mean((1e3 * e) ** 2)),
                           reference=reference, reference_origin=REFERENCE_ORIGIN)
    return summary


#: Where analyze's (and ``demo --latency-from``'s) reference clock starts, as printed.
REFERENCE_ORIGIN = "sensor frame before the first non-zero command (the controller's own origin)"


def reference_origin(recording: Recording, sensor_messages: Sequence[str],
                     command_messages: Sequence[str]) -> float | None:
    """When the controller's reference started [s, recording time]: the last sensor frame before
    the first command frame with a non-zero command (the law's first step; the controller node
    starts its reference at the set that frame completed and sends zero commands before it);
    the first command frame when every command is zero; None without a command frame.

    The plant publishes from its own start, often long before the controller runs (0.1 s in
    a two-process run): an origin at the first sensor frame would weigh the whole run by that
    much more time.
    """
    commands, law_steps = [], []
    for name in command_messages:
        track, signals = recording.tracks[name], recording.codec.by_name[name].signal_names
        for t, values in zip(track.times, track.values, strict=True):
            if math.isfinite(t):
                commands.append(t)
                if any(values.get(signal, 0.0) != 0.0 for signal in signals):
                    law_steps.append(t)
    if not commands:
        return None
    first = min(law_steps or commands)
    before = [t for name in sensor_messages for t in recording.tracks[name].times if math.isfinite(t) and t <= first]
    return max(before) if law_steps and before else first


def law_step_samples(recording: Recording, position: str, sensor_messages: Sequence[str],
                     command_messages: Sequence[str], origin: float | None) -> tuple[np.ndarray, np.ndarray]:
    """The tracked ``position`` at the controller's law steps from ``origin`` on, as the bus shows
    them: for every command frame, the time of the sensor frame just before it (the one that
    completed the set) and the newest ``position`` then [s, DBC unit]; the samples the controller
    node's own ITSE is taken over. Empty without an origin."""
    if origin is None:
        return np.empty(0), np.empty(0)
    t_position, x_position = recording.signal(position)
    sensor_times = np.sort([t for name in sensor_messages for t in recording.tracks[name].times if math.isfinite(t)])
    commands = np.sort([t for name in command_messages for t in recording.tracks[name].times
                        if math.isfinite(t) and t >= origin])
    steps = np.unique(sensor_times[np.searchsorted(sensor_times, commands, side="right") - 1])
    steps = steps[steps >= origin]
    newest = np.searchsorted(t_position, steps, side="right") - 1
    keep = newest >= 0
    return steps[keep], x_position[newest[keep]]


def foreign_hint(summary: dict, codec_name: str) -> str | None:
    """What to do when most frames are foreign to the matrix (a recording of another matrix
    that needs its ``--binding`` or ``--dbc``); None otherwise."""
    frames, foreign = summary["frames"], summary["foreign_frames"]
    if not frames or foreign * 2 <= frames:
        return None
    return (f"{foreign} of {frames} frames are foreign to {codec_name}: a recording of another CAN matrix? "
            "give its --binding FILE.toml (or --dbc FILE)")


def run(args: argparse.Namespace) -> int:
    spec = RunSpec(model=args.model, dbc=args.dbc, binding=args.binding)
    summary = analyze(args.log, spec.drive, spec.codec, args.reference)
    hint = foreign_hint(summary, Path(args.binding or args.dbc or spec.drive.dbc).name)
    if hint is not None:   # in the report, not a second warning beside a damaged file's one
        summary["foreign_hint"] = hint
    if args.json:
        print(common.summary_json(summary))
        return 0
    print(f"{summary['log']} ({FORMAT_NAMES.get(summary['format'], summary['format'])}): {summary['frames']} frames, "
          f"{summary['duplicate_frames']} duplicates skipped, {summary['foreign_frames']} foreign, "
          f"rejected {summary['rejected']}, lost {summary['lost']}")
    if hint is not None:
        print(f"note: {hint}")
    reaction = summary["controller_reaction_us"]
    print(f"{CONTROLLER_REACTION}: n={reaction['n']} p50={reaction['p50']:.1f} us "
          f"p99={reaction['p99']:.1f} us max={reaction['max']:.1f} us")
    print(f"{'message':<20} {'frames':>7} {'cycle p50 us':>13} {'p99 us':>9} {'max us':>9}")
    for name, m in summary["messages"].items():
        c = m["cycle_us"] or {"p50": float("nan"), "p99": float("nan"), "max": float("nan")}
        print(f"{name:<20} {m['frames']:>7} {c['p50']:>13.1f} {c['p99']:>9.1f} {c['max']:>9.1f}")
    if "itse" in summary:
        print(f"ITSE {summary['itse']:.6g} m^2 s^2, MSE {summary['mse_mm2']:.6g} mm^2 ({summary['reference']}, "
              f"time 0 = {summary['reference_origin']})")
    return 0
