"""The demo's tracking errors equal the errors of the plant's true states, for every drive.

The demo judges the controller's view: the reference at each law step against the
signal it received. The check here rebuilds those errors from the other end: the
reference parsed from the demo's own JSON, evaluated at each law step's time, against
the plant's true (unquantised) sensor signal at the plant tick whose frame that law step
used, the last tick before it (the frame leaves at the tick and arrives within the
cycle). Both sides then differ only by the DBC's rounding of the received value, at
most half its resolution, and so do their maxima, RMS values and final values.
"""
import json

import numpy as np
import pytest

from hydrahil.cli import main
from hydrahil.controllers.references import parse_reference
from hydrahil.drives import DRIVES
from hydrahil.nodes.controller_node import ControllerNode
from hydrahil.nodes.plant_node import PlantNode

#: Virtual run time per drive [s]: the arm's default reference starts moving at 2 s.
DURATIONS = {"arm2": 3.0}


def _demo(model, monkeypatch, capsys):
    """The demo's JSON and the nodes it ran."""
    nodes = {}
    for cls, role in ((PlantNode, "plant"), (ControllerNode, "controller")):
        def start(self, *args, _original=cls.start, _role=role, **kwargs):
            nodes[_role] = self
            return _original(self, *args, **kwargs)
        monkeypatch.setattr(cls, "start", start)
    duration = DURATIONS.get(model, 1.5)
    code = main(["demo", "--model", model, "--clock", "virtual", "--json", "--duration", str(duration),
                 "--plot", "none"])
    assert code == 0
    return json.loads(capsys.readouterr().out), nodes["plant"], nodes["controller"]


def true_errors(summary, plant, controller):
    """Per tracked signal: reference - true plant signal at the law-step times, and the resolution."""
    law_t = controller.trace.time
    offset = controller.t_ref0 - plant.t0  # plant-trace time of the reference's start [s]
    tick = np.searchsorted(plant.trace.time, law_t + offset, side="right") - 1
    assert tick.min() >= 0
    reference = parse_reference(summary["reference"])(law_t)
    names = plant.drive.tracked_signals()
    reference = np.asarray(reference, dtype=float).reshape(len(names), -1).T
    return {name: (reference[:, i] - plant.trace[name][tick], controller.codec.signal(name).scale)
            for i, name in enumerate(names)}


@pytest.mark.parametrize("model", sorted(DRIVES))
def test_demo_errors_equal_the_errors_of_the_true_states(model, monkeypatch, capsys):
    summary, plant, controller = _demo(model, monkeypatch, capsys)
    errors = true_errors(summary, plant, controller)
    as_list = (lambda v: list(v)) if len(errors) > 1 else (lambda v: [v])
    reported_max, reported_rms = as_list(summary["max_error"]), as_list(summary["rms_error"])
    assert len(reported_max) == len(errors) == len(reported_rms)
    for (name, (e, resolution)), max_error, rms_error in zip(errors.items(), reported_max, reported_rms,
                                                              strict=True):
        tolerance = resolution / 2 + 1e-12
        print(f"{model} {name}: max {max_error:.6g} (true {np.abs(e).max():.6g}), "
              f"rms {rms_error:.6g} (true {np.sqrt(np.mean(e ** 2)):.6g}) [{controller.trace.unit(name)}]")
        assert np.abs(e).max() > 10 * tolerance  # the run tracked something
        assert max_error == pytest.approx(np.abs(e).max(), abs=tolerance)
        assert rms_error == pytest.approx(np.sqrt(np.mean(e ** 2)), abs=tolerance)
    _first, (e, resolution) = next(iter(errors.items()))
    assert summary["final_error_m"] == pytest.approx(e[-1], abs=resolution / 2 + 1e-12)
