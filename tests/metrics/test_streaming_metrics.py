"""Running tracking figures (no trace kept) equal the trace-based ones of the same run."""
import math

import numpy as np
import pytest

from hydrahil.bus.link import CanLink
from hydrahil.controllers import make_law
from hydrahil.controllers.references import parse_reference
from hydrahil.drives import VALVE_CYLINDER, get_drive
from hydrahil.metrics import performance
from hydrahil.metrics.latency import percentiles_us
from hydrahil.metrics.report import tracking_summary
from hydrahil.metrics.streaming import DurationHistogram, TrackingAccumulator
from hydrahil.nodes.controller_node import ControllerNode
from hydrahil.nodes.factory import load_matrix
from hydrahil.nodes.plant_node import PlantNode
from hydrahil.runtime.lockstep import drive_nodes

KEYS = ("itse", "mse_mm2", "overshoot_pct", "settling_time_s", "final_error", "max_error", "rms_error",
        "bound_violations")


def _run(drive, reference: str, duration: float = 0.6, record: bool = True):
    codec = load_matrix(drive)
    plant = PlantNode(drive, codec, drive.make_plant(), record=False)
    controller = ControllerNode(drive, codec, make_law(drive.default_law, drive, 1e-3), parse_reference(reference),
                                record=record)
    drive_nodes({"plant": plant, "controller": controller}, CanLink(1_000_000, seed=3), duration=duration)
    return controller


def _assert_equal(streamed: dict, traced: dict):
    for key in KEYS:
        a, b = np.atleast_1d(streamed[key]), np.atleast_1d(traced[key])
        assert a == pytest.approx(b, rel=1e-9, abs=1e-15), key


@pytest.mark.parametrize("reference", ["step:0.1", "step:0.08@0.1", "sine:0.02:5", "multistep:0.02,0.06@0.2"])
def test_running_figures_equal_the_trace_figures_of_a_lockstep_run(reference):
    controller = _run(VALVE_CYLINDER, reference)
    assert len(controller.trace) > 500 and controller.tracking.n == len(controller.trace)
    traced = tracking_summary(controller)
    _assert_equal(controller.tracking.figures(), traced)


def test_two_axes_and_bounds_equal_the_trace_figures():
    drive = get_drive("arm2")
    controller = _run(drive, drive.default_reference, duration=0.4)
    _assert_equal(controller.tracking.figures(), tracking_summary(controller))


def test_summary_without_a_trace_reports_the_running_figures():
    traced = _run(VALVE_CYLINDER, "step:0.1")
    untraced = _run(VALVE_CYLINDER, "step:0.1", record=False)
    assert len(untraced.trace) == 0
    assert tracking_summary(untraced) == traced.tracking.figures()
    _assert_equal(tracking_summary(untraced), tracking_summary(traced))


def test_settling_time_across_a_reference_change_matches_the_sampled_definition():
    t = np.arange(0.0, 1.0, 1e-3)
    r = np.where(t >= 0.3, 0.1, 0.0)
    x = np.where(t >= 0.3, 0.1 * (1 - np.exp(-(t - 0.3) / 0.05)), 0.0)
    acc = TrackingAccumulator(1, [(-0.01, 0.05)])
    for ti, ri, xi in zip(t, r, x, strict=False):
        acc.add(float(ti), (float(ri),), (float(xi),))
    f = acc.figures()
    assert f["settling_time_s"] == pytest.approx(performance.settling_time(t, x, 0.1))
    assert f["itse"] == pytest.approx(performance.itse(t, r - x), rel=1e-12)
    assert f["overshoot_pct"] == 0.0
    assert f["bound_violations"] == np.count_nonzero(x > 0.05) > 0
    assert f["final_error"] == pytest.approx(0.1 * math.exp(-0.699 / 0.05), rel=1e-6)


def test_duration_histogram_percentiles_match_numpy_to_the_bin_width():
    rng = np.random.default_rng(7)
    samples = np.concatenate([rng.gamma(3.0, 20e-6, 20000), [0.0, -1e-6, 3.5e-3, 0.7, 5.0]])
    hist = DurationHistogram()
    for s in samples:
        hist.append(float(s))
    got, want = hist.percentiles_us((0, 50, 90, 99)), percentiles_us(samples, (0, 50, 90, 99))
    assert got["n"] == want["n"] == len(samples) == len(hist)
    assert got["max"] == want["max"]
    for p in ("p50", "p90", "p99"):
        assert got[p] == pytest.approx(want[p], abs=0.1)
    assert got["p0"] == pytest.approx(0.05)  # negatives count in the first bin
    assert len(hist.counts) == DurationHistogram.FINE_BINS + DurationHistogram.COARSE_BINS


def test_untraced_nodes_keep_no_sample_per_tick():
    from hydrahil.metrics.report import plant_summary
    from hydrahil.runtime.realtime import TickStats

    codec = load_matrix(VALVE_CYLINDER)
    plant = PlantNode(VALVE_CYLINDER, codec, VALVE_CYLINDER.make_plant(), record=False)
    assert isinstance(plant.latencies, DurationHistogram)
    for d in (120e-6, 80e-6, 100e-6):
        plant.latencies.append(d)
    summary = plant_summary(plant, TickStats(lateness=DurationHistogram()))
    assert summary["plant_round_trip_us"]["p50"] == pytest.approx(100.0, abs=0.1)
    assert summary["plant_round_trip_us"]["n"] == 3
