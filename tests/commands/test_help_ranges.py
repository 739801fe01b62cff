"""Every numeric option of every subcommand shows in ``--help`` the range its type enforces, and every
range a help shows is one its option's type enforces: help and checks come from one ``RANGES`` entry."""
import argparse
import re

import pytest

from hydrahil.cli import _command_parsers, build_parser
from hydrahil.commands.common import RangeListType, RangeType, output_file

#: Numeric options whose range is not one number pair, and where their help says what bounds them.
RANGE_ELSEWHERE = {"--x0": "within that signal's DBC range"}
#: A range as ``Range.text`` writes it: ``1..127``, ``0.5..100 ms``, ``> 0 and <= 500 s``.
RANGE_TEXT = re.compile(r"(?:> )?-?\d[\w.+-]*(?:\.\.| and <= )-?\d[\w.+-]*")


def numeric_options():
    """``(command words, action)`` of every option of every (sub)command that takes a number."""
    for words, parser in _command_parsers(build_parser()).items():
        for action in parser._actions:
            if action.option_strings and not isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
                yield " ".join(words), action


def shown_help(action: argparse.Action) -> str:
    """The action's help as ``--help`` prints it (``%(default)s`` filled in, whitespace folded)."""
    text = (action.help or "") % {**vars(action), "default": action.default}
    return " ".join(text.split())


OPTIONS = list(numeric_options())


@pytest.mark.parametrize("command, action", OPTIONS, ids=[f"{c} {a.option_strings[-1]}" for c, a in OPTIONS])
def test_help_shows_the_range_the_type_enforces(command, action):
    help_text = shown_help(action)
    if isinstance(action.type, (RangeType, RangeListType)):
        assert action.type.text in help_text, (command, action.option_strings, help_text)
        shown = RANGE_TEXT.findall(help_text)   # the numbers of each range shown, without the unit
        assert all(action.type.text.startswith(numbers) for numbers in shown), (command, help_text)
        return
    assert action.type in (None, output_file) or action.option_strings[-1] in RANGE_ELSEWHERE, \
        f"{command} {action.option_strings[-1]}: a typed value (a number?) with no range"
    if action.option_strings[-1] in RANGE_ELSEWHERE:
        assert RANGE_ELSEWHERE[action.option_strings[-1]] in help_text
    assert not RANGE_TEXT.findall(help_text), f"{command} {action.option_strings[-1]} shows a range it does not check"


def test_every_subcommand_has_numeric_options_under_the_walk():
    # the walk reaches every leaf command, the nested ones too
    commands = {command for command, action in OPTIONS if isinstance(action.type, (RangeType, RangeListType))}
    assert {"demo", "plant", "controller", "study", "sweep", "busload", "tune check", "tune sca", "tune pso",
            "matrix check"} <= commands


def test_the_range_pattern_finds_every_shape_of_range():
    from hydrahil.run_spec import RANGES
    for name, bound in RANGES.items():
        for scale, unit in ((1.0, None), (1e-3, "ms"), (1e-6, "us")):
            text = bound.text(scale, unit)
            assert RANGE_TEXT.findall(text) == [text.removesuffix(f" {unit or bound.unit}")], (name, text)


@pytest.mark.parametrize("words", [words for words in _command_parsers(build_parser()) if words])
def test_every_subcommand_describes_itself(words):
    parser = _command_parsers(build_parser())[words]
    assert parser.description and len(parser.description) > 40, words


def test_the_demos_duration_help_names_the_trace_limit_it_refuses_beyond():
    from hydrahil.errors import ConfigError
    from hydrahil.run_spec import TRACE_TICKS_LIMIT, RunSpec

    duration = next(a for c, a in OPTIONS if c == "demo" and "--duration" in a.option_strings)
    longest = TRACE_TICKS_LIMIT * 1e-3
    assert f"at most {TRACE_TICKS_LIMIT} ticks of trace, {longest:g} s at a 1 ms cycle" in shown_help(duration)
    RunSpec(duration_s=longest).check_trace(1e-3)
    with pytest.raises(ConfigError, match="ticks of trace"):
        RunSpec(duration_s=longest * 1.001).check_trace(1e-3)


def test_a_study_duration_in_its_range_fits_the_trace_at_the_shortest_cycle():
    from hydrahil.run_spec import RANGES, RunSpec
    RunSpec(duration_s=RANGES["study_duration_s"].high).check_trace(RANGES["cycle_s"].low)


def test_the_scenario_example_in_the_help_loads(tmp_path):
    from hydrahil.faults import load_scenario

    scenario = next(a for c, a in OPTIONS if c == "demo" and "--scenario" in a.option_strings)
    example = shown_help(scenario).split("e.g. ", 1)[1]
    path = tmp_path / "example.toml"
    path.write_text("[[fault]]\n" + "\n".join(example.split(", ")) + "\n")
    (fault,) = load_scenario(path)
    assert (fault.kind, fault.start_s, fault.duration_s, fault.options["sender"]) == ("drop", 1.0, 0.05, "controller")
