"""``hydrahil busload``: worst-case bus load of a CAN matrix."""
from __future__ import annotations

import argparse

from hydrahil.bus.busload import bus_load
from hydrahil.commands import SUMMARIES, common
from hydrahil.matrix.codec import MatrixCodec
from hydrahil.run_spec import RANGES, RunSpec


def add_subparser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "busload", help=SUMMARIES["busload"],
        description="Bus load of every cyclic message at its GenMsgCycleTime, with worst-case "
                    "bit stuffing and the 3-bit interframe space, at the given bit rates.")
    common.add_model_arguments(parser)
    parser.add_argument("--bitrate", type=common.in_range("bitrate"), action="append", metavar="BIT/S",
                        help=f"bit rate(s) to report, each {RANGES['bitrate'].text()} "
                             "(default: 500000 and 1000000)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if args.dbc is not None and args.binding is None:
        # a matrix of its own (a J1939 machine's, a rest bus's): its load, not the drive's contract
        codec = MatrixCodec(args.dbc, allow_unprotected=True)
    else:
        codec = RunSpec(model=args.model, dbc=args.dbc, binding=args.binding).codec
    rates = args.bitrate or [500_000, 1_000_000]
    lines, _ = bus_load(codec, rates[0])
    totals = {rate: bus_load(codec, rate)[1] for rate in rates}
    if args.json:
        print(common.summary_json({"dbc": str(codec.path), "messages": [
            {"name": l.name, "id": l.frame_id, "cycle_ms": l.cycle_s * 1e3, "bits": l.bits} for l in lines],
            "load": {str(rate): load for rate, load in totals.items()}}))
        return 0
    print(f"{codec.path.name}: cyclic messages, worst-case stuffing")
    print(f"{'message':<20} {'id':>6} {'cycle ms':>9} {'bits':>5} " + " ".join(f"{r // 1000:>7}k" for r in rates))
    for l in lines:
        shares = " ".join(f"{l.bits_per_second() / r:8.2%}" for r in rates)
        print(f"{l.name:<20} {l.frame_id:>#6x} {l.cycle_s * 1e3:>9g} {l.bits:>5} {shares}")
    print(f"{'total':<43} " + " ".join(f"{totals[r]:8.2%}" for r in rates))
    return 0
