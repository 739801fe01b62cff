"""Faulted lockstep runs for the fault tests: one call, the session, the link and every frame."""
from __future__ import annotations

from hydrahil.bus.link import TX_QUEUE_DEPTH
from hydrahil.faults import parse_fault
from hydrahil.lockstep_run import run_lockstep
from hydrahil.run_spec import LinkSpec, RunSpec


class FrameList:
    """A python-can listener that keeps every frame."""

    def __init__(self):
        self.frames = []

    def on_message_received(self, msg):
        self.frames.append(msg)


def run_faulted(*faults, duration=0.3, timeout_cycles=3, stale_cycles=3, trigger="event", bitrate=1_000_000,
                tx_queue_depth=TX_QUEUE_DEPTH, logger=None, record=False, **link_options):
    """Plant and controller in lockstep with ``faults`` (command-line form); returns (session, link, frames).

    The run is the one ``hydrahil demo --clock virtual`` makes of the same options.
    """
    spec = RunSpec(reference="step:0.05", trigger=trigger, stale_cycles=stale_cycles, timeout_cycles=timeout_cycles,
                   record=record, clock="virtual", duration_s=duration, faults=tuple(parse_fault(f) for f in faults),
                   link=LinkSpec(bitrate, seed=1, tx_queue_depth=tx_queue_depth, **link_options))
    frames = logger or FrameList()
    run = run_lockstep(spec, logger=frames)
    return run.faults, run.link, frames


def reactions(session) -> dict:
    """Measured cycles by reaction name (None: not measured), and each one's verdict."""
    return {w.reaction: (w.measured, w.verdict) for w in session.monitor.watches}
