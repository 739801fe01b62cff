"""One ``hydrahil demo --machine`` run from its options: build, run, summary, figure."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from hydrahil.machine.demo import build_machine_demo, parse_timed_fault, run_machine_lockstep, run_machine_realtime
from hydrahil.machine.demo_summary import machine_summary


def run_machine_demo(preset_name: str, mode: str, lockstep: bool, faults: Sequence[str] = (), seed: int = 0,
                     duration_s: float | None = None, plot: Path | None = None) -> dict:
    """Run ``preset_name``'s cycle in ``mode`` (lockstep or real time) with ``faults``
    (``KIND:FUNCTION[@START_S]``); the summary, the figure written to ``plot`` when given."""
    timed = [parse_timed_fault(text, preset_name) for text in faults]
    demo = build_machine_demo(preset_name, mode, timed, seed=seed, duration_s=duration_s)
    if lockstep:
        run_machine_lockstep(demo, seed)
    else:
        run_machine_realtime(demo)
    summary = machine_summary(demo)
    if plot is not None:
        from hydrahil.machine.demo_plot import plot_machine_run
        title = f"{preset_name} {mode} over a 250 kbit/s J1939 bus ({demo.clock})"
        summary["plot"] = str(plot_machine_run(demo, plot, title))
    return summary


def machine_demo_outcome(summary: dict) -> tuple[int, str | None]:
    """Exit code and ``error:`` text of a finished run: 1 when the controller never sent a command
    or never started its reference (the run did not do its job)."""
    counts = summary["controller"]
    if counts["commands_sent"] == 0:
        return 1, "the machine controller sent no section command"
    if counts["ticks"] == 0 or summary["reference_s"] <= 0 or not summary["functions"]:
        return 1, "the machine controller never ran"
    return 0, None
