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
