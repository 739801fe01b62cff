"""``bench.excavator --whole``: the two-process runs' medians and ratios (no timing asserted here)."""
import pytest

from bench import excavator


def run(late_p99, echo_p99, sleeper_p99):
    return {"tick_lateness_us": {"p50": 5.0, "p99": late_p99}, "echo_round_trip_us": {"p99": echo_p99},
            "sleeper_lateness_us": {"p99": sleeper_p99}, "lateness_p99_to_echo_p99": late_p99 / echo_p99,
            "lateness_p99_to_sleeper_p99": late_p99 / sleeper_p99}


def test_medians_are_taken_per_figure_over_the_runs_not_skipped():
    runs = [run(10.0, 100.0, 50.0), {"skipped": "no namespaces"}, run(30.0, 200.0, 60.0), run(20.0, 400.0, 40.0)]
    medians = excavator.two_process_medians(runs)
    assert medians["lateness p99"] == 20.0 and medians["echo p99"] == 200.0 and medians["sleeper p99"] == 50.0
    assert medians["lateness p99 / echo p99"] == pytest.approx(0.1)            # the median of the ratios
    assert medians["lateness p99 / sleeper p99"] == pytest.approx(0.5)
    assert excavator.two_process_medians([{"skipped": "no namespaces"}]) == {}


def test_no_runs_is_an_error_line(capsys):
    assert excavator.main(["--whole", "--runs", "0"]) == 2
    assert capsys.readouterr().err.startswith("error:")
