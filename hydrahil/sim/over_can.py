"""One lockstep run of a drive and a law over a modelled CAN link, by names.

The same nodes, DBC codec (quantisation, E2E) and python-can messages as a real-time
run, on a :class:`~hydrahil.bus.link.CanLink` at the given bit rate in virtual time.
"""
from __future__ import annotations

import numpy as np

from hydrahil.bus.link import CanLink
from hydrahil.metrics.tracking import axis_errors
from hydrahil.nodes.factory import build_controller_node, build_plant_node
from hydrahil.runtime.lockstep import run_lockstep

BITRATE = 1_000_000


def run_over_can(model: str, law: str, reference, duration_s: float, params: dict | None = None,
                 law_options: dict | None = None, bitrate: int = BITRATE, seed: int = 0,
                 configure=None):
    """Run ``law`` against the ``model`` emulator for ``duration_s`` [s] of virtual time.

    Parameters
    ----------
    model, law : str
        Drive and law names (see :mod:`hydrahil.drives`).
    reference : Reference or str
        Position reference [m].
    duration_s : float
        Virtual run time [s].
    params : dict, optional
        Plant parameter overrides (SI); the law keeps the nominal model.
    law_options : dict, optional
        Keyword options of the law.
    bitrate : int
        Bit rate of the modelled link [bit/s].
    seed : int
        Seed of the link model.
    configure : callable, optional
        ``configure(law)`` before the run (set gains a constructor does not take).

    Returns
    -------
    plant, controller : PlantNode, ControllerNode
        The nodes after the run (traces, counters, states).
    """
    plant = build_plant_node(model, params=params or {}, record=False)
    controller = build_controller_node(model, law, reference, law_options=law_options)
    if configure is not None:
        configure(controller.law)
    run_lockstep({"plant": plant, "controller": controller}, CanLink(bitrate, seed=seed), duration_s)
    return plant, controller


def measured_errors(controller) -> tuple[np.ndarray, np.ndarray]:
    """``(t, r - x)`` of the first tracked axis from the controller's trace [s, unit of the signal]."""
    t, errors = axis_errors(controller.trace)
    return t, errors[controller.trace.tracked()[0]]
