"""The figures of a machine run: per function tracking and saturation, the pump, the bus,
and the price of the bus (ITSE over CAN / ITSE of the ideal loop)."""
from __future__ import annotations

import math

import numpy as np

from hydrahil.machine.controller_ideal import IdealRun, ideal_loop
from hydrahil.machine.demo import MachineDemo
from hydrahil.metrics.latency import percentiles_us
from hydrahil.metrics.performance import itse
from hydrahil.plants.machine.presets import preset


def tracking_errors(demo: MachineDemo) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Times [s from the reference's start] and per function reference less position [m or rad]
    over the reference's span, from the controller's record."""
    record = demo.controller.record
    t = np.array(record["t"])
    inside = t <= demo.reference.duration_s + 1e-9
    motors = {f.name for f in preset(demo.preset).functions if f.is_motor}
    errors = {}
    for name in demo.controller.functions:
        e = np.array(record[f"{name}_reference"]) - np.array(record[f"{name}_position"])
        with np.errstate(invalid="ignore"):   # NaN: no position heard yet
            errors[name] = (np.mod(e + math.pi, 2.0 * math.pi) - math.pi if name in motors else e)[inside]
    return t[inside], errors


def _held_s(t: np.ndarray, flags: np.ndarray) -> float:
    return float(np.sum(flags[:-1] * np.diff(t))) if t.size > 1 else 0.0


def function_figures(demo: MachineDemo, ideal: IdealRun | None) -> dict[str, dict[str, float]]:
    """Per function: RMS and largest tracking error (``_milli``: mm for a cylinder, mrad for a motor;
    none for a speed function, a motor without a joint), time its section reported the flow limit
    [s], ITSE over CAN and, with ``ideal``, of the ideal loop and their ratio."""
    t, errors = tracking_errors(demo)
    record = demo.controller.record
    speed_functions = {f.name for f in preset(demo.preset).functions if f.is_motor and not f.joint}
    n = t.size
    out = {}
    for name, e in errors.items():
        valid = np.isfinite(e) & (name not in speed_functions)
        figures = {"rms_error_milli": float(np.sqrt(np.mean(e[valid] ** 2))) * 1e3 if valid.any() else math.nan,
                   "max_error_milli": float(np.abs(e[valid]).max()) * 1e3 if valid.any() else math.nan,
                   "limited_s": _held_s(t, np.array(record[f"{name}_limited"][:n]))}
        if ideal is not None and valid.all() and valid.size and demo.controller.law is not None:
            over_can, alone = itse(t, e), ideal.itse(name)
            open_loop = demo.controller.law.laws[name].kp == 0.0
            figures |= {"itse_can": over_can, "itse_ideal": alone,
                        "itse_can_to_ideal": math.nan if open_loop or alone == 0 else over_can / alone}
        out[name] = figures
    return out


def machine_summary(demo: MachineDemo, with_ideal: bool = True) -> dict:
    """The demo's summary of a finished run (the ideal loop run here when ``with_ideal`` and closed loop)."""
    params = preset(demo.preset)
    ideal = None
    if with_ideal and demo.mode == "closed-loop":
        ideal = ideal_loop(params, demo.reference, demo.start, period_s=demo.controller.period_s)
    t = tracking_errors(demo)[0]
    record = demo.controller.record
    pump = np.array(demo.record.pump) if demo.record.pump else np.zeros((0, 4))
    load = demo.record.load()[1]
    summary: dict = {
        "machine": demo.preset, "mode": demo.mode, "clock": demo.clock,
        "bus": f"{'modelled ' if demo.clock == 'lockstep' else 'in-process, load at '}250 kbit/s",
        "duration_s": demo.duration_s, "reference_s": demo.reference.duration_s,
        "functions": function_figures(demo, ideal),
        "scaled_s": _held_s(t, np.array(record["scale"][:t.size]) < 1.0),
        "pump_flow_limited_s": _held_s(pump[:, 0], pump[:, 3]) if len(pump) else 0.0,
        "pump_flow_l_min_mean": float(pump[:, 2].mean()) if len(pump) else math.nan,
        "pump_flow_l_min_max": float(pump[:, 2].max()) if len(pump) else math.nan,
        "pump_pressure_bar_mean": float(pump[:, 1].mean()) if len(pump) else math.nan,
        "pump_pressure_bar_max": float(pump[:, 1].max()) if len(pump) else math.nan,
        "bus_load_mean": float(load.mean()) if load.size else 0.0,
        "bus_load_max_100ms": float(load.max()) if load.size else 0.0,
        "frames": demo.record.frames,
    }
    counts = demo.controller.summary()
    summary["controller"] = {key: counts[key] for key in demo.controller.counts}
    summary["controller_events"] = counts["events"]
    summary["faults"] = [f"{t:.2f} s {what}" for t, what in demo.schedule.started]
    summary["valves"] = {f"valve-{i}": {key: v.summary()[key] for key in ("timeouts", "latched", "state", "exit_code")}
                         | {"dtcs": " ".join(f"{s}/{f}" for s, f in v.summary()["active_dtcs"]) or "-"}
                         for i, v in enumerate(demo.emulator.valves)}
    if demo.clock == "lockstep":
        summary["lockstep_realtime_factor"] = demo.duration_s / demo.wall_s if demo.wall_s else math.nan
        if demo.link is not None:
            summary["bus_load_link"] = demo.link.busy_time_s / demo.duration_s
    else:
        machine = demo.stats.get("machine")
        if machine is not None and len(machine.lateness):
            lateness = percentiles_us(np.asarray(machine.lateness))
            summary |= {"machine_tick_lateness_p50_us": lateness["p50"],
                        "machine_tick_lateness_p99_us": lateness["p99"],
                        "machine_overruns": machine.overruns + machine.skipped}
    return summary
