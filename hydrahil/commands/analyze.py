"""``hydrahil analyze``: controller reaction, cycle times, E2E errors and tracking from a recording."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from hydrahil.commands import common
from hydrahil.drives import Drive
from hydrahil.matrix.codec import MatrixCodec
from hydrahil.metrics import performance
from hydrahil.metrics.latency import percentiles_us
from hydrahil.metrics.log_files import FORMAT_NAMES
from hydrahil.metrics.recording import controller_reactions, read_recording
from hydrahil.run_spec import RunSpec

#: What ``controller_reaction_us`` measures, as printed.
CONTROLLER_REACTION = "controller reaction (last sensor frame of a set -> next command frame, recording timestamps)"


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "analyze", help="analyse a recorded bus (.log, .asc, .blf, .csv, .trc, candump output)",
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
                             "time 0 = first sensor frame")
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
        t, x = recording.signal(position)
        if len(t):
            t = t - t[0]
            e = parse_reference(reference)(t) - x
            summary.update(itse=performance.itse(t, e), mse_mm2=float(np.mean((1e3 * e) ** 2)),
                           reference=reference)
    return summary


def run(args: argparse.Namespace) -> int:
    spec = RunSpec(model=args.model, dbc=args.dbc, binding=args.binding)
    summary = analyze(args.log, spec.drive, spec.codec, args.reference)
    if args.json:
        print(common.summary_json(summary))
        return 0
    print(f"{summary['log']} ({FORMAT_NAMES.get(summary['format'], summary['format'])}): {summary['frames']} frames, "
          f"{summary['duplicate_frames']} duplicates skipped, {summary['foreign_frames']} foreign, "
          f"rejected {summary['rejected']}, lost {summary['lost']}")
    reaction = summary["controller_reaction_us"]
    print(f"{CONTROLLER_REACTION}: n={reaction['n']} p50={reaction['p50']:.1f} us "
          f"p99={reaction['p99']:.1f} us max={reaction['max']:.1f} us")
    print(f"{'message':<20} {'frames':>7} {'cycle p50 us':>13} {'p99 us':>9} {'max us':>9}")
    for name, m in summary["messages"].items():
        c = m["cycle_us"] or {"p50": float("nan"), "p99": float("nan"), "max": float("nan")}
        print(f"{name:<20} {m['frames']:>7} {c['p50']:>13.1f} {c['p99']:>9.1f} {c['max']:>9.1f}")
    if "itse" in summary:
        print(f"ITSE {summary['itse']:.6g} m^2 s^2, MSE {summary['mse_mm2']:.6g} mm^2 ({summary['reference']})")
    return 0
