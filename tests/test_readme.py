"""README.md against the code it describes: reference forms, operating points, what CI runs."""
from __future__ import annotations

import json
import re
from pathlib import Path

from hydrahil.cli import main
from hydrahil.controllers.references import FORMS

REPO = Path(__file__).resolve().parent.parent
README = (REPO / "README.md").read_text()


def paragraph_with(text: str) -> str:
    """The README paragraph holding ``text``, lines joined."""
    for block in README.split("\n\n"):
        if text in block:
            return " ".join(block.split())
    raise AssertionError(f"README has no paragraph with {text!r}")


def test_every_reference_form_the_parser_takes_is_in_the_readme():
    forms = [re.sub(r"\s*\(.*\)$", "", form.strip()) for form in FORMS.split(", ")]
    assert {f.partition(":")[0] for f in forms} >= {"step", "sine", "multistep", "smoothstep", "REF1|REF2|..."}
    references = paragraph_with("References")
    for form in forms:
        assert f"`{form}`" in references, form


def test_tune_check_point_count_is_the_readmes(capsys):
    assert main(["tune", "check", "--gains", "eq39", "--json"]) == 0
    points = json.loads(capsys.readouterr().out)["points"]
    assert f"verdict over {points} operating points" in paragraph_with("hydrahil tune check")


def test_readme_names_every_step_of_the_ci_script():
    steps = re.findall(r'^echo "\+ (.*)"$', (REPO / ".ci" / "run").read_text(), flags=re.M)
    assert steps and steps[0] == "$command"  # the README's test command, verbatim
    ci = paragraph_with("bash .ci/run")
    assert "exactly" not in ci
    for step in steps[1:]:
        words = [w for w in step.split() if "=" not in w]          # no environment assignments
        command = " ".join(words).replace(".venv/bin/python", "python")
        assert command in ci, (command, ci)


def console_block(first_line_starts: str) -> list[str]:
    """The README's fenced ``console`` block whose first line starts with ``first_line_starts``."""
    for block in re.findall(r"^```console\n(.*?)^```", README, flags=re.M | re.S):
        if block.startswith(first_line_starts):
            return block.rstrip("\n").splitlines()
    raise AssertionError(f"README has no console block starting {first_line_starts!r}")


def indented_block_after(text: str) -> list[str]:
    """The lines of the 4-space indented block that follows the README line holding ``text``."""
    lines = README.splitlines()
    start = next(i for i, line in enumerate(lines) if text in line) + 1
    while not lines[start].startswith("    "):
        start += 1
    block = []
    for line in lines[start:]:
        if not line.startswith("    "):
            break
        block.append(line[4:])
    return block


def printed_with_digits(readme_number: str, value: float) -> str:
    """``value`` printed with as many mantissa digits as ``readme_number`` (``5.5755e-06``)."""
    digits = len(readme_number.split("e")[0].split(".")[1])
    return f"{value:.{digits}e}"


def test_topology_table_is_what_bench_topology_price_prints():
    from bench.topology_price import format_rows, rows

    assert console_block("loop ") == format_rows(rows(3.0)).splitlines()


def test_itse_of_the_bound_and_the_native_matrix_are_the_demos(capsys):
    sentence = paragraph_with("tracks the 0.1 m step with ITSE")
    bound, native = re.search(r"ITSE (\S+) \(native matrix: (\S+)\)", sentence).groups()
    figures = {}
    for name, extra in (("bound", ["--binding", "tests/data/foreign_cylinder.toml"]), ("native", [])):
        assert main(["demo", "--clock", "virtual", "--duration", "1.5", "--plot", "none", "--json", *extra]) == 0
        figures[name] = json.loads(capsys.readouterr().out)
    assert bound == printed_with_digits(bound, figures["bound"]["itse"])
    assert native == printed_with_digits(native, figures["native"]["itse"])
    settles = re.search(r"settles in (\S+) s", sentence).group(1)
    assert settles == f"{figures['bound']['settling_time_s']:.3f}"


def test_the_study_block_is_rows_the_study_prints(capsys):
    command = " ".join(indented_block_after("`hydrahil study` sweeps bit rate")).replace("\\", " ").split()
    assert command[:2] == ["hydrahil", "study"]
    assert main([*command[1:], "--plot", "none"]) == 0
    printed = [line.rstrip() for line in capsys.readouterr().out.splitlines()]
    shown = indented_block_after("prints (abridged: 3 of its 8 rows")
    assert shown[0] == printed[0] and shown[-1] == printed[-1] == f"{len(printed) - 2} points, 2 unstable"
    assert f"abridged: {len(shown) - 2} of its {len(printed) - 2} rows" in README
    for line in shown[1:-1]:   # each row whole, or cut where the README says (at the note's ';')
        assert any(row == line or row.startswith(line + ";") for row in printed[1:-1]), line


def test_the_canopen_heartbeat_is_the_eds_default_and_the_masters():
    from configparser import ConfigParser

    from hydrahil.devices.eds import eds_path
    from hydrahil.run_spec import spec_default

    eds = ConfigParser()
    eds.read(eds_path("cia408_valve"))
    in_eds = int(eds["1017"]["DefaultValue"])
    master_ms = round(spec_default("heartbeat_s") * 1e3)
    text = paragraph_with("the heartbeat producer 0x1017")
    assert f"0x1017 ({in_eds} ms in the EDS" in text
    assert f"`--heartbeat-ms`, {master_ms} ms by default, so a started device beats at {master_ms} ms" in text


def shape(line: str) -> str:
    """A printed line with its numbers as ``N`` and runs of spaces as one: its labels and columns."""
    return re.sub(r"-?\d+(\.\d+)?", "N", " ".join(line.split()))


def test_the_bench_reaction_block_has_the_lines_bench_reaction_prints():
    """The run itself needs root and minutes (``python -m bench.reaction``); its lines' labels and
    columns are those of the bench's own formatters."""
    from bench.reaction import _line, _rate_line
    from bench.stages import format_stages

    percentiles = {"p50": 1.0, "p99": 2.0, "n": 3}
    stages = {"controller_us": dict.fromkeys(("receive", "check", "decode", "law", "encode", "protect", "send",
                                              "record", "dispatch", "node"), 1.0),
              "sensor_frames_per_cycle": 2, "plant_tick_us": 1.0, "plant_advance_us": 1.0, "plant_tick_body_us": 1.0}
    figures = {"reaction_us": percentiles, "echo_us": percentiles, "hot_echo_us": percentiles,
               "ratio_echo_p50": 1.0, "ratio_echo_p99": 1.0, "ratio_hot_echo_p50": 1.0, "ratio_hot_echo_p99": 1.0,
               "misses": 1, "cycles": 2, "plant_misses": 0, "tick_late_p99_us": 4.0}
    printed = {shape(line) for line in format_stages(stages).splitlines()}
    printed |= {shape(_line(label, figures)) for label in ("virtual, run 1", "udp_multicast default, run 1",
                                                           "udp_multicast fifo, run 1")}
    printed |= {shape(_rate_line(rate, label, figures)) for rate in (2000, 5000) for label in ("default", "fifo")}
    block = indented_block_after("bench.reaction --bus both --seconds 3 --runs 1` printed")
    assert len(block) >= 5
    for line in block:
        assert shape(line) in printed, line
