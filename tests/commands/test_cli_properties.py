"""Every number the CLI takes has a range: anything outside gives one ``error:`` line and exit 2, before any run."""
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hydrahil.cli import main
from hydrahil.drives import VALVE_CYLINDER
from hydrahil.run_spec import RANGES, TRACE_TICKS_LIMIT, x0_range

#: (command line before the option, option, RANGES entry, SI units per option unit)
OPTIONS = [
    (["demo"], "--duration", "duration_s", 1.0),
    (["demo"], "--cycle-ms", "cycle_s", 1e-3),
    (["demo"], "--stale-cycles", "stale_cycles", 1.0),
    (["demo"], "--echo-count", "echo_count", 1.0),
    (["demo"], "--seed", "seed", 1.0),
    (["demo"], "--link-bitrate", "bitrate", 1.0),
    (["demo"], "--latency-us", "latency_s", 1e-6),
    (["demo"], "--jitter-us", "jitter_s", 1e-6),
    (["demo"], "--drop", "drop", 1.0),
    (["demo"], "--corrupt", "corrupt", 1.0),
    (["plant", "-i", "virtual"], "--duration", "duration_s", 1.0),
    (["plant", "-i", "virtual"], "--timeout-cycles", "timeout_cycles", 1.0),
    (["plant", "-i", "virtual"], "--spin-us", "spin_s", 1e-6),
    (["plant", "-i", "virtual"], "--rt-priority", "rt_priority", 1.0),
    (["plant", "-i", "virtual"], "--cpu", "cpu", 1.0),
    (["plant", "-i", "virtual"], "--timer-slack-ns", "timer_slack_ns", 1.0),
    (["plant", "-i", "virtual"], "--bitrate", "bus_bitrate", 1.0),
    (["controller", "-i", "virtual"], "--data-bitrate", "bus_data_bitrate", 1.0),
    (["sweep"], "--seeds", "count", 1.0),
    (["sweep"], "--chunk", "count", 1.0),
    (["sweep"], "--latency-us", "latency_s", 1e-6),
    (["sweep"], "--jitter-us", "jitter_s", 1e-6),
    (["sweep"], "--duration", "study_duration_s", 1.0),
    (["matrix", "check"], "--bitrate", "bitrate", 1.0),
    (["controller", "-i", "virtual"], "--cycle-ms", "cycle_s", 1e-3),
    (["controller", "-i", "virtual"], "--stale-cycles", "stale_cycles", 1.0),
    (["study"], "--duration", "study_duration_s", 1.0),
    (["study"], "--seed", "seed", 1.0),
    (["study"], "--bitrates", "bitrate", 1.0),
    (["study"], "--cycles-ms", "cycle_s", 1e-3),
    (["study"], "--resolutions", "resolution", 1.0),
    (["busload"], "--bitrate", "bitrate", 1.0),
    (["tune", "check"], "--dt", "cycle_s", 1.0),
    (["tune", "pso"], "--agents", "count", 1.0),
    (["tune", "pso"], "--iterations", "count", 1.0),
    (["tune", "pso"], "--seed", "seed", 1.0),
    (["tune", "pso"], "--duration", "study_duration_s", 1.0),
    (["tune", "pso"], "--workers", "workers", 1.0),
]


def outside(bound, scale: float):
    """Texts of numbers outside ``bound`` in option units, and texts that are no number of its kind."""
    low, high = bound.low / scale, bound.high / scale
    margin_low, margin_high = max(abs(low), 1.0) * 1e-6, max(abs(high), 1.0) * 1e-6
    below = st.floats(max_value=low if bound.open_low else low - margin_low, allow_nan=False)
    above = st.floats(min_value=high + margin_high, allow_nan=False)
    texts = [below.map(repr), above.map(repr), st.sampled_from(["nan", "inf", "-inf", "", "one", "1;5", "0x"])]
    if bound.integer:
        texts.append(st.integers(max_value=math.ceil(low) - 1).map(str))
        texts.append(st.integers(min_value=math.floor(high) + 1).map(str))
        texts.append(st.floats(min_value=low, max_value=high).filter(lambda v: v != int(v)).map(repr))
    return st.one_of(*texts)


@pytest.fixture()
def no_runs(monkeypatch):
    """Fail the test if anything starts a loop."""
    def refuse(*args, **kwargs):
        raise AssertionError("a run started")
    for target in ("hydrahil.lockstep_run.drive_nodes", "hydrahil.runtime.realtime.run_realtime",
                   "hydrahil.commands.demo.run_pair", "hydrahil.study.run_study"):
        monkeypatch.setattr(target, refuse)


def exit_code_and_stderr(argv, capsys) -> tuple[int, str]:
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err


def assert_refused(argv, capsys, fragment: str = "") -> None:
    code, err = exit_code_and_stderr(argv, capsys)
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, (argv, code, err)
    assert "Traceback" not in err
    assert len(lines) == 1 and lines[0].startswith("error:"), (argv, err)
    assert fragment in lines[0], (argv, lines[0])


@pytest.mark.parametrize("prefix, option, name, scale", OPTIONS, ids=[f"{p[0]}{o}" for p, o, _, _ in OPTIONS])
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_out_of_range_numbers_are_refused(prefix, option, name, scale, data, capsys, no_runs):
    text = data.draw(outside(RANGES[name], scale))
    assert_refused([*prefix, f"{option}={text}"], capsys, option)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(x0=st.one_of(st.floats(max_value=-1e-6), st.floats(min_value=0.500001), st.just(math.nan)))
def test_initial_position_outside_the_stroke_is_refused(x0, capsys, no_runs):
    assert not x0_range(VALVE_CYLINDER).contains(x0)
    assert_refused(["plant", "-i", "virtual", f"--x0={x0!r}"], capsys, "x0")


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(value=st.one_of(st.floats(min_value=1.000001e12), st.floats(max_value=-1.000001e12),
                       st.sampled_from(["nan", "inf", "-inf", "heavy", ""])))
def test_parameter_overrides_must_be_finite_numbers(value, capsys, no_runs):
    assert_refused(["demo", "--param", f"m={value}"], capsys, "--param m")


@pytest.mark.parametrize("argv, fragment", [
    (["demo", "--model", "eha", "--gains", "eq35"], "takes no printed gain set"),
    (["demo", "--gains", "eq35"], "robust-pi"),  # the default law designs its gains
    (["demo", "--law", "robust-pi-printed", "--gains", "eq36"], "choose from: eq35, eq39"),
    (["controller", "-i", "virtual", "--model", "arm2", "--gains", "eq39"], "takes no printed gain set"),
    (["tune", "check", "--gains", "eq36"], "choose from: eq35, eq39"),
    (["demo", "--law", "magic"], "unknown law"),
])
def test_law_options_are_checked_against_the_law(argv, fragment, capsys, no_runs):
    assert_refused(argv, capsys, fragment)


def test_printed_gain_sets_come_from_the_law_class():
    from hydrahil.controllers.robust_pi import PRINTED_GAINS, RobustPIPrinted
    assert set(RobustPIPrinted.printed_gain_sets) == set(PRINTED_GAINS)
    assert VALVE_CYLINDER.law_class("robust-pi").printed_gain_sets == ()


def test_a_trace_too_long_for_memory_is_refused(capsys, no_runs):
    seconds = TRACE_TICKS_LIMIT * 1e-3 * 1.5  # at the valve cylinder's 1 ms cycle
    assert_refused(["demo", "--clock", "virtual", "--duration", f"{seconds:g}", "--plot", "none"], capsys,
                   "ticks of trace")


def test_every_range_is_in_the_help(capsys):
    with pytest.raises(SystemExit):
        main(["demo", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    for text in (RANGES["cycle_s"].text(1e-3, "ms"), RANGES["seed"].text(), RANGES["bitrate"].text(),
                 RANGES["duration_s"].text()):
        assert text in help_text, text


def test_a_bus_bit_rate_of_5_is_refused(capsys, no_runs):
    assert_refused(["plant", "-i", "virtual", "-b", "5"], capsys, "-b/--bitrate: must be 5000..1000000 bit/s")
