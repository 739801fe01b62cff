"""Reference text forms: values over time, round trip of the text, refusal of bad input."""
import math

import numpy as np
import pytest

from hydrahil.controllers.references import FORMS, parse_reference
from hydrahil.errors import ConfigError


def test_step_default_time_and_delayed_step():
    now = parse_reference("step:0.1")
    assert now(0.0) == 0.1 and now(5.0) == 0.1
    later = parse_reference("step:0.1@0.5")
    assert later(0.4999) == 0.0 and later(0.5) == 0.1
    assert later.breaks(1.0) == [0.5] and later.breaks(0.3) == []


def test_sine_defaults_stay_inside_the_stroke():
    amp = 0.05
    ref = parse_reference(f"sine:{amp}")
    t = np.linspace(0.0, 2.0, 2001)
    r = ref(t)
    assert r.min() >= -1e-12 and r.max() <= 2 * amp + 1e-12
    assert ref(0.25) == pytest.approx(2 * amp)          # 1 Hz: crest at a quarter period


def test_sine_with_frequency_and_offset():
    ref = parse_reference("sine:0.02:2:0.1")
    t = np.array([0.0, 0.125, 0.375])
    expected = 0.1 + 0.02 * np.sin(2 * math.pi * 2.0 * t)
    assert np.allclose(ref(t), expected)


def test_multistep_holds_each_level_and_cycles():
    ref = parse_reference("multistep:0.05,0.1,0.02@0.5")
    samples = [ref(t) for t in (0.0, 0.49, 0.5, 1.0, 1.49, 1.5)]
    assert samples == [0.05, 0.05, 0.1, 0.02, 0.02, 0.05]
    assert ref.breaks(1.6) == [0.5, 1.0, 1.5]
    assert parse_reference("multistep:0.1,0.2")(1.0) == 0.2   # default period 1 s


def test_text_is_kept_and_array_calls_match_scalar_calls():
    for text in ("step:0.1@0.2", "sine:0.05:1.5", "multistep:0.01,0.03@0.25"):
        ref = parse_reference(text)
        assert ref.text == text
        t = np.linspace(0.0, 1.0, 41)
        assert np.allclose(ref(t), [ref(float(x)) for x in t])


@pytest.mark.parametrize("text", [
    "", "step", "step:", "step:abc", "step:0.1@-1", "step:0.1@x", "step:inf",
    "sine:", "sine:0.1:0", "sine:0.1:-2", "sine:0.1:1:0:9", "sine:a",
    "multistep:", "multistep:0.1,,0.2", "multistep:0.1@0", "ramp:0.1",
])
def test_bad_text_raises_config_error_listing_the_forms(text):
    with pytest.raises(ConfigError) as info:
        parse_reference(text)
    message = str(info.value)
    assert "\n" not in message
    assert FORMS in message
    assert isinstance(info.value, ValueError)
