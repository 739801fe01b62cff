"""The price of CANopen: the valve-cylinder's ITSE over CiA 408 / 406 against the native matrix and the ideal loop.

``python -m bench.canopen_price [--duration S] [--bitrate BIT/S] [--out FILE.json]`` makes one run of each,
same law, reference and controller cycle:

- ideal: the sampled-data loop (scipy, exact states, one cycle of delay;
  :func:`hydrahil.study.ideal_itse`);
- native matrix: plant and controller nodes in lockstep at 1 Mbit/s (``--bitrate``; event trigger);
- CANopen: the CiA 408 valve and the CiA 406 encoder in lockstep on the same link, driven by
  hydrahil's master (SYNC at the law's cycle, TPDOs on every SYNC, commands by RPDO).

ITSE is the controller's view of the first tracked signal from its reference's start.
Prints the figures, the SYNC period, the PDO layout and the bus load measured on the
modelled link, and writes them as JSON.
"""
from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from hydrahil.lockstep_run import run_canopen, run_lockstep
from hydrahil.metrics.report import tracking_summary
from hydrahil.run_spec import LinkSpec, RunSpec
from hydrahil.study import ideal_itse

REFERENCE = "step:0.1"
BITRATE = 1_000_000
DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "canopen_price.json"


def price(duration_s: float, bitrate: int = BITRATE) -> dict:
    """One run each of the ideal loop, the native matrix and CANopen at ``bitrate`` [bit/s]; their figures."""
    spec = RunSpec(clock="virtual", duration_s=duration_s, reference=REFERENCE, link=LinkSpec(bitrate),
                   device="cia408")
    canopen = run_canopen(spec)
    native = run_lockstep(replace(spec, device="native"))
    master = canopen.master
    cycle_ms = master.period_s * 1e3
    itse_ideal = ideal_itse(spec.law_name, cycle_ms, REFERENCE, duration_s)
    itse_native = tracking_summary(native.controller, horizon_s=duration_s)["itse"]
    figures = tracking_summary(master, horizon_s=duration_s)
    summary = master.summary()
    return {"duration_s": duration_s, "reference": REFERENCE, "law": spec.law_name, "bitrate": bitrate,
            "cycle_ms": cycle_ms, "sync_period_ms": summary["sync_period_ms"],
            "heartbeat_ms": summary["heartbeat_ms"], "pdo_layout": summary["pdo_layout"],
            "itse_ideal": itse_ideal, "itse_native": itse_native, "itse_canopen": figures["itse"],
            "canopen_to_native": figures["itse"] / itse_native, "canopen_to_ideal": figures["itse"] / itse_ideal,
            "native_to_ideal": itse_native / itse_ideal,
            "overshoot_pct_canopen": figures["overshoot_pct"], "settling_time_s_canopen": figures["settling_time_s"],
            "bus_load_native": native.link.busy_time_s / duration_s,
            "bus_load_canopen": canopen.link.busy_time_s / duration_s,
            "law_steps_canopen": summary["law_steps"], "syncs_sent": summary["syncs_sent"],
            "fault_reactions": summary["fault_reactions"]}


def format_price(row: dict) -> str:
    """The figures as a few lines of text."""
    lines = [f"valve-cylinder, {row['law']}, {row['reference']}, {row['duration_s']:g} s, "
             f"{row['bitrate'] // 1000} kbit/s, cycle {row['cycle_ms']:g} ms",
             f"{'loop':<16} {'ITSE':>11} {'/ ideal':>8} {'bus load':>9}",
             f"{'ideal':<16} {row['itse_ideal']:11.4e} {1.0:8.3f} {'-':>9}",
             f"{'native matrix':<16} {row['itse_native']:11.4e} {row['native_to_ideal']:8.3f} "
             f"{row['bus_load_native']:9.1%}",
             f"{'CANopen':<16} {row['itse_canopen']:11.4e} {row['canopen_to_ideal']:8.3f} "
             f"{row['bus_load_canopen']:9.1%}",
             f"CANopen / native matrix: {row['canopen_to_native']:.3f}",
             f"SYNC every {row['sync_period_ms']:g} ms, heartbeats every {row['heartbeat_ms']} ms; PDOs:"]
    lines += [f"  {line}" for line in row["pdo_layout"]]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run (default: 2)")
    parser.add_argument("--bitrate", type=int, default=BITRATE, help="modelled bit rate [bit/s] (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON file (default: %(default)s)")
    args = parser.parse_args(argv)
    row = price(args.duration, args.bitrate)
    print(format_price(row))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(row, indent=1, allow_nan=False) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
