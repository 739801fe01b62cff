"""A newcomer's first steps: the README's marked commands, run in a fresh clone in the README's order.

Each ``sh`` block the README marks with ``<!-- newcomer: exit N, prints "LINE" -->`` runs in
bash from a fresh clone of this repository, with the installed ``hydrahil`` on the path and
the clone's package first on ``PYTHONPATH``; its exit code must be N and some line of its
output (stdout and stderr) must start with LINE (runs of spaces count as one). A block marked ``<!-- newcomer: skip
"REASON" -->`` (an install from the network, a bus that needs root) is skipped with its reason.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
MARKED = re.compile(r'^<!-- newcomer: (?:exit (\d+), prints "([^"]*)"|skip "([^"]*)") -->\n```sh\n(.*?)^```',
                    flags=re.M | re.S)


def newcomer_steps(readme: str) -> list[tuple[str, int | None, str, str]]:
    """``(commands, exit code, printed line, skip reason)`` of every marked block, in README order."""
    return [(commands.strip(), None if skip else int(code), printed, skip)
            for code, printed, skip, commands in MARKED.findall(readme)]


STEPS = newcomer_steps((REPO / "README.md").read_text())


def test_the_readme_marks_the_quickstart_path():
    assert len(STEPS) >= 5
    assert STEPS[0][3], "the install comes first and is skipped with its reason"
    assert any("hydrahil demo" in commands for commands, code, _, _ in STEPS if code is not None)


@pytest.fixture(scope="module")
def clone(tmp_path_factory) -> Path:
    """A fresh clone of the repository's committed state."""
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("needs git and a git checkout to clone")
    target = tmp_path_factory.mktemp("newcomer") / "hydrahil"
    subprocess.run(["git", "clone", "-q", str(REPO), str(target)], check=True, timeout=120)
    return target


@pytest.mark.parametrize(("commands", "code", "printed", "skip"), STEPS,
                         ids=[f"{i}-{commands.split()[0:3]}" for i, (commands, *_) in enumerate(STEPS)])
def test_a_newcomers_step(clone, commands, code, printed, skip):
    if skip:
        pytest.skip(skip)
    env = {**os.environ, "PYTHONPATH": str(clone),
           "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    env.pop("HYDRAHIL_JIT", None)
    proc = subprocess.run(["bash", "-c", commands], cwd=clone, env=env, capture_output=True, text=True, timeout=600)
    output = proc.stdout + proc.stderr
    assert proc.returncode == code, output[-3000:]
    wanted = " ".join(printed.split())   # column widths aside
    assert any(" ".join(line.split()).startswith(wanted) for line in output.splitlines()), (printed, output[-3000:])
    assert "Traceback" not in output, output[-3000:]
