"""The book's reported figures next to what hydrahil measures, ideal and over CAN.

``python -m bench.book_claims [--quick] [--json FILE]``

* Chapter 1: ITSE of the printed robust integral feedback (Eq. 35 and 39) for a 0.1 m
  step over 10 s, over the 162-point uncertainty grid: the nonlinear plant in
  continuous time (scipy Radau; ``--quick``: nominal point only) and the linearised
  loop in closed form, with the Hurwitz verdict; over CAN (lockstep, 1 kHz, 1 Mbit/s)
  the printed law at the nominal point and the project's sampled design ``robust-pi``.
* Chapter 2: tracking error of the flatness law on smooth setpoints
  (``smoothstep:0,0.05,0.15,0.1,0.02@1.5:0.5``), ideal (1 kHz, exact states, no delay)
  and over CAN. The book gives figures only.
* Chapter 3: MSE [mm^2] of PID and FSMC on a 20 mm, 0.5 Hz sine and on a Lorenz
  trajectory (x component, |x| = 20 -> 20 mm, 0.5 Lorenz time units per second), over
  20 s as the book (``--quick``: 5 s); ideal (1 ms, exact states, no delay) and over
  CAN; plus the printed PID over CAN without prediction across the transport delay.

Runs go through a process pool, one run per task.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

#: What the book reports.
BOOK = {
    "ch1_itse": {"eq35": 0.0464, "eq39": 0.0216},
    "ch3_mse_mm2": {("chaotic", "pid"): 0.0138, ("chaotic", "fsmc"): 0.0027,
                    ("sine", "pid"): 0.0099, ("sine", "fsmc"): 0.0062},
}
STEP = "step:0.1"
CH1_HORIZON_S = 10.0
CH2_SETPOINTS = "smoothstep:0,0.05,0.15,0.1,0.02@1.5:0.5"
CH2_DURATION_S = 6.0


def ch1_nonlinear_itse(params, equation: str) -> float:
    """ITSE of the printed law on the nonlinear plant, continuous time [m^2 s^2]."""
    from hydrahil.controllers.references import parse_reference
    from hydrahil.controllers.robust_pi import PRINTED_GAINS
    from hydrahil.sim.ideal import simulate_continuous_printed

    with np.errstate(over="ignore"):  # scipy's Jacobian estimate at the unstable Eq. (35) points
        return simulate_continuous_printed(params, PRINTED_GAINS[equation], parse_reference(STEP),
                                           t_end=CH1_HORIZON_S, dt_out=1e-3).itse


def ch1_linear(equation: str) -> dict:
    """Closed-form ITSE over the grid (linearised at x = 0) and the Hurwitz verdict."""
    from hydrahil.commands.tune import check_verdict
    from hydrahil.controllers.robust_pi import PRINTED_GAINS
    from hydrahil.gain_search import grid_points
    from hydrahil.tuning.linear_step import step_itse
    from hydrahil.tuning.robustness import printed_closed_loop_matrix
    from hydrahil.tuning.sampled_design import OperatingPoint

    k1, k2 = PRINTED_GAINS[equation]
    a = np.array([printed_closed_loop_matrix(OperatingPoint(p), k1, k2) for p in grid_points("grid")])
    values = step_itse(a, np.array([0.0, 0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0, 0.0]), 0.1, CH1_HORIZON_S)
    verdict = check_verdict(equation, None)
    sampled = check_verdict(equation, 1e-3)
    return {"linear_mean": float(values.mean()), "linear_max": float(values.max()),
            "hurwitz": verdict["stable"], "unstable_points": verdict["unstable_points"],
            "points": verdict["points"], "worst_real_part": verdict["worst_real_part"],
            "sampled_1ms_radius": sampled["worst_radius"]}


def over_can(model: str, law: str, reference: str, duration_s: float, options: dict | None = None) -> dict:
    """ITSE, MSE, RMS / max error and saturations of one lockstep run at 1 kHz, 1 Mbit/s."""
    from hydrahil.gain_search import make_trajectory
    from hydrahil.lockstep_run import run_lockstep
    from hydrahil.metrics.tracking import measured_errors
    from hydrahil.run_spec import RunSpec

    run = run_lockstep(RunSpec(model=model, law=law, reference=make_trajectory(reference, duration_s),
                               law_settings=options or {}, duration_s=duration_s, clock="virtual"))
    plant, controller = run.plant, run.controller
    t, e = measured_errors(controller.trace)
    command = controller.command_codecs[0].signal_names[0]
    limit = controller.codec.signal(command).maximum
    commands = controller.trace[command]
    return _figures(t, e) | {"plant_state": plant.state.name.lower(),
                             "command_saturation_share": float(np.mean(np.abs(commands) >= 0.999 * limit))}


def ideal(model: str, law: str, reference: str, duration_s: float) -> dict:
    """The same figures on the ideal sampled loop (exact states, no delay)."""
    from hydrahil.drives import get_drive
    from hydrahil.gain_search import make_trajectory
    from hydrahil.sim.drive_loop import run_sampled_loop

    drive = get_drive(model)
    run = run_sampled_loop(drive.make_plant(), drive.make_law(law, 1e-3, delay_cycles=0),
                           make_trajectory(reference, duration_s), duration_s)
    return _figures(run.t, run.error)


def _figures(t, e) -> dict:
    from hydrahil.metrics.performance import itse

    e = np.asarray(e, dtype=float)
    tail = e[len(e) // 2:]
    return {"itse": itse(t, e), "mse_mm2": float(np.mean((e * 1e3) ** 2)),
            "rms_mm": float(np.sqrt(np.mean((e * 1e3) ** 2))), "max_mm": float(np.max(np.abs(e)) * 1e3),
            "tail_rms_mm": float(np.sqrt(np.mean((tail * 1e3) ** 2)))}


def run_all(quick: bool, pool) -> dict:
    """Every run of the comparison, in parallel."""
    from hydrahil.gain_search import grid_points
    from hydrahil.plants.valve_cylinder import ValveCylinderParams

    ch3_s = 5.0 if quick else 20.0
    points = [ValveCylinderParams()] if quick else grid_points("grid")
    jobs = {}
    for eq in ("eq35", "eq39"):
        jobs[("ch1", eq, "nonlinear")] = [pool.submit(ch1_nonlinear_itse, p, eq) for p in points]
        jobs[("ch1", eq, "linear")] = pool.submit(ch1_linear, eq)
    ch1_can_s = 2.0 if quick else CH1_HORIZON_S
    jobs[("ch1", "eq39", "can")] = pool.submit(over_can, "valve-cylinder", "robust-pi-printed", STEP,
                                               ch1_can_s, {"gains": "eq39"})
    jobs[("ch1", "robust-pi", "can")] = pool.submit(over_can, "valve-cylinder", "robust-pi", STEP, ch1_can_s)
    jobs[("ch2", "ideal")] = pool.submit(ideal, "eha", "flatness", CH2_SETPOINTS, CH2_DURATION_S)
    jobs[("ch2", "can")] = pool.submit(over_can, "eha", "flatness", CH2_SETPOINTS, CH2_DURATION_S)
    for trajectory in ("sine", "chaotic"):
        for law in ("pid", "fsmc"):
            jobs[("ch3", trajectory, law, "ideal")] = pool.submit(ideal, "identified", law, trajectory, ch3_s)
            jobs[("ch3", trajectory, law, "can")] = pool.submit(over_can, "identified", law, trajectory, ch3_s)
        jobs[("ch3", trajectory, "pid", "can-no-prediction")] = pool.submit(
            over_can, "identified", "pid", trajectory, ch3_s, {"delay_cycles": 0})
    done = {}
    for key, job in jobs.items():
        done[key] = [j.result() for j in job] if isinstance(job, list) else job.result()
        print(f"  done {' '.join(key)}", file=sys.stderr, flush=True)
    done["meta"] = {"quick": quick, "ch1_points": len(points), "ch1_can_s": ch1_can_s, "ch3_s": ch3_s}
    return done


def report(done: dict) -> tuple[str, dict]:
    """The side-by-side text and a JSON-ready dict."""
    meta = done["meta"]
    lines, table = [], {"meta": meta, "ch1": {}, "ch2": {}, "ch3": {}}
    lines.append("Chapter 1: ITSE [m^2 s^2], 0.1 m step, 10 s, "
                 f"{'nominal point' if meta['quick'] else '162-point grid'} (nonlinear, continuous)")
    lines.append(f"  {'gains':6} {'book':>8} {'nl mean':>9} {'nl max':>9} {'lin mean':>9} {'lin max':>9}  Hurwitz")
    for eq in ("eq35", "eq39"):
        nl = np.array(done[("ch1", eq, "nonlinear")])
        lin = done[("ch1", eq, "linear")]
        row = {"book": BOOK["ch1_itse"][eq], "nonlinear_mean": float(nl.mean()), "nonlinear_max": float(nl.max()),
               **lin}
        table["ch1"][eq] = row
        verdict = "yes" if lin["hurwitz"] else f"no ({lin['unstable_points']}/{lin['points']} points)"
        lines.append(f"  {eq:6} {row['book']:8.4f} {row['nonlinear_mean']:9.4f} {row['nonlinear_max']:9.4f} "
                     f"{lin['linear_mean']:9.4f} {lin['linear_max']:9.4f}  {verdict}")
    printed, design = done[("ch1", "eq39", "can")], done[("ch1", "robust-pi", "can")]
    table["ch1"]["can"] = {"eq39": printed, "robust-pi": design}
    lines.append(f"  over CAN ({meta['ch1_can_s']:g} s, nominal): eq39 sampled at 1 ms is unstable "
                 f"(spectral radius up to {done[('ch1', 'eq39', 'linear')]['sampled_1ms_radius']:.1f}); "
                 f"lockstep ITSE {printed['itse']:.4g}, spool saturated in "
                 f"{100 * printed['command_saturation_share']:.0f} % of the cycles, tail RMS error "
                 f"{printed['tail_rms_mm']:.2f} mm")
    lines.append(f"  robust-pi (the sampled design) over CAN, nominal: ITSE {design['itse']:.3g}")
    lines.append("Chapter 2: flatness law, smooth setpoints " + CH2_SETPOINTS + " (book: figures only)")
    for mode in ("ideal", "can"):
        row = done[("ch2", mode)]
        table["ch2"][mode] = row
        lines.append(f"  {mode:6} RMS error {row['rms_mm']:.4f} mm, max {row['max_mm']:.4f} mm")
    lines.append(f"Chapter 3: MSE [mm^2] over {meta['ch3_s']:g} s (book: 20 s)")
    lines.append(f"  {'trajectory':10} {'law':5} {'book':>7} {'ideal':>9} {'CAN':>9}")
    for trajectory in ("sine", "chaotic"):
        for law in ("pid", "fsmc"):
            row = {"book": BOOK["ch3_mse_mm2"][(trajectory, law)],
                   "ideal": done[("ch3", trajectory, law, "ideal")]["mse_mm2"],
                   "can": done[("ch3", trajectory, law, "can")]["mse_mm2"]}
            table["ch3"][f"{trajectory}/{law}"] = row
            lines.append(f"  {trajectory:10} {law:5} {row['book']:7.4f} {row['ideal']:9.3g} {row['can']:9.3g}")
        raw = done[("ch3", trajectory, "pid", "can-no-prediction")]
        table["ch3"][f"{trajectory}/pid-no-prediction"] = raw
        lines.append(f"  {trajectory:10} pid without prediction over CAN: MSE {raw['mse_mm2']:.4f}, "
                     f"tail RMS {raw['tail_rms_mm']:.3f} mm, saturated {100 * raw['command_saturation_share']:.0f} %")
    return "\n".join(lines), table


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="nominal point only for chapter 1, 5-s runs in chapter 3")
    parser.add_argument("--json", default=None, metavar="FILE", help="write the table as JSON")
    parser.add_argument("--workers", type=int, default=None, help="processes (default: one per CPU)")
    args = parser.parse_args(argv)
    wall = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        done = run_all(args.quick, pool)
    text, table = report(done)
    table["meta"]["wall_s"] = time.perf_counter() - wall
    print(text)
    print(f"({table['meta']['wall_s']:.0f} s)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(table, fh, indent=1, default=lambda v: None if isinstance(v, float) and not math.isfinite(v) else v)
    return 0


if __name__ == "__main__":
    sys.exit(main())
