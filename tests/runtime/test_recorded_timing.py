"""``demo --latency-from`` as a function (:func:`hydrahil.commands.demo.recorded_timing`): a
spec's reference may be a :class:`~hydrahil.controllers.reference_base.Reference` object as
well as its text, and both give the recording the same figures."""
from __future__ import annotations

import contextlib
import io
import math

import pytest

from hydrahil.cli import main
from hydrahil.commands.demo import recorded_timing
from hydrahil.controllers.references import parse_reference
from hydrahil.run_spec import RunSpec


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> str:
    """A 0.3 s lockstep demo's frames, recorded."""
    log = tmp_path_factory.mktemp("recorded") / "demo.log"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["demo", "--clock", "virtual", "--duration", "0.3", "--plot", "none", "--log", str(log),
                     "--json"]) == 0
    return str(log)


def test_a_reference_object_gives_the_figures_of_its_text(recording):
    by_text = RunSpec(clock="virtual", duration_s=0.3, reference="step:0.05", latency_from=recording)
    by_object = RunSpec(clock="virtual", duration_s=0.3, reference=parse_reference("step:0.05"),
                        latency_from=recording)
    _, _, figures_text = recorded_timing(by_text)
    _, timing, figures_object = recorded_timing(by_object)
    assert math.isfinite(figures_text["itse_recorded"]) and figures_text["itse_recorded"] > 0
    assert figures_object == figures_text
    assert len(timing["controller"].delay_samples_s) > 100     # the recording's reactions, 1 kHz for 0.3 s
